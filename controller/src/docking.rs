//! The seam between a docking controller and whatever flies it (paper Fig. 4: Console 2
//! takes the camera's frames and its own platform's state, and sends the platform a
//! command every 0.04 s and the locking mechanism its order).
//!
//! [`DockingController`] is all an episode knows of a controller: frames in (each with
//! the time it was taken, delivered once the solve latency has passed), the chaser's own
//! pose from its leg encoders in, set points and a lock request out. [`PaperController`]
//! is the paper's (vision, P3P, eq. 4 plan, eq. 5-8 prediction, eq. 9-10 speed); a user
//! plugs in another by implementing the trait in their own crate, which needs only this
//! one. Nothing here sees the simulator.

use crate::gear::GearPose;
use crate::guidance::{ChaseParams, Chaser, ChaserPose, Command, Stage};
use crate::locate::Locator;
use crate::vision::Frame;

/// What a controller made of one frame (for the record; the controller keeps its pose).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameReport {
    /// The gear's pose it solved (O2 in O1), if any.
    pub pose: Option<GearPose>,
    /// Keypoints A, B, C found, pixels.
    pub keypoints_px: Option<[[f64; 2]; 3]>,
    /// Tires found (4 when located).
    pub tires_found: usize,
    /// Why no pose, in words.
    pub error: Option<String>,
}

/// Whether a controller is still chasing.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerStatus {
    /// Chasing (or waiting, or docking).
    Active,
    /// It lost the target: the episode ends as `lost_target` with this reason.
    Lost(String),
    /// It cannot plan a chase: the episode ends as `lost_target` with this reason.
    Infeasible(String),
}

/// A docking controller: frames and its own encoders in, set points and a lock out.
pub trait DockingController {
    /// A camera frame taken at `taken_s`, delivered at `now_s` (after the solve
    /// latency).
    fn on_frame(&mut self, now_s: f64, taken_s: f64, frame: &Frame<'_>) -> FrameReport;
    /// The chaser's own pose at `now_s` from its leg encoders (`None`: no reading).
    fn on_encoders(&mut self, now_s: f64, own: Option<ChaserPose>);
    /// The set point sent at `now_s` (the pose for one command period later) and whether
    /// to lock.
    fn command(&mut self, now_s: f64) -> Command;
    /// Whether it is still chasing.
    fn status(&self) -> ControllerStatus {
        ControllerStatus::Active
    }
    /// Its prediction of the gear at `t_s` while it chases (for the record and the
    /// prediction-error figures); `None` when it has none or is not chasing.
    fn predicted_target(&self, _t_s: f64) -> Option<GearPose> {
        None
    }
    /// The time the newest frame it used was taken, s: the blind time runs from there.
    fn last_frame_used_s(&self) -> Option<f64> {
        None
    }
    /// Frames it solved but did not trust.
    fn frames_dropped(&self) -> usize {
        0
    }
}

/// The paper's controller: [`Locator`] (III-A1, III-B) and [`Chaser`] (III-A2, IV).
#[derive(Debug)]
pub struct PaperController {
    locator: Locator,
    chaser: Chaser,
    prior: Option<GearPose>,
    lost_timeout_s: f64,
}

impl PaperController {
    /// The controller with its vision and its chase.
    pub fn new(locator: Locator, chaser: Chaser, params: &ChaseParams) -> Self {
        Self {
            locator,
            chaser,
            prior: None,
            lost_timeout_s: params.lost_timeout_s,
        }
    }

    /// The chase state machine.
    pub fn chaser(&self) -> &Chaser {
        &self.chaser
    }
}

impl DockingController for PaperController {
    fn on_frame(&mut self, now_s: f64, taken_s: f64, frame: &Frame<'_>) -> FrameReport {
        let report = match self.locator.locate(frame, self.prior.as_ref()) {
            Ok(loc) => FrameReport {
                pose: Some(*loc.pose()),
                keypoints_px: Some(loc.keypoints_px.map(|p| [p.x, p.y])),
                tires_found: 4,
                error: None,
            },
            Err(e) => FrameReport {
                pose: None,
                keypoints_px: None,
                tires_found: match &e {
                    crate::Error::TooFewTires { found } => *found,
                    crate::Error::NoContrast { .. } => 0,
                    _ => 4,
                },
                error: Some(e.to_string()),
            },
        };
        if report.pose.is_some() {
            self.prior = report.pose;
        }
        self.chaser
            .measurement(now_s, taken_s, report.pose.as_ref());
        report
    }

    fn on_encoders(&mut self, now_s: f64, own: Option<ChaserPose>) {
        self.chaser.own_pose_at(now_s, own);
    }

    fn command(&mut self, now_s: f64) -> Command {
        self.chaser.step(now_s)
    }

    fn status(&self) -> ControllerStatus {
        match self.chaser.stage() {
            Stage::Lost => ControllerStatus::Lost(format!(
                "no pose for more than {} s (controller.lost_target_timeout_s)",
                self.lost_timeout_s
            )),
            Stage::Infeasible => ControllerStatus::Infeasible(format!(
                "no feasible chase plan for the predicted pose: {}",
                self.chaser
                    .last_plan_error()
                    .map_or_else(String::new, |e| e.to_string())
            )),
            _ => ControllerStatus::Active,
        }
    }

    fn predicted_target(&self, t_s: f64) -> Option<GearPose> {
        match self.chaser.stage() {
            Stage::Chasing
            | Stage::Poised { .. }
            | Stage::Catching { .. }
            | Stage::Docking { .. } => self.chaser.predictor().predict(t_s),
            _ => None,
        }
    }

    fn last_frame_used_s(&self) -> Option<f64> {
        self.chaser.last_taken_s()
    }

    fn frames_dropped(&self) -> usize {
        self.chaser.dropped_measurements()
    }
}
