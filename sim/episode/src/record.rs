//! What one docking episode records: its outcome and metrics (`episode.json`), one row per
//! command period (`trajectory.csv`), one entry per camera frame, and the prediction
//! error at each measurement (paper Fig. 19).

use controller::gear::GearPose;
use controller::guidance::ChaserPose;
use serde::Serialize;

use docksim_world::contacts::ContactEvent;

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// All three tires locked within tolerance, no undesired collision before.
    Docked,
    /// An undesired collision (the gear or the target platform against the chaser's
    /// gripper, mechanism or platform) before the lock.
    Collided,
    /// The lock was attempted with a tire outside its capture zone.
    Missed,
    /// No pose for longer than the scene's `lost_target_timeout_s` during the chase.
    LostTarget,
    /// The episode's duration ran out.
    Timeout,
}

impl Outcome {
    /// The snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Docked => "docked",
            Self::Collided => "collided",
            Self::Missed => "missed",
            Self::LostTarget => "lost_target",
            Self::Timeout => "timeout",
        }
    }
}

/// One row per command period.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sample {
    /// Simulated time, s.
    pub t_s: f64,
    /// The gear's true pose, O2 in O1 (ground truth, for the record only).
    pub target_true: GearPose,
    /// The latest pose the controller has received (measured by vision), if any.
    pub target_measured: Option<GearPose>,
    /// The controller's prediction of the gear at this time, if any.
    pub target_predicted: Option<GearPose>,
    /// The gripper's true pose, O3 in O1 (ground truth; angles as the gear's).
    pub chaser_true: ChaserPose,
    /// The pose of O3 in O1 the controller commanded.
    pub chaser_commanded: ChaserPose,
    /// The chase phase the controller is in (1-4; 0 waiting for its first poses).
    pub phase: u8,
}

/// One camera frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameRecord {
    /// When it was taken, s.
    pub t_s: f64,
    /// Tire blobs the vision found (0-4; the merged front pair counts as two).
    pub tires_found: usize,
    /// Whether a pose came out of it.
    pub located: bool,
    /// Why not, when it did not.
    pub error: Option<String>,
    /// The keypoints A, B, C found, pixels.
    pub keypoints_px: Option<[[f64; 2]; 3]>,
    /// How the pose was found: `tracked` (outline fit from the prediction), `blobs`
    /// (the paper's chain, then the fit) or `hypotheses` (cold start, overlapping tires).
    pub method: Option<controller::locate::Method>,
    /// RMS of the outline fit, pixels.
    pub rms_px: Option<f64>,
    /// Standard deviations of the pose from the outline fit.
    pub std: Option<controller::pose::fit::PoseStd>,
}

/// The prediction error at one measurement (Fig. 19): what the controller had predicted
/// for the measurement's time, before it arrived, against what it measured and the truth.
/// Recorded while the prediction steers the chaser (chasing, catching, docking).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictionCheck {
    /// The measurement's time (when the frame was taken), s.
    pub t_s: f64,
    /// Predicted Z for that time, mm.
    pub predicted_z_mm: f64,
    /// Measured Z, mm.
    pub measured_z_mm: f64,
    /// True Z at that time, mm.
    pub true_z_mm: f64,
}

/// The episode's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Each keypoint's (A, B, C) distance from its capture zone's centre at the lock
    /// attempt, mm.
    pub docking_errors_mm: Option<[f64; 3]>,
    /// The largest of them, mm.
    pub docking_error_mm: Option<f64>,
    /// Time of the lock, s.
    pub time_to_dock_s: Option<f64>,
    /// Peak magnitude of the commanded O3 acceleration over the chase, mm/s².
    pub peak_commanded_accel_mm_s2: f64,
    /// Peak |commanded Z1 acceleration| during the speed-controlled chase (phases 1-3;
    /// eq. 9-10 keep it small and near constant), mm/s².
    pub peak_chase_z_accel_mm_s2: f64,
    /// Peak magnitude of the true O3 acceleration (0.04 s differences), mm/s².
    pub peak_accel_mm_s2: f64,
    /// Largest |predicted − measured| Z over the measurements (Fig. 19), mm.
    pub max_prediction_error_mm: Option<f64>,
    /// Largest |predicted − true| Z over the measurements, mm.
    pub max_prediction_error_true_mm: Option<f64>,
    /// Frames taken and frames located.
    pub frames: usize,
    /// Frames that gave a pose.
    pub frames_located: usize,
    /// Poses the controller dropped: their frame was taken after the final move began.
    pub frames_dropped: usize,
    /// Times the final move was put off for another frame: the predictor had missed the
    /// newest frame, from as far back as the move would be blind, by more than half the
    /// capture envelope ([`controller::guidance::chase::CATCH_GATE_MM`]).
    pub catches_put_off: usize,
    /// Frames the controller took as its region of interest alone (the camera effects
    /// computed only there, [`controller::docking::DockingController::frame_region`]).
    pub frames_in_part: usize,
    /// Frames it was handed in part and then asked for whole (its fit strayed outside
    /// the region, or it lost track and searched from scratch).
    pub frames_in_part_retried: usize,
    /// Blind time: from the newest frame the controller used to the lock attempt, s
    /// (paper V-A: the third stage lasts less than T_s); `None` without a lock attempt.
    pub blind_s: Option<f64>,
    /// The undesired collisions, in order.
    pub collisions: Vec<ContactEvent>,
}

/// A camera frame kept for the contact sheet: time, frame, keypoints found.
pub type KeptFrame = (f64, image::RgbaImage, Option<[[f64; 2]; 3]>);

/// The settings an episode ran with (`episode.json`'s `settings`; fields in the file's
/// key order).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct EpisodeSettings {
    /// The gripper's capture tolerance, mm.
    pub capture_tolerance_mm: f64,
    /// Command period, s.
    pub command_period_s: f64,
    /// Commands the chaser's platform clamped to its stroke or speed.
    pub commands_clamped: usize,
    /// Commands the chaser's platform refused.
    pub commands_refused: usize,
    /// Longest episode, s.
    pub duration_s: f64,
    /// Mean speed of the final blind move, mm/s.
    pub final_speed_mm_s: f64,
    /// Phase-3 arrival speed, mm/s.
    pub phase3_speed_mm_s: f64,
    /// Physics step, s.
    pub physics_dt_s: f64,
    /// T_s, s.
    pub pose_period_s: f64,
    /// Whether the Z prediction was on (the paper's controller; `None` for another).
    pub prediction: Option<bool>,
    /// The predictor's name (the paper's controller; `None` for another).
    pub predictor: Option<String>,
    /// The render adapter's name.
    pub renderer: String,
    /// Scene name.
    pub scene: String,
    /// Master seed.
    pub seed: u64,
    /// Solve latency, s.
    pub solve_latency_s: f64,
}

/// Everything one episode produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeRecord {
    /// How it ended.
    pub outcome: Outcome,
    /// Why, in words.
    pub reason: String,
    /// Simulated time at the end, s.
    pub end_s: f64,
    /// The figures.
    pub metrics: Metrics,
    /// The settings used (scene name, seed, prediction, predictor, T_s, latency...).
    pub settings: EpisodeSettings,
    /// Wall time of the episode, s.
    pub wall_s: f64,
    /// One row per command period.
    #[serde(skip)]
    pub samples: Vec<Sample>,
    /// One entry per frame.
    #[serde(skip)]
    pub frames: Vec<FrameRecord>,
    /// One entry per measurement.
    #[serde(skip)]
    pub predictions: Vec<PredictionCheck>,
    /// Camera frames kept for the contact sheet.
    #[serde(skip)]
    pub kept_frames: Vec<KeptFrame>,
}
