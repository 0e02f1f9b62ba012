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

use glam::{DVec2, DVec3};

use crate::camera::Camera;
use crate::gear::GearPose;
use crate::guidance::{ChaseParams, Chaser, ChaserPose, Command, Mechanism, Stage, foremost_point};
use crate::locate::{Hints, Locator, Method};
use crate::pose::fit::{Occluder, PoseStd};
use crate::vision::{Frame, PixelRect};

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
    /// How the pose was found (tracked, blobs, hypotheses).
    pub method: Option<Method>,
    /// RMS distance of the tires' outlines from the frame's edges at the pose, pixels.
    pub rms_px: Option<f64>,
    /// Standard deviations of the pose from its outline fit.
    pub std: Option<PoseStd>,
    /// It was handed a partial frame (its [`DockingController::frame_region`]) and needs
    /// the whole one: it changed nothing, and the caller hands it the whole frame next.
    pub needs_whole_frame: bool,
}

/// The image region the chaser's own body covers, as the camera (at O1) sees it: the
/// half-plane below the image of the mechanism's top edge through F, taken as a line
/// along Y1 (as wide as the image, so wider than the mechanism: a conservative mask).
/// `None` when F is not in front of the camera.
pub fn own_body_occluder(camera: &Camera, mech: &Mechanism, own: &ChaserPose) -> Option<Occluder> {
    let f = foremost_point(mech, own);
    let mut top: Vec<DVec2> = (-12..=12)
        .filter_map(|k| {
            camera
                .project_nav(f + DVec3::new(0.0, 50.0 * k as f64, 0.0))
                .ok()
        })
        .collect();
    if top.len() < 2 {
        return None;
    }
    top.sort_by(|a, b| a.x.total_cmp(&b.x));
    // Extend the edge beyond the image at both ends, then close below the image.
    let (w, h) = (camera.width_px as f64, camera.height_px as f64);
    let far = 4.0 * (w + h);
    let extend = |a: DVec2, b: DVec2, x: f64| {
        let d = b - a;
        if d.x.abs() < 1e-9 {
            DVec2::new(x, a.y)
        } else {
            a + d * ((x - a.x) / d.x)
        }
    };
    let n = top.len();
    let left = extend(top[0], top[1], -far);
    let right = extend(top[n - 2], top[n - 1], w + far);
    let mut polygon = vec![left];
    polygon.extend(top);
    polygon.push(right);
    polygon.push(DVec2::new(w + far, h + far));
    polygon.push(DVec2::new(-far, h + far));
    Some(Occluder {
        polygon_px: polygon,
    })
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
    /// The pixels it will read of the frame taken at `taken_s`, asked just before
    /// [`Self::on_frame`], so the camera may read out only those (a region of interest)
    /// and hand over a partial frame ([`Frame::with_coverage`]). A controller handed a
    /// partial frame either makes of it exactly what it would of the whole frame or
    /// returns a report with [`FrameReport::needs_whole_frame`] having changed nothing.
    /// `None` (the default): the whole frame.
    fn frame_region(&self, _taken_s: f64) -> Option<Vec<PixelRect>> {
        None
    }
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
    /// Times it put its final move off for another frame.
    fn catches_put_off(&self) -> usize {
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

    /// The pose tracking starts from for a frame taken at `taken_s`: the prediction for
    /// that time, else the last pose.
    fn tracking_prior(&self, taken_s: f64) -> Option<GearPose> {
        self.chaser.predictor().predict(taken_s).or(self.prior)
    }
}

impl DockingController for PaperController {
    fn frame_region(&self, taken_s: f64) -> Option<Vec<PixelRect>> {
        // Where tracking reads; from scratch (no prior) the whole frame.
        let prior = self.tracking_prior(taken_s)?;
        self.locator.tracking_region(&prior)
    }

    fn on_frame(&mut self, now_s: f64, taken_s: f64, frame: &Frame<'_>) -> FrameReport {
        // Tracking from the prediction for the frame's time (else the last pose), with
        // the region its own body covers at that time masked out.
        let predicted = self.tracking_prior(taken_s);
        let occluders: Vec<Occluder> = self
            .chaser
            .own_pose_before(taken_s)
            .and_then(|own| {
                own_body_occluder(self.locator.camera(), &self.chaser.params().mechanism, &own)
            })
            .into_iter()
            .collect();
        let hints = Hints {
            prior: predicted.as_ref(),
            previous: self.prior.as_ref(),
            occluders: &occluders,
        };
        let report = match self.locator.locate_with(frame, &hints) {
            Err(crate::Error::FrameIncomplete) => {
                return FrameReport {
                    needs_whole_frame: true,
                    ..FrameReport::default()
                };
            }
            Ok(loc) => FrameReport {
                pose: Some(*loc.pose()),
                keypoints_px: Some(loc.keypoints_px.map(|p| [p.x, p.y])),
                tires_found: 4,
                error: None,
                method: Some(loc.method),
                rms_px: loc.fit.as_ref().map(|f| f.rms_px),
                std: loc.fit.as_ref().map(|f| f.std),
                needs_whole_frame: false,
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
                ..FrameReport::default()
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

    fn catches_put_off(&self) -> usize {
        self.chaser.catches_put_off()
    }
}
