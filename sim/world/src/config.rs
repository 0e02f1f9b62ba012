//! The world's configuration: what the testbed is built from, as plain data. A scene file
//! (the `sim` crate's `scene` module) holds these sections and builds a [`WorldConfig`];
//! the world knows nothing of the file format, as Rapier's core knows nothing of its URDF
//! and MJCF loaders.

use controller::gear::{GearGeometry, GearPose};
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::stewart::StewartGeometry;

/// A configuration value the world cannot use: the field (its path in a scene file) and
/// why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid `{field}`: {reason}")]
pub struct ConfigIssue {
    /// The field, e.g. `physics.motor_gains`.
    pub field: String,
    /// Why it is wrong.
    pub reason: String,
}

impl ConfigIssue {
    /// An issue with `field`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// The target's platform and the gear it carries, at rest (paper II-A): an upside-down
/// Stewart platform whose base hangs above the gear (its own z axis points down, +Z1).
#[derive(Debug, Clone, PartialEq)]
pub struct TargetRig {
    /// The gear frame O2 in O1 at rest, mm.
    pub rest_position_mm: [f64; 3],
    /// Roll, pitch, yaw of O2 at rest, degrees.
    pub rest_attitude_deg: [f64; 3],
    /// From the top plate's joint plane down to O2 (the gear's struts), mm.
    pub gear_drop_mm: f64,
    /// The platform.
    pub platform: StewartGeometry,
}

impl TargetRig {
    /// The gear's rest pose.
    pub fn rest_pose(&self) -> GearPose {
        let [x, y, z] = self.rest_position_mm;
        let [roll_deg, pitch_deg, yaw_deg] = self.rest_attitude_deg;
        GearPose {
            position_mm: DVec3::new(x, y, z),
            roll_deg,
            pitch_deg,
            yaw_deg,
        }
    }
}

/// Everything the testbed is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// The landing gear's tires.
    pub gear: GearGeometry,
    /// The target platform.
    pub target: TargetRig,
    /// The chaser platform, gripper and mechanism.
    pub chaser: ChaserConfig,
    /// The physics step and gains.
    pub physics: PhysicsConfig,
    /// Whether the chaser's set points come from a controller at intervals (then its
    /// motion controller interpolates them to every step) rather than held.
    pub chaser_commanded: bool,
}

/// The gripper on the chaser's top plate: three cradles under the three gear points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperConfig {
    /// From the chaser's top joint plane up to the cradles' plane (O3), mm.
    pub height_mm: f64,
    /// Half-width of each cradle's capture zone: a tire within it can be locked, mm
    /// (paper V-A: the mechanism's 4 mm redundancy). It sizes the V-groove cradles too.
    pub capture_tolerance_mm: f64,
    /// A tire pressing its cradle harder than this is a collision, N. Default 140 N: the
    /// quasi-static contact limit of ISO/TS 15066 (Table A.2, hands and fingers), the
    /// usual bound for a contact that harms nothing it touches.
    #[serde(default = "default_contact_force_limit")]
    pub contact_force_limit_n: f64,
}

fn default_contact_force_limit() -> f64 {
    140.0
}

/// The chaser's docking-mechanism dimensions of paper III-A2, eq. 4 (Fig. 8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MechanismConfig {
    /// L_C0: X1 distance from the mechanism's foremost point to O1, mm.
    pub l_c0_mm: f64,
    /// H_C: height of the docking mechanism, mm.
    pub h_c_mm: f64,
    /// a_c: distance from the foremost point to O3, mm.
    pub a_c_mm: f64,
    /// β0: angle between a_c and the mechanism's bottom plane, degrees.
    pub beta0_deg: f64,
    /// H_T: Z1 distance from O2 to O3 at phase 4 (docked), mm.
    pub h_t_mm: f64,
    /// h_CT: Z1 distance from O2 to O3 at phase 1 (start), mm.
    pub h_ct_mm: f64,
}

impl MechanismConfig {
    /// The controller's eq. 4 mechanism (angles in radians).
    pub fn to_guidance(&self) -> controller::guidance::Mechanism {
        controller::guidance::Mechanism {
            l_c0_mm: self.l_c0_mm,
            h_c_mm: self.h_c_mm,
            a_c_mm: self.a_c_mm,
            beta0: self.beta0_deg.to_radians(),
            h_t_mm: self.h_t_mm,
            h_ct_mm: self.h_ct_mm,
        }
    }
}

/// The chaser: a Stewart platform on the floor carrying the gripper; the camera is fixed
/// on its base (O1). The platform's own z axis points up (−Z1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChaserConfig {
    /// Centre of the base joint circle in O1, mm.
    pub base_position_mm: [f64; 3],
    /// The platform.
    pub platform: StewartGeometry,
    /// The gripper.
    pub gripper: GripperConfig,
    /// Eq. 4's dimensions.
    pub mechanism: MechanismConfig,
}

/// The physics step and the platforms' motor gains (see `world::rig` for the choice).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Time step, s.
    pub dt_s: f64,
    /// Solver substeps per step.
    pub substeps: u32,
    /// Gauss-Seidel sweeps per substep.
    #[serde(default = "default_pgs")]
    pub pgs_iterations: u32,
    /// Leg motor gains; absent, the gains tuned for this step (`world::rig`) are used.
    #[serde(default)]
    pub motor_gains: Option<GainsConfig>,
}

fn default_pgs() -> u32 {
    6
}

/// Leg motor gains of both platforms (force-based motors).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainsConfig {
    /// Stiffness, N/m.
    pub stiffness_n_per_m: f64,
    /// Damping, N·s/m.
    pub damping_n_s_per_m: f64,
}

impl PhysicsConfig {
    /// The Rapier step.
    pub fn timing(&self) -> crate::rig::PhysicsTiming {
        crate::rig::PhysicsTiming {
            dt_s: self.dt_s,
            substeps: self.substeps as usize,
            pgs_iterations: self.pgs_iterations as usize,
        }
    }

    /// The scene's gains, or those tuned for this step; an error names the field when
    /// neither exists.
    pub fn gains(&self) -> Result<crate::rig::MotorGains, ConfigIssue> {
        use crate::rig::{LegModel, MotorGains};
        if let Some(g) = self.motor_gains {
            return Ok(MotorGains {
                stiffness_n_per_m: g.stiffness_n_per_m,
                damping_n_s_per_m: g.damping_n_s_per_m,
            });
        }
        MotorGains::tuned(LegModel::OneBody, self.timing()).ok_or_else(|| {
            ConfigIssue::new(
                "physics.motor_gains",
                format!(
                    "no gains are tuned for dt {} s, {} substeps, {} sweeps: give them, or use \
                     dt 0.002 s with 1 substep and 6 sweeps (or dt 0.001 s with 1 and 6, or 2 and 2)",
                    self.dt_s, self.substeps, self.pgs_iterations
                ),
            )
        })
    }
}
