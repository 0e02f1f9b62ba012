//! The four-phase chase plan of paper III-A2 (Fig. 8, eq. 4).
//!
//! The chaser starts level and aligned under the gear (phase 1), rises straight up by h_C
//! until its foremost point F touches the camera's sight line to the lowest visible point
//! of the rear tires (phase 2), then backs off by H_CX, rises by H_CZ and pitches by β_C
//! (phase 3), and finally moves forward by H_CX, up, and levels to the gear's attitude to
//! dock (phase 4). Eq. 4 is implemented as the paper prints it, in [`Eq4::solve`].
//!
//! # Our reading of eq. 4 and Fig. 8 (the figure is not in our copy of the paper)
//!
//! - **β_C is the elevation of the lower tangent from O1 to a rear tire.** With
//!   d = h_CT / sin β1 the distance from O1 to the rear tires' midpoint, β2 = acos(r/d) is
//!   the angle at the tire's centre between the line to O1 and the radius to the tangent
//!   point, and (90° − β_C) + (β1 + β2) = 180° gives β_C = β1 + β2 − 90° = β1 − asin(r/d).
//!   No real β_C exists when d ≤ r (the camera inside the tire); β_C ≤ 0 means the
//!   tangent does not rise, and there is no sight line for the chaser to stay below.
//! - **F, the foremost point, is the mechanism's top edge nearest the camera**, between
//!   the camera and the tires (L_C0 < L_T1): the only part of the chaser that can stand
//!   in the sight line to the rear tires. h_C = L_C0·tan β_C raises it from the camera's
//!   height onto the sight line (phase 2).
//! - **Phase 2 → 3 is a rotation by β_C about F.** 2·a_c·sin(β_C/2) is the chord swept by
//!   O3 when the body turns by β_C about F (|F − O3| = a_c), and β_b = 90° − β0 + β_C/2
//!   is the chord's angle to X1 when O3 lies behind F and below it at β0
//!   (O3 − F = a_c·(cos β0, 0, sin β0) in the level chaser frame, Z down, F on the top,
//!   O3 on the bottom plane: a_c·sin β0 = H_C, which [`Mechanism::validate`] checks). The
//!   turn raises the far end (pitch +β_C in [`GearPose`]'s convention) so that the top
//!   plane lies along the rising sight line: F stays on it and nothing else rises above
//!   it, while O3 gains H_CZ toward the gear. **Deviation:** with F between the camera
//!   and the tires this turn moves O3 along +X1 by H_CX (and phase 3 → 4 back along −X1);
//!   the paper prints −X1 then +X1, which would put F behind the rear tires, where it
//!   could not hide them. Magnitudes are the paper's.
//! - **h_CT is measured from O2 to the mechanism's top (the level of F) at phase 1, and
//!   O3 lies H_C below that top.** The symbol list says "O2 to O3", but eq. 4 and the
//!   phase 3 → 4 rise only agree with that reading: β1 = atan(h_CT/(L_T1 + R_T1)) and
//!   h_C = L_C0·tan β_C put the top, F included, at the camera's height at phase 1, and
//!   the paper's rise (H_C + h_CT) − (H_CZ + h_C + H_T) brings O3 to H_T below O2 only if
//!   O3 started h_CT + H_C below O2. A scene that means "O2 to O3" converts with
//!   h_ct = (O2 to O3) − H_C.
//! - **Where the paper's figure is only exact.** F lies exactly on the sight line at
//!   phases 2-3 when the paper's Fig. 8 holds: O2 at Z1 = −h_CT (the top level with the
//!   camera at phase 1) and L_C0 = L_T1 − a_c·cos β0. We take L_T1 from the (predicted)
//!   gear pose and everything else from [`Mechanism`], as the paper does;
//!   [`ChasePlan::check_sight_line`] measures the real clearance to both rear tires, in
//!   3-D. Eq. 4 is a side view through the midpoint D of the rear tires: the sight lines
//!   to B and C, off the X1-Z1 plane, are a little lower (for the default gear about
//!   0.2° lower, a 2-3 mm overlap at F).
//! - **Attitude.** Phases 1-3 face X1 (roll = yaw = 0), as in Fig. 8; phase 4 takes the
//!   gear's roll, pitch and yaw, and O3 sits at H_T along the gear's own z2 axis
//!   (exactly H_T below O2 along Z1 when the gear is level).

use glam::{DMat3, DVec3};

use crate::gear::{GearGeometry, GearPose, TireId};

/// Tolerance for [`Mechanism::validate`]'s check a_c·sin β0 = H_C, mm.
pub const MECHANISM_HEIGHT_TOLERANCE_MM: f64 = 0.5;

/// Why a chase plan cannot be made or flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// A mechanism dimension is out of range.
    #[error("invalid mechanism `{field}`: {reason}")]
    InvalidMechanism {
        /// The field's name in [`Mechanism`].
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// An input (gear pose, camera, chaser pose) is NaN or infinite.
    #[error("{0} is not finite")]
    NonFinite(&'static str),
    /// Eq. 4 or the phase geometry has no solution for this phase.
    #[error("{phase}: {reason}")]
    Infeasible {
        /// The phase that cannot be reached.
        phase: Phase,
        /// Why, with the numbers.
        reason: String,
    },
    /// The chaser's foremost point is above a sight line to a rear tire.
    #[error(
        "{phase}: the chaser's foremost point is {:.2} mm above the sight line to tire {tire:?}",
        -clearance_mm
    )]
    SightLineBlocked {
        /// The phase whose pose blocks the view.
        phase: Phase,
        /// The rear tire whose lowest visible point is hidden.
        tire: TireId,
        /// Signed clearance, mm (negative: blocked).
        clearance_mm: f64,
    },
}

/// The chaser's docking mechanism, eq. 4's dimensions (sim's `MechanismConfig`, in
/// radians). See the module docs for how we read each symbol.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mechanism {
    /// L_C0: X1 distance from O1 to the mechanism's foremost point F at phase 1, mm.
    pub l_c0_mm: f64,
    /// H_C: height of the docking mechanism (F's height above O3), mm.
    pub h_c_mm: f64,
    /// a_c: distance from F to O3, mm.
    pub a_c_mm: f64,
    /// β0: acute angle between the line F-O3 and the mechanism's bottom plane, radians.
    pub beta0: f64,
    /// H_T: Z1 distance from O2 down to O3 at phase 4 (docked), mm.
    pub h_t_mm: f64,
    /// h_CT: Z1 distance from O2 down to the mechanism's top (F's level) at phase 1, mm.
    pub h_ct_mm: f64,
}

impl Mechanism {
    /// Checks every dimension, including a_c·sin β0 = H_C (F on the top, O3 on the
    /// bottom plane) within [`MECHANISM_HEIGHT_TOLERANCE_MM`].
    pub fn validate(&self) -> Result<(), PlanError> {
        let fields = [
            ("l_c0_mm", self.l_c0_mm),
            ("h_c_mm", self.h_c_mm),
            ("a_c_mm", self.a_c_mm),
            ("beta0", self.beta0),
            ("h_t_mm", self.h_t_mm),
            ("h_ct_mm", self.h_ct_mm),
        ];
        for (field, v) in fields {
            if !v.is_finite() {
                return Err(PlanError::InvalidMechanism {
                    field,
                    reason: "must be a finite number".into(),
                });
            }
            if field != "beta0" && v <= 0.0 {
                return Err(PlanError::InvalidMechanism {
                    field,
                    reason: format!("must be positive, got {v}"),
                });
            }
        }
        if !(self.beta0 > 0.0 && self.beta0 < std::f64::consts::FRAC_PI_2) {
            return Err(PlanError::InvalidMechanism {
                field: "beta0",
                reason: format!(
                    "must be an acute angle in (0°, 90°), got {:.3}°",
                    self.beta0.to_degrees()
                ),
            });
        }
        let rise = self.a_c_mm * self.beta0.sin();
        if (rise - self.h_c_mm).abs() > MECHANISM_HEIGHT_TOLERANCE_MM {
            return Err(PlanError::InvalidMechanism {
                field: "h_c_mm",
                reason: format!(
                    "a_c·sin β0 = {rise:.2} mm must equal H_C = {:.2} mm: F is the top's \
                     foremost point and O3 lies on the bottom plane (see guidance::plan)",
                    self.h_c_mm
                ),
            });
        }
        Ok(())
    }

    /// F − O3 in the level chaser frame (x forward, z down), mm: F is toward the camera
    /// and above.
    pub fn foremost_offset(&self) -> DVec3 {
        DVec3::new(
            -self.a_c_mm * self.beta0.cos(),
            0.0,
            -self.a_c_mm * self.beta0.sin(),
        )
    }
}

/// The four representative phases of Fig. 8.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Phase {
    /// Phase 1: the start, level and aligned under the gear.
    Start,
    /// Phase 2: risen straight up by h_C; F on the sight line.
    Raised,
    /// Phase 3: turned about F by β_C (far end up): +X1 by H_CX, up by H_CZ.
    Tilted,
    /// Phase 4: docked, O3 at H_T below O2 in the gear's attitude.
    Docked,
}

impl Phase {
    /// All four, in flight order.
    pub const ALL: [Phase; 4] = [Self::Start, Self::Raised, Self::Tilted, Self::Docked];

    /// The paper's number, 1 to 4.
    pub fn number(self) -> u8 {
        match self {
            Self::Start => 1,
            Self::Raised => 2,
            Self::Tilted => 3,
            Self::Docked => 4,
        }
    }
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match self {
            Self::Start => "start",
            Self::Raised => "raised",
            Self::Tilted => "tilted",
            Self::Docked => "docked",
        };
        write!(f, "phase {} ({name})", self.number())
    }
}

/// Pose of the chaser's gripper frame O3 in O1, in [`GearPose`]'s convention: position
/// mm, angles degrees, rotation chaser → O1 = Rz(yaw)·Ry(pitch)·Rx(roll).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct ChaserPose {
    /// O3 in O1, mm.
    pub position_mm: DVec3,
    /// Roll, degrees.
    pub roll_deg: f64,
    /// Pitch, degrees (positive raises the chaser's +x, its nose).
    pub pitch_deg: f64,
    /// Yaw, degrees.
    pub yaw_deg: f64,
}

impl ChaserPose {
    /// The rotation of [`Self::transform`], gripper axes into O1: Rz(yaw)·Ry(pitch)·Rx(roll)
    /// ([`crate::frames::rotation_zyx_deg`], as [`crate::gear::GearPose`]'s).
    pub fn nav_from_gripper(&self) -> DMat3 {
        crate::frames::rotation_zyx_deg(self.roll_deg, self.pitch_deg, self.yaw_deg)
    }

    /// The pose as a map, O3 in O1: gripper-frame points to navigation-frame points.
    pub fn transform(&self) -> crate::frames::NavFromGripper {
        crate::frames::NavFromGripper::new(self.nav_from_gripper(), self.position_mm)
    }

    /// x, y, z (mm), roll, pitch, yaw (degrees), in that order (tables and CSV columns).
    pub fn components(&self) -> [f64; 6] {
        let p = self.position_mm;
        [p.x, p.y, p.z, self.roll_deg, self.pitch_deg, self.yaw_deg]
    }

    /// A chaser-frame point (mm) in O1.
    pub fn to_nav(&self, p_chaser: DVec3) -> DVec3 {
        self.transform().point(p_chaser)
    }

    /// True when every field is finite.
    pub fn is_finite(&self) -> bool {
        self.position_mm.is_finite()
            && self.roll_deg.is_finite()
            && self.pitch_deg.is_finite()
            && self.yaw_deg.is_finite()
    }
}

/// Eq. 4's intermediate and solved quantities (angles in radians, lengths in mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eq4 {
    /// β1 = atan(h_CT / (L_T1 + R_T1)).
    pub beta1: f64,
    /// β2 = acos(r / (h_CT / sin β1)).
    pub beta2: f64,
    /// β_C = β1 + β2 − 90°.
    pub beta_c: f64,
    /// h_C = L_C0·tan β_C: the rise from phase 1 to 2.
    pub h_c_rise_mm: f64,
    /// β_b = 180° − β0 − (180° − β_C)/2.
    pub beta_b: f64,
    /// H_CX = 2·a_c·sin(β_C/2)·cos β_b: the X1 move from phase 2 to 3 (along +X1 in our
    /// reading, see the module docs).
    pub h_cx_mm: f64,
    /// H_CZ = 2·a_c·sin(β_C/2)·sin β_b: rise (−Z1) from phase 2 to 3.
    pub h_cz_mm: f64,
}

impl Eq4 {
    /// Solves eq. 4 as printed, from the mechanism, L_T1 (X1 of O2, mm), R_T1 (O2 to the
    /// rear track, mm) and the tire radius r (mm). Errors name the phase: no real β2 or a
    /// non-rising sight line fails phase 2; a chord that does not rise fails phase 3.
    pub fn solve(
        mech: &Mechanism,
        l_t1_mm: f64,
        r_t1_mm: f64,
        tire_radius_mm: f64,
    ) -> Result<Self, PlanError> {
        mech.validate()?;
        for (name, v) in [
            ("L_T1", l_t1_mm),
            ("R_T1", r_t1_mm),
            ("tire radius", tire_radius_mm),
        ] {
            if !v.is_finite() {
                return Err(PlanError::NonFinite(name));
            }
        }
        let reach = l_t1_mm + r_t1_mm;
        if reach <= 0.0 {
            return Err(PlanError::Infeasible {
                phase: Phase::Raised,
                reason: format!(
                    "the rear tires are not ahead of the camera (L_T1 + R_T1 = {reach:.2} mm)"
                ),
            });
        }
        let beta1 = (mech.h_ct_mm / reach).atan();
        let d = mech.h_ct_mm / beta1.sin();
        let cos_b2 = tire_radius_mm / d;
        if !(cos_b2.is_finite() && (0.0..1.0).contains(&cos_b2)) {
            return Err(PlanError::Infeasible {
                phase: Phase::Raised,
                reason: format!(
                    "no real β_C: β2 = acos(r/d) with r = {tire_radius_mm:.2} mm, d = {d:.2} mm"
                ),
            });
        }
        let beta2 = cos_b2.acos();
        let beta_c = beta1 + beta2 - std::f64::consts::FRAC_PI_2;
        if beta_c <= 0.0 {
            return Err(PlanError::Infeasible {
                phase: Phase::Raised,
                reason: format!(
                    "β_C = {:.3}° ≤ 0: the sight line to the rear tires' lowest point does not rise",
                    beta_c.to_degrees()
                ),
            });
        }
        let h_c_rise_mm = mech.l_c0_mm * beta_c.tan();
        let beta_b = std::f64::consts::PI - mech.beta0 - 0.5 * (std::f64::consts::PI - beta_c);
        let chord = 2.0 * mech.a_c_mm * (0.5 * beta_c).sin();
        let h_cx_mm = chord * beta_b.cos();
        let h_cz_mm = chord * beta_b.sin();
        if h_cz_mm < 0.0 {
            return Err(PlanError::Infeasible {
                phase: Phase::Tilted,
                reason: format!("H_CZ = {h_cz_mm:.2} mm: the chord would move O3 down"),
            });
        }
        Ok(Self {
            beta1,
            beta2,
            beta_c,
            h_c_rise_mm,
            beta_b,
            h_cx_mm,
            h_cz_mm,
        })
    }

    /// The paper's phase 3 → 4 rise along −Z1: (H_C + h_CT) − (H_CZ + h_C + H_T), mm.
    pub fn paper_rise_3_to_4_mm(&self, mech: &Mechanism) -> f64 {
        (mech.h_c_mm + mech.h_ct_mm) - (self.h_cz_mm + self.h_c_rise_mm + mech.h_t_mm)
    }
}

/// A solved plan: eq. 4 and the pose of O3 at each phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChasePlan {
    eq4: Eq4,
    poses: [ChaserPose; 4],
}

impl ChasePlan {
    /// Plans the chase for the (predicted) target pose: L_T1 is the target's X1, R_T1 and
    /// r come from the gear. Fails with the phase and the reason when eq. 4 has no
    /// solution or phase 3 would end above the docking pose.
    pub fn new(
        mech: &Mechanism,
        gear: &GearGeometry,
        target: &GearPose,
    ) -> Result<Self, PlanError> {
        if !target.is_finite() {
            return Err(PlanError::NonFinite("target pose"));
        }
        let o2 = target.position_mm;
        let eq4 = Eq4::solve(mech, o2.x, gear.rear_offset_mm(), gear.tire_radius_mm)?;
        let start = ChaserPose {
            position_mm: o2 + DVec3::Z * (mech.h_ct_mm + mech.h_c_mm),
            ..ChaserPose::default()
        };
        let raised = ChaserPose {
            position_mm: start.position_mm - DVec3::Z * eq4.h_c_rise_mm,
            ..start
        };
        let tilted = ChaserPose {
            position_mm: raised.position_mm + DVec3::new(eq4.h_cx_mm, 0.0, -eq4.h_cz_mm),
            pitch_deg: eq4.beta_c.to_degrees(),
            ..raised
        };
        let docked = ChaserPose {
            position_mm: target.to_nav(DVec3::Z * mech.h_t_mm),
            roll_deg: target.roll_deg,
            pitch_deg: target.pitch_deg,
            yaw_deg: target.yaw_deg,
        };
        let rise = tilted.position_mm.z - docked.position_mm.z;
        if rise < 0.0 {
            return Err(PlanError::Infeasible {
                phase: Phase::Tilted,
                reason: format!(
                    "phase 3 ends {:.2} mm above the docking pose (h_C + H_CZ = {:.2} mm \
                     exceeds the {:.2} mm available from h_CT + H_C − H_T)",
                    -rise,
                    eq4.h_c_rise_mm + eq4.h_cz_mm,
                    mech.h_ct_mm + mech.h_c_mm - mech.h_t_mm
                ),
            });
        }
        Ok(Self {
            eq4,
            poses: [start, raised, tilted, docked],
        })
    }

    /// [`Self::new`], then phases 2 and 3 lowered (along +Z1) until the foremost point F
    /// stays at least `margin_mm` below the real sight lines from `camera_mm` to both rear
    /// tires, B and C, in 3-D (eq. 4 is a side view through their midpoint D, whose line
    /// runs a few mm above theirs, so the paper's F hides the bottom of B and C). The
    /// phase 3 → 4 rise grows by the same amount. Better than the paper: the vision keeps
    /// whole rear tires until phase 3.
    pub fn with_clearance(
        mech: &Mechanism,
        gear: &GearGeometry,
        target: &GearPose,
        camera_mm: DVec3,
        margin_mm: f64,
    ) -> Result<Self, PlanError> {
        let mut plan = Self::new(mech, gear, target)?;
        if !margin_mm.is_finite() || margin_mm < 0.0 {
            return Err(PlanError::NonFinite("clearance margin"));
        }
        let centres = gear.tire_centres();
        let mut worst = f64::INFINITY;
        for phase in [Phase::Raised, Phase::Tilted] {
            for c in [centres[2], centres[3]] {
                let clearance = sight_line_clearance(
                    mech,
                    &plan.pose(phase),
                    camera_mm,
                    target.to_nav(c),
                    gear.tire_radius_mm,
                )?;
                worst = worst.min(clearance);
            }
        }
        let lower = margin_mm - worst;
        if lower > 0.0 {
            // The clearance is measured perpendicular to a line rising at about β_C:
            // lowering by `lower / cos β_C` along Z1 gains `lower`.
            let dz = lower / plan.eq4.beta_c.cos();
            for k in [1, 2] {
                plan.poses[k].position_mm.z += dz;
            }
            let start_z = plan.poses[0].position_mm.z;
            if plan.poses[1].position_mm.z > start_z {
                return Err(PlanError::Infeasible {
                    phase: Phase::Raised,
                    reason: format!(
                        "keeping F {margin_mm} mm below the sight lines leaves no rise from phase 1"
                    ),
                });
            }
        }
        Ok(plan)
    }

    /// Eq. 4's numbers behind this plan.
    pub fn eq4(&self) -> &Eq4 {
        &self.eq4
    }

    /// The desired pose of O3 at `phase`.
    pub fn pose(&self, phase: Phase) -> ChaserPose {
        self.poses[usize::from(phase.number() - 1)]
    }

    /// Checks that the foremost point F clears the sight lines from `camera_mm` to both
    /// rear tires (B and C, from the gear and `target`) at phases 1-3, allowing
    /// `tolerance_mm` of overlap. The first blocked phase and tire is the error.
    pub fn check_sight_line(
        &self,
        mech: &Mechanism,
        gear: &GearGeometry,
        target: &GearPose,
        camera_mm: DVec3,
        tolerance_mm: f64,
    ) -> Result<(), PlanError> {
        let centres = gear.tire_centres();
        for phase in [Phase::Start, Phase::Raised, Phase::Tilted] {
            for (tire, centre) in [(TireId::RearB, centres[2]), (TireId::RearC, centres[3])] {
                let clearance = sight_line_clearance(
                    mech,
                    &self.pose(phase),
                    camera_mm,
                    target.to_nav(centre),
                    gear.tire_radius_mm,
                )
                .map_err(|e| match e {
                    PlanError::Infeasible { reason, .. } => PlanError::Infeasible { phase, reason },
                    other => other,
                })?;
                if clearance < -tolerance_mm {
                    return Err(PlanError::SightLineBlocked {
                        phase,
                        tire,
                        clearance_mm: clearance,
                    });
                }
            }
        }
        Ok(())
    }
}

/// The chaser's foremost point F in O1, mm.
pub fn foremost_point(mech: &Mechanism, chaser: &ChaserPose) -> DVec3 {
    chaser.to_nav(mech.foremost_offset())
}

/// Elevation (radians, positive up) of the lower tangent from `camera_mm` to a tire of
/// radius `tire_radius_mm` centred at `tire_centre_mm`, in the vertical plane through the
/// camera and the tire's centre: the sight line to the tire's lowest visible point.
/// For a tire h_CT above the camera at X1 = L_T1 + R_T1 this is eq. 4's β_C.
pub fn lower_tangent_elevation(
    camera_mm: DVec3,
    tire_centre_mm: DVec3,
    tire_radius_mm: f64,
) -> Result<f64, PlanError> {
    let rel = tire_centre_mm - camera_mm;
    if !rel.is_finite() || !tire_radius_mm.is_finite() {
        return Err(PlanError::NonFinite("camera or tire"));
    }
    let rho = rel.x.hypot(rel.y);
    let d = rel.length();
    if d <= tire_radius_mm || rho <= 0.0 {
        return Err(PlanError::Infeasible {
            phase: Phase::Start,
            reason: format!(
                "no sight line: the tire centre is {d:.2} mm from the camera (radius {tire_radius_mm:.2} mm)"
            ),
        });
    }
    Ok((-rel.z).atan2(rho) - (tire_radius_mm / d).asin())
}

/// Signed distance (mm) of the chaser's foremost point F below the sight line from the
/// camera (at `camera_mm`, O1's origin in the paper) to a rear tire's lowest visible
/// point: positive when F is below the line, clear; negative when F hides the tire's
/// lowest part. Measured in the vertical plane through the camera and the tire's centre
/// (F is projected onto it); the tire is taken as a circle of radius r in that plane,
/// exact for a tire straight ahead and a close approximation a few degrees off axis.
/// The camera's elevation λ does not enter: the sight line is fixed by the tire.
pub fn sight_line_clearance(
    mech: &Mechanism,
    chaser: &ChaserPose,
    camera_mm: DVec3,
    tire_centre_mm: DVec3,
    tire_radius_mm: f64,
) -> Result<f64, PlanError> {
    if !chaser.is_finite() {
        return Err(PlanError::NonFinite("chaser pose"));
    }
    let elevation = lower_tangent_elevation(camera_mm, tire_centre_mm, tire_radius_mm)?;
    let rel = tire_centre_mm - camera_mm;
    let azimuth = DVec3::new(rel.x, rel.y, 0.0).normalize_or_zero();
    let f = foremost_point(mech, chaser) - camera_mm;
    let rho = f.dot(azimuth);
    let up = -f.z;
    Ok(rho * elevation.sin() - up * elevation.cos())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A mechanism consistent with Fig. 8 for the target at rest at (400, 0, −111.2).
    fn mech() -> Mechanism {
        let a_c = 80.0;
        let beta0 = 30f64.to_radians();
        Mechanism {
            l_c0_mm: 400.0 - a_c * beta0.cos(),
            h_c_mm: a_c * beta0.sin(),
            a_c_mm: a_c,
            beta0,
            h_t_mm: 55.0,
            h_ct_mm: 111.2,
        }
    }

    fn target() -> GearPose {
        GearPose {
            position_mm: DVec3::new(400.0, 0.0, -111.2),
            ..GearPose::default()
        }
    }

    fn plan() -> ChasePlan {
        ChasePlan::new(&mech(), &GearGeometry::default(), &target()).unwrap()
    }

    #[test]
    fn eq4_matches_hand_numbers() {
        let e = *plan().eq4();
        // d = hypot(111.2, 499.17) = 511.40; β1 = 12.559°, β2 = acos(30/511.40) = 86.637°.
        assert!((e.beta1.to_degrees() - 12.5589).abs() < 1e-3, "{e:?}");
        assert!((e.beta2.to_degrees() - 86.6365).abs() < 1e-3, "{e:?}");
        assert!((e.beta_c.to_degrees() - 9.1954).abs() < 1e-3, "{e:?}");
        let m = mech();
        assert!((e.h_c_rise_mm - m.l_c0_mm * e.beta_c.tan()).abs() < 1e-9);
        // β_b = 90° − β0 + β_C/2.
        assert!((e.beta_b - (90f64.to_radians() - m.beta0 + 0.5 * e.beta_c)).abs() < 1e-12);
        let chord = 2.0 * m.a_c_mm * (0.5 * e.beta_c).sin();
        assert!((e.h_cx_mm.hypot(e.h_cz_mm) - chord).abs() < 1e-9);
        assert!(e.h_cx_mm > 0.0 && e.h_cz_mm > 0.0);
    }

    #[test]
    fn eq4_beta_c_is_the_lower_tangent() {
        let m = mech();
        let g = GearGeometry::default();
        let e = Eq4::solve(&m, 400.0, g.rear_offset_mm(), g.tire_radius_mm).unwrap();
        let d_point = DVec3::new(400.0 + g.rear_offset_mm(), 0.0, -m.h_ct_mm);
        let tangent = lower_tangent_elevation(DVec3::ZERO, d_point, g.tire_radius_mm).unwrap();
        assert!((tangent - e.beta_c).abs() < 1e-12);
    }

    #[test]
    fn phases_follow_the_paper_displacements() {
        let p = plan();
        let e = *p.eq4();
        let m = mech();
        let [p1, p2, p3, p4] = Phase::ALL.map(|ph| p.pose(ph));
        // Phase 1: under O2, level.
        assert!((p1.position_mm.x - 400.0).abs() < 1e-12 && p1.pitch_deg == 0.0);
        // 1 → 2: straight up by h_C.
        let d12 = p2.position_mm - p1.position_mm;
        assert!((d12 - DVec3::new(0.0, 0.0, -e.h_c_rise_mm)).length() < 1e-12);
        // 2 → 3: +X1 by H_CX, −Z1 by H_CZ, far end up by β_C.
        let d23 = p3.position_mm - p2.position_mm;
        assert!((d23 - DVec3::new(e.h_cx_mm, 0.0, -e.h_cz_mm)).length() < 1e-12);
        assert!((p3.pitch_deg - e.beta_c.to_degrees()).abs() < 1e-12);
        // 3 → 4: −X1 by H_CX and up by the paper's rise; O3 at H_T below O2.
        let d34 = p4.position_mm - p3.position_mm;
        assert!((d34.x + e.h_cx_mm).abs() < 1e-9, "{d34:?}");
        assert!(
            (-d34.z - e.paper_rise_3_to_4_mm(&m)).abs() < 1e-9,
            "{d34:?}"
        );
        assert!((p4.position_mm - DVec3::new(400.0, 0.0, -111.2 + m.h_t_mm)).length() < 1e-9);
    }

    #[test]
    fn tilt_is_a_rotation_about_the_foremost_point() {
        let p = plan();
        let m = mech();
        let f2 = foremost_point(&m, &p.pose(Phase::Raised));
        let f3 = foremost_point(&m, &p.pose(Phase::Tilted));
        assert!((f2 - f3).length() < 1e-9, "{f2:?} {f3:?}");
        // Phase 1's F is level with the camera at X1 = L_C0 (Fig. 8).
        let f1 = foremost_point(&m, &p.pose(Phase::Start));
        assert!(
            (f1 - DVec3::new(m.l_c0_mm, 0.0, 0.0)).length() < 1e-9,
            "{f1:?}"
        );
    }

    #[test]
    fn planned_phase3_clears_the_side_view_sight_line_and_a_level_pose_does_not() {
        let p = plan();
        let m = mech();
        let g = GearGeometry::default();
        // Eq. 4's side view: the sight line to the rear tires' midpoint D.
        let d = target().to_nav(DVec3::new(g.rear_offset_mm(), 0.0, 0.0));
        let r = g.tire_radius_mm;
        let tilted = p.pose(Phase::Tilted);
        let planned = sight_line_clearance(&m, &tilted, DVec3::ZERO, d, r).unwrap();
        assert!(planned > -1e-9, "planned clearance {planned}");
        let naive = ChaserPose {
            pitch_deg: 0.0,
            ..tilted
        };
        let level = sight_line_clearance(&m, &naive, DVec3::ZERO, d, r).unwrap();
        assert!(level < -5.0, "level clearance {level}");
        // Phase 1 is well below the line.
        let start = sight_line_clearance(&m, &p.pose(Phase::Start), DVec3::ZERO, d, r).unwrap();
        assert!(start > 50.0, "{start}");
    }

    #[test]
    fn real_rear_tires_sit_slightly_lower_than_the_side_view() {
        // B and C are off the X1-Z1 plane: their lower tangents are lower than D's, so
        // eq. 4's F overlaps them by a few mm (measured 2.9 mm). Reported, not hidden.
        let p = plan();
        let (m, g, t) = (mech(), GearGeometry::default(), target());
        let err = p
            .check_sight_line(&m, &g, &t, DVec3::ZERO, 0.0)
            .unwrap_err();
        match err {
            PlanError::SightLineBlocked {
                phase,
                clearance_mm,
                ..
            } => {
                eprintln!("B/C clearance {clearance_mm:.3} mm");
                assert_eq!(phase, Phase::Raised);
                assert!((-4.0..-1.0).contains(&clearance_mm), "{clearance_mm}");
            }
            other => panic!("{other}"),
        }
        assert!(p.check_sight_line(&m, &g, &t, DVec3::ZERO, 4.0).is_ok());
    }

    #[test]
    fn with_clearance_keeps_both_rear_tires_clear() {
        let (m, g, t) = (mech(), GearGeometry::default(), target());
        let p = ChasePlan::with_clearance(&m, &g, &t, DVec3::ZERO, 3.0).unwrap();
        // Now no overlap at all, and at least 3 mm of clearance (within rounding).
        assert!(p.check_sight_line(&m, &g, &t, DVec3::ZERO, -2.99).is_ok());
        let paper = plan();
        let dz = p.pose(Phase::Raised).position_mm.z - paper.pose(Phase::Raised).position_mm.z;
        assert!(dz > 0.0 && dz < 10.0, "lowered by {dz} mm");
        assert_eq!(p.pose(Phase::Docked), paper.pose(Phase::Docked));
    }

    #[test]
    fn infeasible_plans_name_the_phase() {
        let g = GearGeometry::default();
        // Docking pose too low: phase 3 would overshoot it.
        let m = Mechanism {
            h_t_mm: 120.0,
            ..mech()
        };
        let e = ChasePlan::new(&m, &g, &target()).unwrap_err();
        assert!(
            matches!(
                e,
                PlanError::Infeasible {
                    phase: Phase::Tilted,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("phase 3"), "{e}");
        // The sight line does not rise: the tire hangs too low.
        let m = Mechanism {
            h_ct_mm: 1.0,
            ..mech()
        };
        let e = Eq4::solve(&m, 400.0, g.rear_offset_mm(), g.tire_radius_mm).unwrap_err();
        assert!(
            e.to_string().contains("phase 2") && e.to_string().contains("β_C"),
            "{e}"
        );
        // The camera inside the tire: no real β2.
        let e = Eq4::solve(
            &mech(),
            -g.rear_offset_mm() + 1.0,
            g.rear_offset_mm(),
            500.0,
        )
        .unwrap_err();
        assert!(e.to_string().contains("no real β_C"), "{e}");
        // Inconsistent mechanism.
        let m = Mechanism {
            h_c_mm: 10.0,
            ..mech()
        };
        assert!(matches!(
            m.validate(),
            Err(PlanError::InvalidMechanism {
                field: "h_c_mm",
                ..
            })
        ));
        let m = Mechanism {
            beta0: f64::NAN,
            ..mech()
        };
        assert!(m.validate().is_err());
        let bad = GearPose {
            position_mm: DVec3::new(f64::NAN, 0.0, 0.0),
            ..target()
        };
        assert!(matches!(
            ChasePlan::new(&mech(), &g, &bad),
            Err(PlanError::NonFinite(_))
        ));
    }

    #[test]
    fn docking_pose_follows_the_gear_attitude() {
        let t = GearPose {
            roll_deg: 3.0,
            pitch_deg: -2.0,
            yaw_deg: 5.0,
            ..target()
        };
        let p = ChasePlan::new(&mech(), &GearGeometry::default(), &t).unwrap();
        let d = p.pose(Phase::Docked);
        assert_eq!((d.roll_deg, d.pitch_deg, d.yaw_deg), (3.0, -2.0, 5.0));
        // O3 on the gear's z2 axis, H_T from O2.
        let rel = t.nav_from_gear().transpose() * (d.position_mm - t.position_mm);
        assert!((rel - DVec3::new(0.0, 0.0, mech().h_t_mm)).length() < 1e-9);
    }

    proptest! {
        #[test]
        fn plans_are_finite_or_errors(
            x in 200.0f64..700.0, z in -200.0f64..-40.0,
            a_c in 20.0f64..200.0, beta0_deg in 5.0f64..80.0,
            h_ct in 20.0f64..250.0, h_t in 10.0f64..200.0, l_c0 in 100.0f64..900.0,
        ) {
            let beta0 = beta0_deg.to_radians();
            let m = Mechanism { l_c0_mm: l_c0, h_c_mm: a_c * beta0.sin(), a_c_mm: a_c, beta0, h_t_mm: h_t, h_ct_mm: h_ct };
            let t = GearPose { position_mm: DVec3::new(x, 0.0, z), ..GearPose::default() };
            if let Ok(p) = ChasePlan::new(&m, &GearGeometry::default(), &t) {
                for ph in Phase::ALL {
                    prop_assert!(p.pose(ph).is_finite());
                }
                let f2 = foremost_point(&m, &p.pose(Phase::Raised));
                let f3 = foremost_point(&m, &p.pose(Phase::Tilted));
                prop_assert!((f2 - f3).length() < 1e-6);
            }
        }
    }
}
