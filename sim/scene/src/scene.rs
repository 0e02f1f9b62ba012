//! The scene file: JSON under `scenes/`, units in the key names (`_mm`, `_deg`, `_s`,
//! `_hz`, `_mm_s`), a format version, unknown fields rejected, and every error naming the
//! file, the field's path and the reason.
//!
//! `camera` and `gear` are all that `docksim locate` needs; the testbed's sections
//! (`target`, `chaser`, `controller`, `physics`, `episode`, `noise`) are optional in the
//! file and required by the commands that simulate (`docksim check` says which is missing).

use std::path::{Path, PathBuf};

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::pose::PoseConfig;
use controller::vision::VisionConfig;
use serde::{Deserialize, Serialize};

pub use crate::issue::{SceneIssue, num, printable};
use crate::issue::{check_finite, check_non_negative, check_positive, check_vec};
use crate::motion::TargetMotion;
pub use docksim_render::CameraEffects;
pub use docksim_world::config::{
    ChaserConfig, ConfigIssue, GainsConfig, GripperConfig, MechanismConfig, PhysicsConfig,
    TargetRig, WorldConfig,
};
use docksim_world::stewart::StewartGeometry;

/// The format version this build reads.
pub const FORMAT_VERSION: u32 = 1;

/// Smallest physics step, s (10 µs): the platforms' fastest dynamics, the 14 ms settling
/// of a leg (paper II-B), take 1400 such steps, two orders of magnitude finer than the
/// shipped 2 ms; a smaller step only multiplies the work (an hour's episode would be
/// 3.6·10^8 steps) and lets `run` appear never to end.
pub const MIN_DT_S: f64 = 1e-5;

/// Largest physics step, s: above 5 ms the step cannot resolve the 14 ms settling.
pub const MAX_DT_S: f64 = 0.005;

/// A scene file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Must equal [`FORMAT_VERSION`].
    pub format_version: u32,
    /// A short name, for reports.
    #[serde(default)]
    pub name: String,
    /// What the scene reproduces (free text).
    #[serde(default)]
    pub description: String,
    /// The navigation camera.
    pub camera: Camera,
    /// The landing gear.
    pub gear: GearGeometry,
    /// Vision settings.
    #[serde(default)]
    pub vision: VisionConfig,
    /// Pose settings.
    #[serde(default)]
    pub pose: PoseConfig,
    /// The target platform, its rest pose and motion.
    #[serde(default)]
    pub target: Option<TargetConfig>,
    /// The chaser platform, its gripper and mechanism.
    #[serde(default)]
    pub chaser: Option<ChaserConfig>,
    /// The chaser's guidance settings.
    #[serde(default)]
    pub controller: Option<ControllerConfig>,
    /// The physics step.
    #[serde(default)]
    pub physics: Option<PhysicsConfig>,
    /// Episode length and seed.
    #[serde(default)]
    pub episode: Option<EpisodeConfig>,
    /// Sensor noise (all off by default).
    #[serde(default)]
    pub noise: CameraEffects,
    /// Renderer settings.
    #[serde(default)]
    pub render: RenderConfig,
    /// What Monte Carlo batches randomize per run (`docksim batch`).
    #[serde(default)]
    pub randomize: Option<crate::distributions::Randomize>,
}

/// The target: an upside-down Stewart platform carrying the landing gear (paper II-A).
/// The platform's base hangs above the gear; its own z axis points down (+Z1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetConfig {
    /// The gear frame O2 in O1 at rest (the motion's zero), mm.
    pub rest_position_mm: [f64; 3],
    /// Roll, pitch, yaw of O2 at rest, degrees.
    #[serde(default)]
    pub rest_attitude_deg: [f64; 3],
    /// From the top plate's joint plane down to O2 (the gear's struts), mm.
    pub gear_drop_mm: f64,
    /// The platform.
    pub platform: StewartGeometry,
    /// The motion around the rest pose.
    #[serde(default)]
    pub motion: TargetMotion,
}

impl TargetConfig {
    /// The platform and gear the world builds (everything but the motion).
    pub fn rig(&self) -> TargetRig {
        TargetRig {
            rest_position_mm: self.rest_position_mm,
            rest_attitude_deg: self.rest_attitude_deg,
            gear_drop_mm: self.gear_drop_mm,
            platform: self.platform,
        }
    }

    /// The gear's rest pose.
    pub fn rest_pose(&self) -> GearPose {
        self.rig().rest_pose()
    }
}

/// How the target's Z is predicted (paper IV-A).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Predictor {
    /// None: chase the last measurement (the paper's track 1).
    Off,
    /// The paper's linear extrapolation, eq. 5-8 (track 2).
    #[default]
    Linear,
    /// A constant-acceleration Kalman filter.
    Kalman,
    /// A sinusoid fitted over a sliding window of poses (each component).
    Sinusoid,
}

impl Predictor {
    /// The controller's predictor of this kind, default parameters.
    pub fn kind(self) -> controller::guidance::PredictorKind {
        use controller::guidance::PredictorKind as K;
        match self {
            Self::Off => K::Off,
            Self::Linear => K::Linear,
            Self::Kalman => K::Kalman(Default::default()),
            Self::Sinusoid => K::Sinusoid(Default::default()),
        }
    }

    /// The snake_case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Off => "off",
            Self::Linear => "linear",
            Self::Kalman => "kalman",
            Self::Sinusoid => "sinusoid",
        }
    }
}

/// The chaser's guidance (paper III-A2, IV).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// T_s: a frame is taken every this, s (0.26 experiment, 0.5 simulation study).
    pub pose_period_s: f64,
    /// The pose of a frame is available this long after it, s.
    pub solve_latency_s: f64,
    /// Commands go to the chaser every this, s (paper II-B: 0.04).
    pub command_period_s: f64,
    /// Arrival speed along Z at phase 3, mm/s (paper IV-B: 20).
    pub phase3_speed_mm_s: f64,
    /// The Z predictor.
    pub predictor: Predictor,
    /// No pose for longer than this ends the episode as `lost_target`, s.
    pub lost_target_timeout_s: f64,
    /// Mean speed of the final, blind move from phase 3 to 4, mm/s (the paper: shorter
    /// than T_s, no speed control).
    #[serde(default = "default_final_speed")]
    pub final_speed_mm_s: f64,
    /// The chase stops this far before the phase-3 height on the phase 2 → 3 path, mm
    /// (`controller::guidance::ChaseParams::phase3_standoff_mm`; 0: the paper's plan).
    #[serde(default)]
    pub phase3_standoff_mm: f64,
}

fn default_final_speed() -> f64 {
    60.0
}

/// One docking attempt.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Longest episode before `timeout`, s.
    pub duration_s: f64,
    /// Master seed of every random stream (perturbation, noise).
    pub seed: u64,
}

/// Renderer settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Most MSAA samples per pixel (the adapter may give fewer); 1 = no anti-aliasing,
    /// the fast default for closed-loop frames.
    pub samples: u32,
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self { samples: 1 }
    }
}

/// A scene that could not be read; the message names the file, the field and the reason.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The file could not be read: not a regular file, too large, or an I/O error.
    #[error("{path}: {}", crate::issue::chain(error))]
    Read {
        /// The file.
        path: PathBuf,
        /// Why, with its cause (not a `source`, so that error chains do not repeat it).
        error: crate::input::ReadError,
    },
    /// The file is not UTF-8 text.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why (a UTF-16 byte-order mark, an invalid byte).
        reason: String,
    },
    /// The JSON is malformed or a field is missing, unknown or of the wrong type.
    #[error("{path}: at `{field}`: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The field's path (`.` for the whole document).
        field: String,
        /// Why.
        reason: String,
    },
    /// A value is out of range.
    #[error("{path}: {issue}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field and why (not a `source`: an error chain printed with its sources,
        /// as `docksim` prints errors, would say it twice).
        issue: SceneIssue,
    },
}

impl Scene {
    /// The world this scene builds (its `gear`, `target`, `chaser` and `physics`
    /// sections); an error names a missing section.
    pub fn world(&self) -> Result<WorldConfig, docksim_world::testbed::TestbedError> {
        use docksim_world::testbed::TestbedError;
        Ok(WorldConfig {
            gear: self.gear,
            target: self
                .target
                .as_ref()
                .ok_or(TestbedError::Missing("target"))?
                .rig(),
            chaser: self.chaser.clone().ok_or(TestbedError::Missing("chaser"))?,
            physics: self.physics.ok_or(TestbedError::Missing("physics"))?,
            chaser_commanded: self.controller.is_some(),
        })
    }

    /// The testbed this scene builds ([`docksim_world::testbed::Testbed::new`]).
    pub fn testbed(
        &self,
    ) -> Result<docksim_world::testbed::Testbed, docksim_world::testbed::TestbedError> {
        docksim_world::testbed::Testbed::new(&self.world()?)
    }

    /// The testbed posed ([`docksim_world::testbed::Testbed::new_posed`]).
    pub fn testbed_posed(
        &self,
        gear: Option<&GearPose>,
        chaser: Option<controller::frames::NavFromGripper>,
    ) -> Result<docksim_world::testbed::Testbed, docksim_world::testbed::TestbedError> {
        docksim_world::testbed::Testbed::new_posed(&self.world()?, gear, chaser)
    }
}

impl Scene {
    /// Reads and validates a scene file.
    ///
    /// The file must be a regular file of at most [`crate::input::MAX_SCENE_BYTES`] (a
    /// device, a FIFO or a larger file is refused before it is read), UTF-8 text; a UTF-8
    /// byte-order mark at its start is skipped.
    pub fn load(path: &Path) -> Result<Self, SceneError> {
        let io = |reason: String| SceneError::Io {
            path: path.to_owned(),
            reason,
        };
        let bytes = crate::input::read_bounded(path, crate::input::MAX_SCENE_BYTES, "scene file")
            .map_err(|error| SceneError::Read {
            path: path.to_owned(),
            error,
        })?;
        if bytes.starts_with(&[0xFF, 0xFE]) || bytes.starts_with(&[0xFE, 0xFF]) {
            return Err(io(
                "the scene file starts with a UTF-16 byte-order mark: save it as UTF-8".into(),
            ));
        }
        let text = String::from_utf8(bytes).map_err(|e| {
            io(format!(
                "the scene file is not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ))
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates scene JSON; `path` only labels errors. A UTF-8 byte-order mark
    /// at the start is skipped; anything but whitespace after the JSON document is refused.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SceneError> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let de = &mut serde_json::Deserializer::from_str(text);
        let scene: Scene = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
            let field = e.path().to_string();
            SceneError::Parse {
                path: path.to_owned(),
                field,
                reason: e.into_inner().to_string(),
            }
        })?;
        // `serde_path_to_error::deserialize` reads one value and stops: the rest of the
        // text is checked here (serde_json's `from_str` does the same).
        de.end().map_err(|e| SceneError::Parse {
            path: path.to_owned(),
            field: ".".into(),
            reason: format!("text after the end of the JSON document: {e}"),
        })?;
        scene.validate().map_err(|issue| SceneError::Invalid {
            path: path.to_owned(),
            issue,
        })?;
        Ok(scene)
    }

    /// Each randomized value that maps onto a field of the scene, at both ends of its
    /// range ([`crate::distributions::Dist::range`]: ±4 sd for a normal), applied as
    /// `batch` applies a draw and the result validated: a range that can leave the scene's
    /// own limits (a `pixel_sigma` above 255, an amplitude scale that makes an attitude
    /// pass 45° or an amplitude infinite, a frequency above 5 Hz, a principal point off the
    /// image) is an error naming the `randomize` field, not a batch of refused runs.
    fn validate_draw_extremes(
        &self,
        r: &crate::distributions::Randomize,
    ) -> Result<(), SceneIssue> {
        type Apply = fn(&mut Scene, f64);
        let cases: [(&str, Option<crate::distributions::Dist>, Apply); 6] = [
            ("amplitude_scale", r.amplitude_scale, |s, v| {
                scale_motion_of(s, v, 1.0)
            }),
            ("frequency_scale", r.frequency_scale, |s, v| {
                scale_motion_of(s, 1.0, v)
            }),
            ("pixel_sigma", r.pixel_sigma, |s, v| s.noise.pixel_sigma = v),
            ("solve_latency_s", r.solve_latency_s, |s, v| {
                if let Some(c) = s.controller.as_mut() {
                    c.solve_latency_s = v;
                }
            }),
            ("focal_error_pct", r.focal_error_pct, |s, v| {
                s.camera.fx_px *= 1.0 + v / 100.0;
                s.camera.fy_px *= 1.0 + v / 100.0;
            }),
            ("principal_error_px", r.principal_error_px, |s, v| {
                s.camera.cx_px += v;
                s.camera.cy_px += v;
            }),
        ];
        for (name, dist, apply) in cases {
            let Some(d) = dist else { continue };
            let (lo, hi) = d.range();
            for v in [lo, hi] {
                let mut s = self.clone();
                s.randomize = None;
                apply(&mut s, v);
                if let Err(issue) = s.validate() {
                    return Err(SceneIssue::new(
                        format!("randomize.{name}"),
                        format!(
                            "can draw {}, which makes `{}` invalid ({}): keep the range within the scene's limits",
                            num(v),
                            issue.field,
                            issue.reason
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Checks every section (values and ranges; `docksim check` adds the geometry).
    pub fn validate(&self) -> Result<(), SceneIssue> {
        if self.format_version != FORMAT_VERSION {
            return Err(SceneIssue::new(
                "format_version",
                format!(
                    "this build reads version {FORMAT_VERSION}, the file has {}",
                    self.format_version
                ),
            ));
        }
        self.camera.validate("camera")?;
        self.gear.validate("gear")?;
        self.vision.validate("vision")?;
        self.pose.validate("pose")?;
        if let Some(t) = &self.target {
            check_vec("target.rest_position_mm", &t.rest_position_mm)?;
            check_vec("target.rest_attitude_deg", &t.rest_attitude_deg)?;
            for (i, a) in t.rest_attitude_deg.iter().enumerate() {
                if a.abs() > 45.0 {
                    return Err(SceneIssue::new(
                        format!("target.rest_attitude_deg[{i}]"),
                        "beyond ±45°: not a docking attitude",
                    ));
                }
            }
            check_positive("target.gear_drop_mm", t.gear_drop_mm)?;
            t.platform.validate("target.platform")?;
            t.motion.validate("target.motion")?;
        }
        if let Some(c) = &self.chaser {
            check_vec("chaser.base_position_mm", &c.base_position_mm)?;
            c.platform.validate("chaser.platform")?;
            check_positive("chaser.gripper.height_mm", c.gripper.height_mm)?;
            check_positive(
                "chaser.gripper.contact_force_limit_n",
                c.gripper.contact_force_limit_n,
            )?;
            check_positive(
                "chaser.gripper.capture_tolerance_mm",
                c.gripper.capture_tolerance_mm,
            )?;
            let m = &c.mechanism;
            for (name, v) in [
                ("l_c0_mm", m.l_c0_mm),
                ("h_c_mm", m.h_c_mm),
                ("a_c_mm", m.a_c_mm),
                ("h_t_mm", m.h_t_mm),
                ("h_ct_mm", m.h_ct_mm),
            ] {
                check_positive(&format!("chaser.mechanism.{name}"), v)?;
            }
            check_finite("chaser.mechanism.beta0_deg", m.beta0_deg)?;
            if !(0.0..90.0).contains(&m.beta0_deg) {
                return Err(SceneIssue::new(
                    "chaser.mechanism.beta0_deg",
                    "must be within [0°, 90°)",
                ));
            }
            if m.h_ct_mm + m.h_c_mm <= m.h_t_mm {
                return Err(SceneIssue::new(
                    "chaser.mechanism.h_ct_mm",
                    "the start gap h_CT + H_C (O2 to O3 at phase 1) must exceed the docked gap H_T",
                ));
            }
        }
        if let Some(c) = &self.controller {
            check_positive("controller.pose_period_s", c.pose_period_s)?;
            check_non_negative("controller.solve_latency_s", c.solve_latency_s)?;
            check_positive("controller.command_period_s", c.command_period_s)?;
            check_positive("controller.phase3_speed_mm_s", c.phase3_speed_mm_s)?;
            check_positive("controller.lost_target_timeout_s", c.lost_target_timeout_s)?;
            check_positive("controller.final_speed_mm_s", c.final_speed_mm_s)?;
            check_non_negative("controller.phase3_standoff_mm", c.phase3_standoff_mm)?;
            if c.command_period_s > c.pose_period_s {
                return Err(SceneIssue::new(
                    "controller.command_period_s",
                    "must not exceed the pose period T_s",
                ));
            }
        }
        if let Some(p) = &self.physics {
            check_positive("physics.dt_s", p.dt_s)?;
            if p.dt_s < MIN_DT_S {
                return Err(SceneIssue::new(
                    "physics.dt_s",
                    format!(
                        "{} s is below {} s: 1400 steps already resolve the platforms' 14 ms settling, \
                         and an episode of `episode.duration_s` would take duration / dt steps",
                        num(p.dt_s),
                        num(MIN_DT_S)
                    ),
                ));
            }
            if p.dt_s > MAX_DT_S {
                return Err(SceneIssue::new(
                    "physics.dt_s",
                    format!(
                        "{} s is above {} s: the step cannot resolve the platforms' 14 ms settling",
                        num(p.dt_s),
                        num(MAX_DT_S)
                    ),
                ));
            }
            if !(1..=64).contains(&p.substeps) {
                return Err(SceneIssue::new("physics.substeps", "must be within 1..=64"));
            }
            if !(1..=64).contains(&p.pgs_iterations) {
                return Err(SceneIssue::new(
                    "physics.pgs_iterations",
                    "must be within 1..=64",
                ));
            }
            if let Some(g) = p.motor_gains {
                check_positive("physics.motor_gains.stiffness_n_per_m", g.stiffness_n_per_m)?;
                check_positive("physics.motor_gains.damping_n_s_per_m", g.damping_n_s_per_m)?;
            }
            // A timing with no tuned gains and none given: said here, before a batch
            // starts, rather than as an error in every run.
            p.gains()?;
        }
        if let Some(e) = &self.episode {
            check_positive("episode.duration_s", e.duration_s)?;
            if e.duration_s > 3600.0 {
                return Err(SceneIssue::new("episode.duration_s", "above an hour"));
            }
        }
        self.noise.validate("noise")?;
        if let Some(r) = &self.randomize {
            r.validate("randomize")
                .map_err(|(field, reason)| SceneIssue::new(field, reason))?;
            self.validate_draw_extremes(r)?;
            if let (Some(d), Some(c)) = (r.solve_latency_s, &self.controller)
                && d.range().1 > c.pose_period_s + 1e-12
            {
                return Err(SceneIssue::new(
                    "randomize.solve_latency_s",
                    format!(
                        "can draw {} s, above controller.pose_period_s = {} s: a solve must \
                         finish before the next frame",
                        d.range().1,
                        c.pose_period_s
                    ),
                ));
            }
        }
        if !(1..=16).contains(&self.render.samples) {
            return Err(SceneIssue::new("render.samples", "must be within 1..=16"));
        }
        Ok(())
    }
}

impl Scene {
    /// Every target sinusoid's amplitude scaled by `amp` and frequency by `freq`, the
    /// turbulence with them, as `batch` applies `randomize.amplitude_scale` and
    /// `frequency_scale`.
    pub fn scale_motion(&mut self, amp: f64, freq: f64) {
        scale_motion_of(self, amp, freq);
    }
}

fn scale_motion_of(s: &mut Scene, amp: f64, freq: f64) {
    if let Some(t) = s.target.as_mut() {
        let m = &mut t.motion;
        for axis in [&mut m.x, &mut m.y, &mut m.z] {
            for sine in axis.iter_mut() {
                sine.amplitude_mm *= amp;
                sine.frequency_hz *= freq;
            }
        }
        for axis in [&mut m.roll, &mut m.pitch, &mut m.yaw] {
            for sine in axis.iter_mut() {
                sine.amplitude_deg *= amp;
                sine.frequency_hz *= freq;
            }
        }
        if let Some(tb) = m.turbulence.as_mut() {
            *tb = tb.scaled(amp, freq);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MIN: &str = r#"{
        "format_version": 1,
        "camera": {"width_px": 1280, "height_px": 1024, "fx_px": 1250, "fy_px": 1250,
                   "cx_px": 640, "cy_px": 512, "elevation_deg": 20},
        "gear": {"rear_track_mm": 200, "front_to_rear_mm": 240, "front_tire_spacing_mm": 50,
                 "tire_radius_mm": 30, "tire_width_mm": 20}
    }"#;

    fn err(text: &str) -> String {
        Scene::parse(text, Path::new("s.json"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn minimal_scene_parses_with_defaults() {
        let s = Scene::parse(MIN, Path::new("s.json")).unwrap();
        assert_eq!(s.camera, Camera::default());
        assert_eq!(s.gear, GearGeometry::default());
    }

    #[test]
    fn errors_name_file_field_and_reason() {
        let e = err(&MIN.replace("\"fx_px\": 1250", "\"fx_px\": -5"));
        assert!(
            e.contains("s.json") && e.contains("camera.fx_px") && e.contains("positive"),
            "{e}"
        );
        let e = err(&MIN.replace(
            "\"tire_width_mm\": 20",
            "\"tire_width_mm\": 20, \"colour\": 3",
        ));
        assert!(e.contains("gear") && e.contains("colour"), "{e}");
        let e = err(&MIN.replace("\"elevation_deg\": 20", "\"elevation_deg\": \"up\""));
        assert!(e.contains("camera.elevation_deg"), "{e}");
        let e = err(&MIN.replace("\"format_version\": 1", "\"format_version\": 9"));
        assert!(e.contains("format_version"), "{e}");
        let e = err("{ not json");
        assert!(e.contains("s.json"), "{e}");
        let e = err(&MIN.replace("\"fy_px\": 1250,", ""));
        assert!(e.contains("fy_px"), "{e}");
    }
}
