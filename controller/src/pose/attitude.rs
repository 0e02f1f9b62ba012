//! Position and attitude of the gear from its three keypoints in O1 (paper III-A1): O2 is
//! the circumcentre of A, B, C; θ2, ψ2 come from the line AD (D the midpoint of BC); φ2 from
//! B and C in the frame rotated by ψ2 about z1 and then by θ2 about y1. Also the paper's
//! linear roll correction against yaw (III-B, Fig. 12).
//!
//! The paper writes the angles with `arctan` of a ratio; we evaluate them with `atan2` on
//! the same numerator and denominator, oriented so that the result equals the paper's
//! wherever the paper's is defined (|ψ2| < 90°, |θ2| < 90°, |φ2| < 90°) and stays finite at
//! the ends (a vertical AD gives θ2 = ±90° instead of a division by zero).

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, check_finite};
use crate::gear::GearPose;

/// Circumcentre of a triangle in 3-D. `None` when the triangle is degenerate (area below
/// `1e-9` of its squared perimeter scale).
pub fn circumcentre(a: DVec3, b: DVec3, c: DVec3) -> Option<DVec3> {
    let u = a - c;
    let v = b - c;
    let n = u.cross(v);
    let n2 = n.length_squared();
    let scale = (u.length_squared() + v.length_squared()).max(f64::MIN_POSITIVE);
    if !n2.is_finite() || n2 <= 1e-18 * scale * scale {
        return None;
    }
    let o = c + (v * u.length_squared() - u * v.length_squared()).cross(n) / (2.0 * n2);
    o.is_finite().then_some(o)
}

/// The gear's pose from A, B, C in O1 (mm), by the paper's formulas.
pub fn pose_from_keypoints(points: &[DVec3; 3]) -> Result<GearPose> {
    let [a, b, c] = *points;
    let o2 = circumcentre(a, b, c).ok_or_else(|| {
        Error::DegenerateTriangle("the solved points A, B, C are collinear".into())
    })?;
    let d = 0.5 * (b + c);
    let u = d - a;
    let horizontal = u.x.hypot(u.y);
    // θ2 = arctan[(z_A − z_D) / sqrt((x_A − x_D)² + (y_A − y_D)²)]
    let pitch = (a.z - d.z).atan2(horizontal);
    // ψ2 = arctan[(y_A − y_D) / (x_A − x_D)], oriented along A → D.
    let yaw = u.y.atan2(u.x);
    // Points in O1xgygzg: rotate about z1 by ψ2, then about y1 by θ2.
    let to_g: DMat3 = (DMat3::from_rotation_z(yaw) * DMat3::from_rotation_y(pitch)).transpose();
    let bg = to_g * b;
    let cg = to_g * c;
    // φ2 = arctan[(z_Bg − z_Cg) / (y_Bg − y_Cg)]
    let roll = (bg.z - cg.z).atan2(bg.y - cg.y);
    let pose = GearPose {
        position_mm: o2,
        roll_deg: roll.to_degrees(),
        pitch_deg: pitch.to_degrees(),
        yaw_deg: yaw.to_degrees(),
    };
    if pose.is_finite() {
        Ok(pose)
    } else {
        Err(Error::NonFinite("solved pose"))
    }
}

/// The paper's linear roll correction (III-B, Fig. 12): the detected tire midpoints drift
/// with yaw, so the roll error grows linearly with it; the corrected roll is
/// φ2 − (slope·ψ2 + offset). Off by default: our keypoint refinement
/// ([`crate::pose::PoseConfig::refine_iterations`]) removes the drift at its source.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RollCorrection {
    /// Apply the correction.
    #[serde(default)]
    pub enabled: bool,
    /// Roll error per degree of yaw, degrees per degree.
    #[serde(default)]
    pub slope_deg_per_deg: f64,
    /// Roll error at zero yaw, degrees.
    #[serde(default)]
    pub offset_deg: f64,
}

impl RollCorrection {
    /// Checks the coefficients; the error names the field under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        check_finite(
            &format!("{prefix}.slope_deg_per_deg"),
            self.slope_deg_per_deg,
        )?;
        check_finite(&format!("{prefix}.offset_deg"), self.offset_deg)?;
        if self.slope_deg_per_deg.abs() > 1.0 {
            return Err(Error::invalid(
                format!("{prefix}.slope_deg_per_deg"),
                "a roll error of more than 1° per degree of yaw is not a correction",
            ));
        }
        Ok(())
    }

    /// The corrected pose (unchanged when disabled).
    pub fn apply(&self, mut pose: GearPose) -> GearPose {
        if self.enabled {
            pose.roll_deg -= self.slope_deg_per_deg * pose.yaw_deg + self.offset_deg;
        }
        pose
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gear::GearGeometry;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn formulas_invert_the_pose(
            x in 250.0f64..600.0, y in -100.0f64..100.0, z in -250.0f64..-20.0,
            roll in -89.0f64..89.0, pitch in -89.0f64..89.0, yaw in -89.0f64..89.0,
        ) {
            let g = GearGeometry::default();
            let truth = GearPose { position_mm: DVec3::new(x, y, z), roll_deg: roll, pitch_deg: pitch, yaw_deg: yaw };
            let pts = g.keypoints().map(|p| truth.to_nav(p));
            let got = pose_from_keypoints(&pts).unwrap();
            let (dp, da) = got.error_to(&truth);
            prop_assert!(dp < 1e-9 && da < 1e-9, "{got:?} vs {truth:?}");
        }
    }

    #[test]
    fn degenerate_triangle_is_an_error() {
        let p = DVec3::new(1.0, 2.0, 3.0);
        let e = pose_from_keypoints(&[p, p * 2.0, p * 3.0]).unwrap_err();
        assert!(matches!(e, Error::DegenerateTriangle(_)));
        assert!(pose_from_keypoints(&[DVec3::NAN, DVec3::X, DVec3::Y]).is_err());
    }

    #[test]
    fn roll_correction_is_linear_in_yaw() {
        let fix = RollCorrection {
            enabled: true,
            slope_deg_per_deg: 0.05,
            offset_deg: 0.1,
        };
        let p = GearPose {
            roll_deg: 2.0,
            yaw_deg: 20.0,
            ..GearPose::default()
        };
        assert!((fix.apply(p).roll_deg - (2.0 - 1.0 - 0.1)).abs() < 1e-12);
        assert_eq!(RollCorrection::default().apply(p), p);
    }
}
