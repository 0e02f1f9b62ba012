//! Guidance of the chaser (paper III-A2 and IV): pure math, no simulator, no ground truth.
//!
//! - [`plan`]: the four-phase chase plan of Fig. 8 and eq. 4, the sight-line clearance;
//! - [`predict`]: the target's pose ahead of time (eq. 5-8: linear, Kalman, sinusoid fit);
//! - [`speed`]: the chaser's Z speed profile (eq. 9-10);
//! - [`chase`]: the state machine flying the chase from solved poses to O3 commands.

pub mod chase;
pub mod plan;
pub mod predict;
pub mod speed;

pub use chase::{ChaseParams, Chaser, Command, OwnKinematics, Stage};
pub use plan::{
    ChasePlan, ChaserPose, Eq4, Mechanism, Phase, PlanError, foremost_point,
    lower_tangent_elevation, sight_line_clearance,
};
pub use predict::{
    KalmanParams, PosePredictor, PredictorKind, ScalarPredictor, SinusoidParams, StepTiming,
    UpdateOutcome, step_timing,
};
pub use speed::{SpeedError, ZProfile, ZState};
