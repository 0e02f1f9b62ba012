//! The target's landing gear: an isosceles triangle of tire midpoints (paper II-A, Fig. 5)
//! and the pose of its frame O2 in the navigation frame O1 (paper III-A1, Fig. 6-7).
//!
//! Gear frame O2 (our convention, consistent with the paper's angle formulas):
//! origin at the circumcentre of A, B, C; x2 from A (the front gear, nearer the camera)
//! toward D, the midpoint of the rear tires B and C; y2 toward B; z2 = x2 × y2 (down when
//! the gear is level). So A = (−R, 0, 0), B = (AD − R, +BC/2, 0), C = (AD − R, −BC/2, 0),
//! with R the circumradius. The tires' axles lie along y2; they roll along x2.
//!
//! A pose maps gear-frame points into O1: p_nav = Rz(ψ2)·Ry(θ2)·Rx(φ2)·p_gear + O2. With
//! that rotation the paper's formulas (θ2 = atan((z_A − z_D)/|AD|_xy), ψ2 =
//! atan((y_A − y_D)/(x_A − x_D)), φ2 from B and C in the frame rotated by ψ2 then θ2)
//! return exactly φ2, θ2, ψ2 (see [`crate::pose::attitude`]).

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, check_positive};
use crate::frames::{NavFromGear, rotation_zyx_deg};

/// Landing-gear geometry, the scene file's `gear` section (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GearGeometry {
    /// Rear track |BC|: distance between the two rear tires' midpoints, mm.
    pub rear_track_mm: f64,
    /// |AD|: from the front gear's midpoint A to the rear track's midpoint D, mm.
    pub front_to_rear_mm: f64,
    /// Distance between the front gear's two tire midpoints (along y2), mm.
    pub front_tire_spacing_mm: f64,
    /// Tire radius, mm.
    pub tire_radius_mm: f64,
    /// Tire width (along the axle), mm.
    pub tire_width_mm: f64,
}

impl Default for GearGeometry {
    /// The project's reference gear: BC = 200 mm, AD = 240 mm, tires r = 30 mm,
    /// w = 20 mm, front tires 50 mm apart.
    fn default() -> Self {
        Self {
            rear_track_mm: 200.0,
            front_to_rear_mm: 240.0,
            front_tire_spacing_mm: 50.0,
            tire_radius_mm: 30.0,
            tire_width_mm: 20.0,
        }
    }
}

/// The four tires, in a fixed order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TireId {
    /// Front gear, +y2 side.
    FrontRight,
    /// Front gear, −y2 side.
    FrontLeft,
    /// Rear tire B (+y2 side).
    RearB,
    /// Rear tire C (−y2 side).
    RearC,
}

impl TireId {
    /// All four, in the order used by every `[_; 4]` array of tires.
    pub const ALL: [TireId; 4] = [Self::FrontRight, Self::FrontLeft, Self::RearB, Self::RearC];
}

impl GearGeometry {
    /// Checks the geometry; the error names the field under `prefix` (e.g. `gear`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let f = |n: &str| format!("{prefix}.{n}");
        check_positive(&f("rear_track_mm"), self.rear_track_mm)?;
        check_positive(&f("front_to_rear_mm"), self.front_to_rear_mm)?;
        check_positive(&f("front_tire_spacing_mm"), self.front_tire_spacing_mm)?;
        check_positive(&f("tire_radius_mm"), self.tire_radius_mm)?;
        check_positive(&f("tire_width_mm"), self.tire_width_mm)?;
        if self.rear_track_mm < 1.0 || self.front_to_rear_mm < 1.0 {
            return Err(Error::invalid(
                f("rear_track_mm"),
                "the triangle is degenerate (sides under 1 mm)",
            ));
        }
        if self.front_tire_spacing_mm < self.tire_width_mm {
            return Err(Error::invalid(
                f("front_tire_spacing_mm"),
                format!(
                    "{} mm is less than the tire width {} mm: the front tires would overlap",
                    self.front_tire_spacing_mm, self.tire_width_mm
                ),
            ));
        }
        if self.rear_track_mm < self.front_tire_spacing_mm + self.tire_width_mm {
            return Err(Error::invalid(
                f("rear_track_mm"),
                "the rear track must be wider than the front pair, or the gear's labels are ambiguous",
            ));
        }
        if self.front_to_rear_mm < 2.0 * self.tire_radius_mm {
            return Err(Error::invalid(
                f("front_to_rear_mm"),
                "shorter than a tire's diameter: the front and rear tires would overlap",
            ));
        }
        Ok(())
    }

    /// Circumradius of the triangle ABC, mm (140.8 mm for the default gear).
    pub fn circumradius_mm(&self) -> f64 {
        let half = 0.5 * self.rear_track_mm;
        let h = self.front_to_rear_mm;
        (half * half + h * h) / (2.0 * h)
    }

    /// R_T1 of eq. 4: distance from O2 to the rear track BC, mm (99.2 mm by default).
    pub fn rear_offset_mm(&self) -> f64 {
        self.front_to_rear_mm - self.circumradius_mm()
    }

    /// The keypoints A, B, C in the gear frame O2, mm.
    pub fn keypoints(&self) -> [DVec3; 3] {
        let r = self.circumradius_mm();
        let d = self.front_to_rear_mm - r;
        let half = 0.5 * self.rear_track_mm;
        [
            DVec3::new(-r, 0.0, 0.0),
            DVec3::new(d, half, 0.0),
            DVec3::new(d, -half, 0.0),
        ]
    }

    /// The paper's side lengths (L_A, L_B, L_C) = (|BC|, |AC|, |AB|), mm.
    pub fn side_lengths(&self) -> [f64; 3] {
        let [a, b, c] = self.keypoints();
        [b.distance(c), a.distance(c), a.distance(b)]
    }

    /// Centre of each tire in the gear frame, in [`TireId::ALL`] order, mm.
    pub fn tire_centres(&self) -> [DVec3; 4] {
        let [a, b, c] = self.keypoints();
        let s = 0.5 * self.front_tire_spacing_mm;
        [
            a + DVec3::new(0.0, s, 0.0),
            a - DVec3::new(0.0, s, 0.0),
            b,
            c,
        ]
    }
}

/// Pose of the gear frame O2 in the navigation frame O1: position in mm, angles in degrees
/// (roll φ2, pitch θ2, yaw ψ2, as the paper defines them).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GearPose {
    /// O2 in O1, mm.
    pub position_mm: DVec3,
    /// φ2, degrees.
    pub roll_deg: f64,
    /// θ2, degrees.
    pub pitch_deg: f64,
    /// ψ2, degrees.
    pub yaw_deg: f64,
}

impl GearPose {
    /// The rotation of [`Self::transform`], gear axes into O1: Rz(ψ2)·Ry(θ2)·Rx(φ2).
    pub fn nav_from_gear(&self) -> DMat3 {
        rotation_zyx_deg(self.roll_deg, self.pitch_deg, self.yaw_deg)
    }

    /// The pose as a map, O2 in O1: gear-frame points to navigation-frame points.
    pub fn transform(&self) -> NavFromGear {
        NavFromGear::new(self.nav_from_gear(), self.position_mm)
    }

    /// x, y, z (mm), roll, pitch, yaw (degrees), in that order (tables and CSV columns).
    pub fn components(&self) -> [f64; 6] {
        let p = self.position_mm;
        [p.x, p.y, p.z, self.roll_deg, self.pitch_deg, self.yaw_deg]
    }

    /// A gear-frame point (mm) in the navigation frame.
    pub fn to_nav(&self, p_gear: DVec3) -> DVec3 {
        self.transform().point(p_gear)
    }

    /// True when every field is finite.
    pub fn is_finite(&self) -> bool {
        self.position_mm.is_finite()
            && self.roll_deg.is_finite()
            && self.pitch_deg.is_finite()
            && self.yaw_deg.is_finite()
    }

    /// Largest position difference (mm) and largest angle difference (degrees) to `other`.
    pub fn error_to(&self, other: &GearPose) -> (f64, f64) {
        let dp = (self.position_mm - other.position_mm).abs().max_element();
        let wrap = |d: f64| (d + 180.0).rem_euclid(360.0) - 180.0;
        let da = wrap(self.roll_deg - other.roll_deg)
            .abs()
            .max(wrap(self.pitch_deg - other.pitch_deg).abs())
            .max(wrap(self.yaw_deg - other.yaw_deg).abs());
        (dp, da)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_gear_matches_design_figures() {
        let g = GearGeometry::default();
        assert!((g.circumradius_mm() - 140.833).abs() < 1e-3);
        assert!((g.rear_offset_mm() - 99.167).abs() < 1e-3);
        let [la, lb, lc] = g.side_lengths();
        assert!((la - 200.0).abs() < 1e-9);
        assert!((lb - 260.0).abs() < 1e-9 && (lc - 260.0).abs() < 1e-9);
        // The circumcentre is the origin: all three keypoints at distance R.
        for p in g.keypoints() {
            assert!((p.length() - g.circumradius_mm()).abs() < 1e-9);
        }
        assert!(g.validate("gear").is_ok());
    }

    #[test]
    fn validation_names_the_field() {
        let g = GearGeometry {
            tire_radius_mm: -1.0,
            ..GearGeometry::default()
        };
        assert!(
            g.validate("gear")
                .unwrap_err()
                .to_string()
                .contains("gear.tire_radius_mm")
        );
        let g = GearGeometry {
            front_tire_spacing_mm: 10.0,
            ..GearGeometry::default()
        };
        assert!(
            g.validate("gear")
                .unwrap_err()
                .to_string()
                .contains("front_tire_spacing_mm")
        );
        let g = GearGeometry {
            rear_track_mm: f64::NAN,
            ..GearGeometry::default()
        };
        assert!(g.validate("gear").is_err());
    }

    #[test]
    fn pose_rotation_order_is_zyx() {
        let p = GearPose {
            yaw_deg: 90.0,
            ..GearPose::default()
        };
        assert!((p.nav_from_gear() * DVec3::X - DVec3::Y).length() < 1e-12);
        let p = GearPose {
            pitch_deg: 90.0,
            ..GearPose::default()
        };
        // Positive pitch turns x2 toward −Z1 (up): A (at −x2) goes down, z_A > z_D.
        assert!((p.nav_from_gear() * DVec3::X + DVec3::Z).length() < 1e-12);
        let p = GearPose {
            roll_deg: 90.0,
            ..GearPose::default()
        };
        // Positive roll turns y2 (toward B) down (+Z1).
        assert!((p.nav_from_gear() * DVec3::Y - DVec3::Z).length() < 1e-12);
    }
}
