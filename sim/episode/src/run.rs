//! The episode loop: physics at its step, a camera frame every T_s whose pose reaches the
//! controller a solve latency later, a command every command period, and the score from
//! the world's contact events and the lock.
//!
//! What the controller gets: rendered frames (through [`controller::Locator`]) and its own
//! commands. What it never gets: the testbed's bodies. The record keeps the ground truth
//! beside the controller's view, for the plots and the metrics only.

use std::collections::VecDeque;
use std::time::Instant;

use controller::Locator;
use controller::docking::{ControllerStatus, DockingController, PaperController};
use controller::frames::{NavFromGripper, NavFromMount};
use controller::gear::GearPose;
use controller::guidance::{ChaseParams, Chaser, ChaserPose};
use controller::vision::Frame;
use glam::{DVec3, EulerRot};

use super::record::{
    EpisodeRecord, EpisodeSettings, FrameRecord, Metrics, Outcome, PredictionCheck, Sample,
};
use crate::frames::{FrameSource, ViewKind};
use docksim_render::RenderError;
use docksim_scene::check::{CheckError, check};
use docksim_scene::scene::{Predictor, Scene};
use docksim_world::contacts::ContactKind;
use docksim_world::testbed::{LockResult, Testbed, TestbedError};

/// Longest wait at the docking pose for the chaser's encoders to agree before the lock, s
/// (the lock closes as soon as they do; with the set points' velocity feed-forward they
/// arrive within a few command periods).
pub const SETTLE_S: f64 = 0.15;

/// The chaser's own kinematics as its controller knows them (the scene's design values):
/// the inverse kinematics of its platform and the legs' speed limit.
#[derive(Debug, Clone)]
pub struct ChaserKinematics {
    cfg: docksim_scene::scene::ChaserConfig,
}

impl ChaserKinematics {
    /// The kinematics of the scene's chaser.
    pub fn new(cfg: docksim_scene::scene::ChaserConfig) -> Self {
        Self { cfg }
    }
}

impl controller::guidance::OwnKinematics for ChaserKinematics {
    fn leg_lengths_mm(&self, pose: &ChaserPose) -> Option<[f64; 6]> {
        if !pose.is_finite() {
            return None;
        }
        let p = docksim_world::mount::chaser_platform_pose(
            &self.cfg,
            pose.position_mm,
            pose.nav_from_gripper(),
        );
        self.cfg.platform.reachable(&p).ok()?;
        Some(self.cfg.platform.leg_lengths(&p))
    }

    fn max_leg_speed_mm_s(&self) -> f64 {
        self.cfg.platform.max_leg_speed_mm_s
    }
}

/// Frames kept for the contact sheet.
pub const KEPT_FRAMES: usize = 12;

/// What to change from the scene for one run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeOptions {
    /// Prediction on (the scene's predictor, or linear when the scene says off) or off.
    pub prediction: Option<bool>,
    /// The seed of the target's perturbation and the pixel noise (the scene's otherwise).
    pub seed: Option<u64>,
    /// Keep up to [`KEPT_FRAMES`] camera frames for a contact sheet.
    pub keep_frames: bool,
    /// The camera model the controller believes (a calibration error); the frames are
    /// always rendered with the scene's true camera. `None`: the scene's.
    pub controller_camera: Option<controller::camera::Camera>,
    /// The camera's true mount in O1 (offset mm and the mount's axes, both in O1), which
    /// the controller does not know: an extrinsic calibration error. The frames are rendered from the displaced camera; `None`: none.
    pub mount_error: Option<NavFromMount>,
    /// Leg-encoder noise σ, mm, on each reading of each leg (0: none).
    pub encoder_sigma_mm: f64,
    /// Develop every frame whole (the camera effects over every pixel), never only the
    /// region the controller says it will read: slower, and the same episode (for
    /// checking that, `docksim batch --whole-frames`).
    pub whole_frames: bool,
    /// The caller has already passed this scene, with `seed` applied, through the scene
    /// check ([`check`]; a batch's draw does): it is not run again. `false`
    /// (the default): the episode checks the scene first.
    pub scene_checked: bool,
}

/// Why an episode could not run (its outcome, whatever it is, is not an error).
#[derive(Debug, thiserror::Error)]
pub enum EpisodeError {
    /// The scene's geometry or plan is refused up front.
    #[error(transparent)]
    Check(#[from] CheckError),
    /// The testbed could not be built.
    #[error(transparent)]
    Testbed(#[from] TestbedError),
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// A section is missing.
    #[error("the scene has no `{0}` section")]
    Missing(&'static str),
    /// The controller could not be set up.
    #[error("controller: {0}")]
    Controller(String),
}

/// Runs one episode of `scene` with a fresh renderer.
pub fn run_episode(scene: &Scene, opts: &EpisodeOptions) -> Result<EpisodeRecord, EpisodeError> {
    let mut source = FrameSource::new(scene, ViewKind::Camera)?;
    run_episode_with(scene, opts, &mut source)
}

/// The gripper's pose as a [`ChaserPose`] (Rz·Ry·Rx angles).
fn chaser_pose_of(g: &NavFromGripper) -> ChaserPose {
    let (yaw, pitch, roll) = glam::DQuat::from_mat3(&g.rotation).to_euler(EulerRot::ZYX);
    ChaserPose {
        position_mm: g.translation_mm,
        roll_deg: roll.to_degrees(),
        pitch_deg: pitch.to_degrees(),
        yaw_deg: yaw.to_degrees(),
    }
}

fn lerp_pose(a: &ChaserPose, b: &ChaserPose, f: f64) -> ChaserPose {
    let l = |x: f64, y: f64| x + (y - x) * f;
    ChaserPose {
        position_mm: a.position_mm.lerp(b.position_mm, f),
        roll_deg: l(a.roll_deg, b.roll_deg),
        pitch_deg: l(a.pitch_deg, b.pitch_deg),
        yaw_deg: l(a.yaw_deg, b.yaw_deg),
    }
}

/// A frame's pose, waiting out the solve latency.
struct Pending {
    taken_s: f64,
    ready_s: f64,
    /// What the sensor was exposed to, as draw lists: drawn and developed (the camera
    /// effects) when the controller takes the frame, only inside the region it will read
    /// if it says one and the effects allow (`FrameSource::develop_draws`).
    draws: Vec<docksim_render::DrawList>,
    seed: u64,
    true_z: f64,
}

/// Runs one episode of `scene`, rendering with `source` (built for `scene`'s camera).
pub fn run_episode_with(
    scene: &Scene,
    opts: &EpisodeOptions,
    source: &mut FrameSource,
) -> Result<EpisodeRecord, EpisodeError> {
    let started = Instant::now();
    let (scene, tb) = prepare(scene, opts, source)?;
    let ctl = scene
        .controller
        .ok_or(EpisodeError::Missing("controller"))?;
    let chaser_cfg = scene
        .chaser
        .clone()
        .ok_or(EpisodeError::Missing("chaser"))?;
    let predictor = match opts.prediction {
        None => ctl.predictor,
        Some(false) => Predictor::Off,
        Some(true) if ctl.predictor == Predictor::Off => Predictor::Linear,
        Some(true) => ctl.predictor,
    };
    let believed = opts.controller_camera.unwrap_or(scene.camera);
    let locator = Locator::new(believed, scene.gear, scene.vision, scene.pose)
        .map_err(|e| EpisodeError::Controller(e.to_string()))?;
    let params = ChaseParams {
        mechanism: chaser_cfg.mechanism.to_guidance(),
        gear: scene.gear,
        pose_period_s: ctl.pose_period_s,
        phase3_speed_mm_s: ctl.phase3_speed_mm_s,
        final_speed_mm_s: ctl.final_speed_mm_s,
        settle_s: SETTLE_S,
        command_lead_s: ctl.command_period_s,
        lost_timeout_s: ctl.lost_target_timeout_s,
        clearance_mm: docksim_scene::check::PLAN_CLEARANCE_MM,
        predictor: predictor.kind(),
        phase3_standoff_mm: ctl.phase3_standoff_mm,
        start: ChaserPose {
            position_mm: tb.home_o3(),
            ..ChaserPose::default()
        },
    };
    let chaser = Chaser::new(params).with_kinematics(std::sync::Arc::new(ChaserKinematics::new(
        chaser_cfg.clone(),
    )));
    let mut paper = PaperController::new(locator, chaser, &params);
    let mut rec = fly(&scene, opts, source, tb, &mut paper, started)?;
    rec.settings.prediction = Some(predictor != Predictor::Off);
    rec.settings.predictor = Some(predictor.as_str().to_owned());
    Ok(rec)
}

/// Runs one episode of `scene` flown by `controller`, a user's own or the paper's,
/// rendering with `source` (built for `scene`'s camera). The controller gets each frame a
/// solve latency (`controller.solve_latency_s`) after it was taken, its own encoders and
/// the clock; the world scores what it commands. `opts.prediction` means nothing here.
pub fn run_episode_controlled(
    scene: &Scene,
    opts: &EpisodeOptions,
    source: &mut FrameSource,
    controller: &mut dyn DockingController,
) -> Result<EpisodeRecord, EpisodeError> {
    let started = Instant::now();
    let (scene, tb) = prepare(scene, opts, source)?;
    fly(&scene, opts, source, tb, controller, started)
}

/// `scene` with `opts`' seed, checked, `source` set for this run, and the testbed built.
fn prepare(
    scene: &Scene,
    opts: &EpisodeOptions,
    source: &mut FrameSource,
) -> Result<(Scene, Testbed), EpisodeError> {
    let mut scene = scene.clone();
    if let Some(seed) = opts.seed
        && let Some(e) = scene.episode.as_mut()
    {
        e.seed = seed;
    }
    if !opts.scene_checked {
        check(&scene)?;
    }
    // The source may have served another scene (a batch worker): this run's camera
    // effects, mount and the default style, so that a run's frames never depend on the
    // runs before it.
    source.set_effects(scene.noise);
    source.set_style(docksim_render::TestbedStyle::default());
    source.set_mount_error(opts.mount_error);
    let target_cfg = scene
        .target
        .as_ref()
        .ok_or(EpisodeError::Missing("target"))?;
    let episode = scene.episode.ok_or(EpisodeError::Missing("episode"))?;
    // The target is already moving when the episode starts (the paper's target platform
    // runs its motion before the chase): built at the motion's t = 0 pose, so no start-up
    // step of the target's platform reaches the first frames.
    let gear0 = target_cfg
        .motion
        .realize(episode.seed)
        .pose_at(&target_cfg.rest_pose(), 0.0);
    let tb = scene.testbed_posed(Some(&gear0), None)?;
    Ok((scene, tb))
}

/// The loop itself, from a built testbed.
fn fly(
    scene: &Scene,
    opts: &EpisodeOptions,
    source: &mut FrameSource,
    mut tb: Testbed,
    controller: &mut dyn DockingController,
    started: Instant,
) -> Result<EpisodeRecord, EpisodeError> {
    let ctl = scene
        .controller
        .ok_or(EpisodeError::Missing("controller"))?;
    let episode = scene.episode.ok_or(EpisodeError::Missing("episode"))?;
    let chaser_cfg = scene
        .chaser
        .clone()
        .ok_or(EpisodeError::Missing("chaser"))?;
    let target_cfg = scene
        .target
        .clone()
        .ok_or(EpisodeError::Missing("target"))?;
    let motion = target_cfg.motion.realize(episode.seed);
    let rest = target_cfg.rest_pose();
    let dt = tb.timing().dt_s;
    let n_steps = (episode.duration_s / dt).round() as u64;
    let frame_every = (ctl.pose_period_s / dt).round().max(1.0) as u64;
    let command_every = (ctl.command_period_s / dt).round().max(1.0) as u64;
    let keep_every = ((episode.duration_s / ctl.pose_period_s) / KEPT_FRAMES as f64)
        .ceil()
        .max(1.0) as usize;

    let mut samples = Vec::with_capacity((n_steps / command_every) as usize + 1);
    let mut frames = Vec::new();
    let mut predictions = Vec::new();
    let mut kept = Vec::new();
    let mut pending: VecDeque<Pending> = VecDeque::new();
    let mut collisions = Vec::new();
    let mut outcome: Option<(Outcome, String)> = None;
    let mut docking_errors = None;
    let mut time_to_dock = None;
    let mut blind_s: Option<f64> = None;
    let mut last_measured: Option<GearPose> = None;
    let mut taken = 0u64;
    // Frames the controller took as its region of interest alone, and those it then
    // asked for whole.
    let (mut partial_frames, mut partial_retries) = (0usize, 0usize);
    let mut command_rejections = 0usize;
    let mut commands_clamped = 0usize;
    let mut own_guess = docksim_world::stewart::PlatformPose::HOME;
    let start_pose = ChaserPose {
        position_mm: tb.home_o3(),
        ..ChaserPose::default()
    };
    let (mut set_from, mut set_to, mut set_step) = (start_pose, start_pose, 0u64);
    // The set point's leg speeds over the current command period (feed-forward).
    let mut set_velocity: Option<[f64; 6]> = None;
    let kin = ChaserKinematics::new(chaser_cfg.clone());
    // The legs' lengths at the set point in force (its feed-forward's start next period).
    let mut set_to_lengths = {
        use controller::guidance::OwnKinematics;
        kin.leg_lengths_mm(&set_to)
    };
    let mut encoder_rng = {
        use rand::SeedableRng;
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(episode.seed);
        r.set_stream(3);
        r
    };

    for step in 0..n_steps {
        let t = tb.time_s();
        // A frame every T_s of the world as it is now.
        if step % frame_every == 0 {
            let draws = source.capture_draws(&tb)?;
            pending.push_back(Pending {
                taken_s: t,
                ready_s: t + ctl.solve_latency_s,
                draws,
                seed: episode.seed.wrapping_mul(1_000_003).wrapping_add(taken),
                true_z: tb.gear_pose().position_mm.z,
            });
            taken += 1;
        }
        // Solves that finished: the controller gets its frames.
        while pending.front().is_some_and(|p| p.ready_s <= t + 1e-9) {
            let Some(p) = pending.pop_front() else { break };
            let predicted = controller.predicted_target(p.taken_s);
            let keep =
                opts.keep_frames && (frames.len() % keep_every == 0) && kept.len() < KEPT_FRAMES;
            // The region the controller will read (a kept frame is shown whole).
            let region = if keep || opts.whole_frames {
                None
            } else {
                controller.frame_region(p.taken_s)
            };
            let mut dev = source.develop_draws(&p.draws, p.seed, region)?;
            let mut report = match &dev.coverage {
                Some(c) => controller.on_frame(
                    t,
                    p.taken_s,
                    &Frame::from_rgba(&dev.image).with_coverage(c),
                ),
                None => controller.on_frame(t, p.taken_s, &Frame::from_rgba(&dev.image)),
            };
            if report.needs_whole_frame {
                dev = source.develop_draws(&p.draws, p.seed, None)?;
                report = controller.on_frame(t, p.taken_s, &Frame::from_rgba(&dev.image));
                partial_retries += 1;
            } else if dev.coverage.is_some() {
                partial_frames += 1;
            }
            if let Some(pose) = &report.pose {
                if let Some(g) = predicted {
                    predictions.push(PredictionCheck {
                        t_s: p.taken_s,
                        predicted_z_mm: g.position_mm.z,
                        measured_z_mm: pose.position_mm.z,
                        true_z_mm: p.true_z,
                    });
                }
                last_measured = Some(*pose);
            }
            let rec = FrameRecord {
                t_s: p.taken_s,
                tires_found: report.tires_found,
                located: report.pose.is_some(),
                error: report.error,
                keypoints_px: report.keypoints_px,
                method: report.method,
                rms_px: report.rms_px,
                std: report.std,
            };
            if keep {
                kept.push((p.taken_s, dev.image, rec.keypoints_px));
            } else {
                source.recycle(dev, &p.draws);
            }
            frames.push(rec);
        }
        // A command every command period.
        if step % command_every == 0 {
            // The chaser's own state: its leg encoders through the forward kinematics.
            let own = if opts.encoder_sigma_mm > 0.0 {
                let n = rand_distr::Normal::new(0.0, opts.encoder_sigma_mm).ok();
                tb.chaser_encoder_o3_noisy(&own_guess, |l| {
                    n.map_or(l, |n| {
                        l + rand_distr::Distribution::sample(&n, &mut encoder_rng)
                    })
                })
            } else {
                tb.chaser_encoder_o3(&own_guess)
            }
            .map(|g| chaser_pose_of(&g));
            if let Some(o) = &own {
                own_guess = docksim_world::mount::chaser_platform_pose(
                    &chaser_cfg,
                    o.position_mm,
                    o.nav_from_gripper(),
                );
            }
            controller.on_encoders(t, own);
            let cmd = controller.command(t);
            set_from = set_to;
            set_to = cmd.pose;
            set_step = step;
            {
                use controller::guidance::OwnKinematics;
                let from_lengths = set_to_lengths;
                set_to_lengths = kin.leg_lengths_mm(&set_to);
                set_velocity = match (from_lengths, set_to_lengths) {
                    (Some(a), Some(b)) => Some(std::array::from_fn(|leg| {
                        (b[leg] - a[leg]) / ctl.command_period_s
                    })),
                    _ => None,
                };
            }
            let gripper = tb.o3();
            samples.push(Sample {
                t_s: t,
                target_true: tb.gear_pose(),
                target_measured: last_measured,
                target_predicted: controller.predicted_target(t),
                chaser_true: chaser_pose_of(&gripper),
                // The set point due now (each command is the pose one period ahead).
                chaser_commanded: set_from,
                phase: cmd.phase,
            });
            if cmd.lock {
                blind_s = controller.last_frame_used_s().map(|f| t - f);
                let lock = tb.try_lock();
                match lock {
                    LockResult::Locked { errors_mm } => {
                        docking_errors = Some(errors_mm);
                        time_to_dock = Some(t);
                        outcome = Some((
                            Outcome::Docked,
                            format!(
                                "all three tires locked, worst {:.2} mm from its cradle's centre",
                                errors_mm.iter().copied().fold(0.0, f64::max)
                            ),
                        ));
                    }
                    LockResult::Missed { errors_mm, out } => {
                        docking_errors = Some(errors_mm);
                        let names: Vec<String> =
                            out.iter().map(|(n, d)| format!("{n} {d:.2} mm")).collect();
                        outcome = Some((
                            Outcome::Missed,
                            format!(
                                "lock attempted with tires outside the {} mm tolerance: {}",
                                chaser_cfg.gripper.capture_tolerance_mm,
                                names.join(", ")
                            ),
                        ));
                    }
                }
            }
            if outcome.is_none() {
                match controller.status() {
                    ControllerStatus::Active => {}
                    ControllerStatus::Lost(why) | ControllerStatus::Infeasible(why) => {
                        outcome = Some((Outcome::LostTarget, why));
                    }
                }
            }
        }
        if outcome.is_some() {
            break;
        }
        // The chaser's motion controller: the set point moves linearly from the previous
        // command to the new one over one command period (a first-order hold).
        let f = ((step - set_step) as f64 / command_every as f64).min(1.0);
        let sp = lerp_pose(&set_from, &set_to, f);
        let ff = if f < 1.0 { set_velocity } else { None };
        match tb.command_chaser_moving(sp.position_mm, sp.nav_from_gripper(), ff) {
            Ok(leg) if leg.is_clamped() => commands_clamped += 1,
            Ok(_) => {}
            Err(_) => command_rejections += 1,
        }
        tb.command_target_moving(&motion.pose_at(&rest, t), motion.rates(t))?;
        for e in tb.step() {
            if e.kind == ContactKind::UndesiredCollision {
                if outcome.is_none() {
                    let k = tb.keypoint_errors_mm();
                    outcome = Some((
                        Outcome::Collided,
                        format!(
                            "{} hit {} at {:.3} s ({:.1} mm/s, {:.2} N); keypoints A, B, C then {:.2}, {:.2}, {:.2} mm from their zones' centres",
                            e.bodies.0,
                            e.bodies.1,
                            e.t_s,
                            e.relative_speed_mm_s,
                            e.force_n,
                            k[0],
                            k[1],
                            k[2]
                        ),
                    ));
                }
                collisions.push(e);
            }
        }
        if outcome.is_some() {
            break;
        }
    }
    let (outcome, reason) = outcome.unwrap_or((
        Outcome::Timeout,
        format!(
            "not docked within episode.duration_s = {} s",
            episode.duration_s
        ),
    ));
    let mut metrics = metrics(
        &samples,
        &frames,
        &predictions,
        collisions,
        docking_errors,
        time_to_dock,
        ctl.command_period_s,
    );
    metrics.blind_s = blind_s;
    metrics.frames_dropped = controller.frames_dropped();
    metrics.catches_put_off = controller.catches_put_off();
    metrics.frames_in_part = partial_frames;
    metrics.frames_in_part_retried = partial_retries;
    let settings = EpisodeSettings {
        capture_tolerance_mm: chaser_cfg.gripper.capture_tolerance_mm,
        command_period_s: ctl.command_period_s,
        commands_clamped,
        commands_refused: command_rejections,
        duration_s: episode.duration_s,
        final_speed_mm_s: ctl.final_speed_mm_s,
        phase3_speed_mm_s: ctl.phase3_speed_mm_s,
        physics_dt_s: dt,
        pose_period_s: ctl.pose_period_s,
        // The paper's controller fills these in (`run_episode_with`).
        prediction: None,
        predictor: None,
        renderer: source.renderer().adapter_info().name.clone(),
        scene: scene.name.clone(),
        seed: episode.seed,
        solve_latency_s: ctl.solve_latency_s,
    };
    Ok(EpisodeRecord {
        outcome,
        reason,
        end_s: tb.time_s(),
        metrics,
        settings,
        wall_s: started.elapsed().as_secs_f64(),
        samples,
        frames,
        predictions,
        kept_frames: kept,
    })
}

fn metrics(
    samples: &[Sample],
    frames: &[FrameRecord],
    predictions: &[PredictionCheck],
    collisions: Vec<docksim_world::contacts::ContactEvent>,
    docking_errors: Option<[f64; 3]>,
    time_to_dock: Option<f64>,
    period: f64,
) -> Metrics {
    let accel = |f: &dyn Fn(&Sample) -> DVec3| -> f64 {
        samples
            .windows(3)
            .map(|w| {
                let p: [DVec3; 3] = std::array::from_fn(|i| f(&w[i]));
                ((p[2] - 2.0 * p[1] + p[0]) / (period * period)).length()
            })
            .fold(0.0, f64::max)
    };
    let max_abs = |f: &dyn Fn(&PredictionCheck) -> f64| -> Option<f64> {
        predictions.iter().map(f).map(f64::abs).reduce(f64::max)
    };
    Metrics {
        docking_errors_mm: docking_errors,
        docking_error_mm: docking_errors.map(|e| e.iter().copied().fold(0.0, f64::max)),
        time_to_dock_s: time_to_dock,
        peak_commanded_accel_mm_s2: accel(&|s: &Sample| s.chaser_commanded.position_mm),
        peak_chase_z_accel_mm_s2: samples
            .windows(3)
            .filter(|w| w.iter().all(|s| (1..=3).contains(&s.phase)) && w[2].phase < 3)
            .map(|w| {
                let z: [f64; 3] = std::array::from_fn(|i| w[i].chaser_commanded.position_mm.z);
                ((z[2] - 2.0 * z[1] + z[0]) / (period * period)).abs()
            })
            .fold(0.0, f64::max),
        peak_accel_mm_s2: accel(&|s: &Sample| s.chaser_true.position_mm),
        max_prediction_error_mm: max_abs(&|p: &PredictionCheck| p.predicted_z_mm - p.measured_z_mm),
        max_prediction_error_true_mm: max_abs(&|p: &PredictionCheck| {
            p.predicted_z_mm - p.true_z_mm
        }),
        frames: frames.len(),
        frames_located: frames.iter().filter(|f| f.located).count(),
        frames_dropped: 0,
        catches_put_off: 0,
        frames_in_part: 0,
        frames_in_part_retried: 0,
        blind_s: None,
        collisions,
    }
}
