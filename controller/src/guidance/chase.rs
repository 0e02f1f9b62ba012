//! The chase itself (paper III-A2, IV, V-A): the state machine that turns the poses the
//! vision solves into a commanded pose of the gripper frame O3 every command period.
//!
//! It sees only what the real controller sees: solved poses (with the time their frame
//! was taken, delivered when the solve finishes) and its own commands. Per measurement
//! (every T_s) it re-plans:
//!
//! 1. the predictor takes the pose at the frame's time; the target is predicted Δt_i ahead
//!    of now (eq. 6; Δt_0 = T_s), all six components with the same filter;
//! 2. eq. 4 plans the four phases for that predicted pose ([`ChasePlan`]);
//! 3. eq. 9-10: a quadratic Z profile from the chaser's own (z, v) to the phase-3 height,
//!    arriving at the scene's phase-3 speed: T = 2S/(v0 + v_a). Eq. 8: Δt_{i+1} = T; when
//!    T ≥ T_s the profile is followed until the next measurement (chase on, Δt = T_s),
//!    when T < T_s the catch happens at the end of this profile;
//! 4. X, Y and pitch follow the plan as Z climbs: phase 1 → 2 straight up under the
//!    predicted O2, phase 2 → 3 from the raised to the tilted pose in proportion to the
//!    height gained;
//! 5. the catch (phase 3 → 4, blind: the mechanism now hides the rear tires): from the
//!    phase-3 pose to the docking pose predicted for the end of the move, in a short cubic
//!    move (no speed control, as the paper), then the lock.
//!
//! A frame whose vision fails gives no measurement: the profile in force continues (the
//! predictor still predicts), and a gap longer than the lost-target timeout stops the
//! chase ([`Stage::Lost`]): the chaser holds its last command. Nothing here produces a NaN
//! command: non-finite inputs are refused and the last good command is held.

use glam::DVec3;

use super::plan::{ChasePlan, ChaserPose, Mechanism, Phase, PlanError, sight_line_clearance};
use super::predict::{PosePredictor, PredictorKind, UpdateOutcome};
use super::speed::{ZProfile, ZState};
use crate::gear::{GearGeometry, GearPose};

/// How far above the planned phase-3 height a chasing command may go, mm (a prediction
/// that moves between re-plans may leave the profile just above it).
pub const PHASE3_MARGIN_MM: f64 = 2.0;

/// The chaser's own kinematics, as its controller knows them (its design, not the
/// world's state): the leg lengths for an O3 pose and the legs' speed limit. With them the
/// final move is sized to the fastest the legs allow ([`Chaser::with_kinematics`]).
pub trait OwnKinematics: Send + Sync + std::fmt::Debug {
    /// The six leg lengths that put O3 at `pose`, mm; `None` when out of reach.
    fn leg_lengths_mm(&self, pose: &ChaserPose) -> Option<[f64; 6]>;
    /// The legs' speed limit, mm/s.
    fn max_leg_speed_mm_s(&self) -> f64;
}

/// Fraction of the leg speed limit the final move may use at its fastest leg: the rest
/// is headroom for the docking pose moving with the predicted target during the move.
pub const FINAL_LEG_SPEED_FRACTION: f64 = 0.9;

/// Time step of the difference that gives the poised pose's Z rate, s.
const POISE_RATE_DT_S: f64 = 0.02;

/// Shortest final move, s: a few command periods, so the set points resolve it.
pub const MIN_FINAL_MOVE_S: f64 = 0.1;

/// The chase's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChaseParams {
    /// The mechanism (eq. 4).
    pub mechanism: Mechanism,
    /// The gear.
    pub gear: GearGeometry,
    /// T_s, s.
    pub pose_period_s: f64,
    /// Arrival speed at phase 3, mm/s (eq. 9-10; paper 20).
    pub phase3_speed_mm_s: f64,
    /// Mean speed of the final move from phase 3 to 4, mm/s, when the chaser has no
    /// [`OwnKinematics`] to size it from its legs (with one, the move is as short as the
    /// legs' speed limit allows, [`FINAL_LEG_SPEED_FRACTION`]).
    pub final_speed_mm_s: f64,
    /// The longest wait at the docking pose for the encoders to arrive before the lock, s
    /// (the lock closes as soon as they arrive: [`ARRIVED_MM`], [`ARRIVED_DEG`]).
    pub settle_s: f64,
    /// How long after a command the motion controller reaches it, s: each command is the
    /// pose for this much later (the command period with set points interpolated over it).
    pub command_lead_s: f64,
    /// No pose for longer than this during the chase: lost, s.
    pub lost_timeout_s: f64,
    /// How far the foremost point stays below the sight lines to the rear tires during
    /// phases 2-3, mm ([`ChasePlan::with_clearance`]; 0 is the paper's plan).
    pub clearance_mm: f64,
    /// The predictor (`Off` chases the last measurement: the paper's track 1).
    pub predictor: PredictorKind,
    /// The chase stops climbing this far (mm along Z1) before the phase-3 height, on the
    /// phase 2 → 3 path: the tilt of phase 3 raises the mechanism's far end (the rear
    /// cradles) toward the rear tires, and a gear pitched or rolled by a few degrees
    /// lowers one of them by about the same (0 is the paper's plan).
    pub phase3_standoff_mm: f64,
    /// The chaser's pose at the start (its own state: phase 1).
    pub start: ChaserPose,
}

/// Where the chase stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stage {
    /// Holding the start until the predictor has enough poses.
    Waiting,
    /// Phases 1 → 3 under speed control.
    Chasing,
    /// At phase 3, tracking the predicted target, until the next frame has been taken
    /// (at `until_s`): the final move then starts with a frame of the gear still clear of
    /// the mechanism, whose pose arrives during the move.
    Poised {
        /// When to start the final move (command time), s.
        until_s: f64,
    },
    /// Phase 3 → 4: the final move, from `from` at `t0_s` to `to`, `duration_s` long.
    Catching {
        /// Start of the move, s.
        t0_s: f64,
        /// Its length, s.
        duration_s: f64,
        /// Pose at its start.
        from: ChaserPose,
        /// Z1 velocity at its start, mm/s.
        v0_mm_s: f64,
        /// The docking pose it ends at.
        to: ChaserPose,
    },
    /// At the docking pose: lock at `lock_at_s`.
    Docking {
        /// The docking pose.
        at: ChaserPose,
        /// When to lock, s.
        lock_at_s: f64,
    },
    /// No pose for too long: holding.
    Lost,
    /// Plan infeasible for the predicted pose: holding.
    Infeasible,
}

/// One command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The pose of O3 to command.
    pub pose: ChaserPose,
    /// The phase reached (1-4; 0 while waiting).
    pub phase: u8,
    /// Lock now (all three tires should sit in their cradles).
    pub lock: bool,
}

/// The chase state machine.
#[derive(Debug, Clone)]
pub struct Chaser {
    p: ChaseParams,
    predictor: PosePredictor,
    stage: Stage,
    /// Measurements accepted.
    accepted: usize,
    /// When the last measurement with a pose arrived, s.
    last_pose_arrival_s: Option<f64>,
    /// A new measurement arrived since the last plan.
    fresh: bool,
    /// The Z profile in force and its start time.
    profile: Option<(f64, ZProfile)>,
    /// The plan in force.
    plan: Option<ChasePlan>,
    /// Δt_i, the prediction horizon, s.
    horizon_s: f64,
    /// The catch happens at the end of the profile in force.
    catch_at_end: bool,
    /// The last command.
    last: Command,
    /// The last error of the planner, for the record.
    last_plan_error: Option<PlanError>,
    /// The chaser's own pose, from its leg encoders.
    own: Option<ChaserPose>,
    /// The predicted target the plan in force was made for.
    aim: Option<GearPose>,
    /// The chaser's own kinematics, when known.
    kinematics: Option<std::sync::Arc<dyn OwnKinematics>>,
    /// Frame time of the newest measurement taken in, s.
    last_taken_s: Option<f64>,
    /// Measurements dropped because their frame was taken after the final move began.
    dropped: usize,
    /// When the final move began (command time), s.
    catch_started_s: Option<f64>,
    /// The chaser's own poses (encoders) of the last [`OWN_HISTORY_S`], with their times.
    own_history: std::collections::VecDeque<(f64, ChaserPose)>,
    /// A re-plan's jump in X, Y and attitude, faded out over T_s from its time: (time,
    /// last command − new plan's pose).
    blend: Option<(f64, ChaserPose)>,
    /// The predictor as it stood after each of the last [`PAST_PREDICTORS`] measurements
    /// before the newest, with that measurement's frame time: what it would have
    /// predicted for the newest frame ([`Self::blind_error_mm`]).
    past: std::collections::VecDeque<(f64, PosePredictor)>,
    /// Final moves put off by the catch gate.
    gated: usize,
}

/// How many past predictor states the chaser keeps: [`Chaser::blind_error_mm`] reads the
/// predictions made from the last two frames before the newest.
pub const PAST_PREDICTORS: usize = 2;

/// How long the chaser keeps its own past poses, s (longer than any solve latency).
pub const OWN_HISTORY_S: f64 = 2.0;

/// A frame is trusted when the mechanism's top edge F was at least this far below the
/// sight lines to the rear tires when it was taken, mm: the plan keeps 3 mm
/// (`sim::check::PLAN_CLEARANCE_MM`), and the sight-line model (F a point, tires circles
/// in the vertical plane) is exact to about 1 mm for the rear tires off the X1-Z1 plane.
pub const FRAME_CLEARANCE_MM: f64 = 1.0;

/// The docking pose counts as reached when the chaser's own pose (its encoders) is this
/// close, mm: a quarter of the mechanism's 4 mm capture envelope (paper V-A), leaving the
/// rest to the prediction.
pub const ARRIVED_MM: f64 = 1.0;
/// And this close in attitude, degrees (1 mm at the 180 mm lever of the platform's top
/// joints is 0.3°; 0.2° keeps the keypoints inside the same quarter).
pub const ARRIVED_DEG: f64 = 0.2;
/// Lever arm that turns an attitude change into leg travel for the final move's length,
/// mm (about the platform's top joint radius).
pub const ATTITUDE_LEVER_MM: f64 = 180.0;

impl Chaser {
    /// A chase from `params.start`, waiting for poses.
    pub fn new(params: ChaseParams) -> Self {
        Self {
            predictor: PosePredictor::new(params.predictor),
            stage: Stage::Waiting,
            accepted: 0,
            last_pose_arrival_s: None,
            fresh: false,
            profile: None,
            plan: None,
            horizon_s: params.pose_period_s,
            catch_at_end: false,
            last: Command {
                pose: params.start,
                phase: 0,
                lock: false,
            },
            last_plan_error: None,
            own: None,
            aim: None,
            kinematics: None,
            last_taken_s: None,
            dropped: 0,
            catch_started_s: None,
            own_history: std::collections::VecDeque::new(),
            blend: None,
            past: std::collections::VecDeque::new(),
            gated: 0,
            p: params,
        }
    }

    /// The chase with the chaser's own kinematics: the final move is sized from its legs.
    #[must_use]
    pub fn with_kinematics(mut self, k: std::sync::Arc<dyn OwnKinematics>) -> Self {
        self.kinematics = Some(k);
        self
    }

    /// Frame time of the newest measurement taken in, s (the start of the blind time).
    pub fn last_taken_s(&self) -> Option<f64> {
        self.last_taken_s
    }

    /// Measurements dropped because their frame was taken after the final move began
    /// (the rising mechanism hides part of the tires: a partly hidden tire shifts its
    /// midpoint, paper III-A2).
    pub fn dropped_measurements(&self) -> usize {
        self.dropped
    }

    /// The predictor (its newest measurement and predictions).
    pub fn predictor(&self) -> &PosePredictor {
        &self.predictor
    }

    /// The stage.
    pub fn stage(&self) -> Stage {
        self.stage
    }

    /// The planner's last refusal, if any.
    pub fn last_plan_error(&self) -> Option<&PlanError> {
        self.last_plan_error.as_ref()
    }

    /// A solve finished at `now_s` for a frame taken at `taken_at_s`: its pose, or `None`
    /// when the vision found no gear. Returns what the predictor did with it.
    pub fn measurement(
        &mut self,
        now_s: f64,
        taken_at_s: f64,
        pose: Option<&GearPose>,
    ) -> Option<UpdateOutcome> {
        let pose = pose?;
        // A frame the chaser's own body may have hidden part of is not trusted (a partly
        // hidden tire shifts its midpoint): from its encoders at the frame's time, the
        // mechanism's top edge F must be clear of the sight lines to both rear tires (the
        // farther ones, hidden first). Once the final move has begun, a frame with no
        // encoder reading at its time is dropped.
        if !self.frame_is_clear(taken_at_s, pose) {
            self.dropped += 1;
            return None;
        }
        let before = self.predictor.clone();
        let r = self.predictor.update(taken_at_s, pose);
        if r == UpdateOutcome::Accepted {
            if let Some(t) = self.last_taken_s
                && t < taken_at_s
            {
                self.past.push_back((t, before));
                if self.past.len() > PAST_PREDICTORS {
                    self.past.pop_front();
                }
            }
            self.last_taken_s = Some(taken_at_s);
            self.accepted += 1;
            self.last_pose_arrival_s = Some(now_s);
            self.fresh = true;
        }
        Some(r)
    }

    /// How many times the final move was put off by the catch gate (the frame taken as
    /// it began might not have been trusted).
    pub fn catches_put_off(&self) -> usize {
        self.gated
    }

    /// The predictor's own error at a blind horizon of `horizon_s`, measured on the
    /// newest frame: |its Z − the Z predicted for it from the frames up to the newest
    /// one at least `horizon_s` older|, mm. `None` when no kept state is that old.
    pub fn blind_error_mm(&self, horizon_s: f64) -> Option<f64> {
        let (t_new, newest) = self.predictor.latest()?;
        let (_, past) = self
            .past
            .iter()
            .rev()
            .find(|(t, _)| *t <= t_new - horizon_s + 1e-6)?;
        past.predict_z(t_new)
            .map(|z| (newest.position_mm.z - z).abs())
            .filter(|e| e.is_finite())
    }

    /// The chaser's own pose now, from its leg encoders (its own state, not the world's).
    pub fn own_pose(&mut self, pose: Option<ChaserPose>) {
        self.own = pose.filter(ChaserPose::is_finite);
    }

    /// [`Self::own_pose`] read at `now_s`: also kept (for [`OWN_HISTORY_S`]) to know
    /// where the chaser's body was when each frame was taken.
    pub fn own_pose_at(&mut self, now_s: f64, pose: Option<ChaserPose>) {
        self.own_pose(pose);
        if let Some(o) = self.own
            && now_s.is_finite()
        {
            self.own_history.push_back((now_s, o));
            while self
                .own_history
                .front()
                .is_some_and(|(t, _)| *t < now_s - OWN_HISTORY_S)
            {
                self.own_history.pop_front();
            }
        }
    }

    /// The chaser's own pose (from its encoders) at `t_s`: the reading nearest before it
    /// within the last [`OWN_HISTORY_S`].
    pub fn own_pose_before(&self, t_s: f64) -> Option<ChaserPose> {
        self.own_history
            .iter()
            .rev()
            .find(|(t, _)| *t <= t_s + 1e-9)
            .map(|(_, o)| *o)
    }

    /// The chase's settings.
    pub fn params(&self) -> &ChaseParams {
        &self.p
    }

    /// Whether a frame taken at `taken_s` of the gear at `pose` can be trusted. Before the
    /// final move the plan vouches for it (F is kept below the sight lines). Taken after
    /// the final move began, it is trusted only if the chaser's own pose at that time (the
    /// encoder reading nearest before it) kept F at least [`FRAME_CLEARANCE_MM`] below
    /// both rear tires' sight lines.
    fn frame_is_clear(&self, taken_s: f64, pose: &GearPose) -> bool {
        let catching = self
            .catch_started_s
            .is_some_and(|t0| taken_s > t0 - self.p.command_lead_s + 1e-6);
        let own = self.own_pose_before(taken_s);
        if !catching {
            // Phases 1-3: the plan keeps F below the sight lines.
            return true;
        }
        let Some(own) = own else {
            return false;
        };
        let centres = self.p.gear.tire_centres();
        [centres[2], centres[3]].iter().all(|&c| {
            sight_line_clearance(
                &self.p.mechanism,
                &own,
                DVec3::ZERO,
                pose.to_nav(c),
                self.p.gear.tire_radius_mm,
            )
            .is_ok_and(|d| d >= FRAME_CLEARANCE_MM)
        })
    }

    /// The command at `now_s` (called every command period): the pose for
    /// `now_s + command_lead_s`, when the motion controller will have reached it.
    pub fn step(&mut self, now_s: f64) -> Command {
        if !now_s.is_finite() {
            return self.last;
        }
        self.step_at(now_s, now_s + self.p.command_lead_s)
    }

    /// [`Self::step`] at `now_s`, for the pose at `t_s`.
    fn step_at(&mut self, now_s: f64, t_s: f64) -> Command {
        let needed = match self.p.predictor {
            PredictorKind::Off => 1,
            _ => 2,
        };
        // Lost: no pose for too long before the blind final move.
        if matches!(self.stage, Stage::Waiting | Stage::Chasing) {
            let since = self
                .last_pose_arrival_s
                .map_or(now_s, |a| now_s - a)
                .max(0.0);
            if since > self.p.lost_timeout_s {
                self.stage = Stage::Lost;
            }
        }
        let cmd = match self.stage {
            Stage::Waiting => {
                if self.accepted >= needed {
                    self.stage = Stage::Chasing;
                    self.profile = None;
                    return self.step_at(now_s, t_s);
                }
                self.last
            }
            Stage::Chasing => match self.chase(t_s) {
                Some(c) => c,
                None => return self.step_at(now_s, t_s),
            },
            Stage::Poised { until_s } => {
                let Some(pose) = self.poised_pose(t_s).map(|p| self.blended(p, t_s)) else {
                    return self.last;
                };
                if t_s + 1e-9 >= until_s {
                    let v0 = match self
                        .poised_pose(t_s - POISE_RATE_DT_S)
                        .map(|p| self.blended(p, t_s - POISE_RATE_DT_S))
                    {
                        Some(a) => (pose.position_mm.z - a.position_mm.z) / POISE_RATE_DT_S,
                        None => 0.0,
                    };
                    if !self.move_start_frame_at_risk(t_s) {
                        self.begin_catch(t_s, pose, v0);
                        return self.step_at(now_s, t_s);
                    }
                    // The frame taken as the move began might not be trusted: wait at
                    // phase 3 for the next frame.
                    self.aim = self.predictor.predict(t_s);
                    let lead = self.p.command_lead_s;
                    self.stage = Stage::Poised {
                        until_s: self.next_frame_s(t_s + 1e-6) + 0.5 * lead,
                    };
                    self.gated += 1;
                }
                Command {
                    pose,
                    phase: 3,
                    lock: false,
                }
            }
            Stage::Catching {
                t0_s,
                duration_s,
                from,
                v0_mm_s,
                to,
            } => {
                // The end of the move follows the predicted target (blind from here on).
                let to = self.predicted_docking(t0_s + duration_s).unwrap_or(to);
                let s = ((t_s - t0_s) / duration_s).clamp(0.0, 1.0);
                let pose = final_move(&from, &to, v0_mm_s, duration_s, s);
                if s >= 1.0 {
                    self.stage = Stage::Docking {
                        at: to,
                        lock_at_s: now_s + self.p.settle_s,
                    };
                }
                Command {
                    pose,
                    phase: 3,
                    lock: false,
                }
            }
            Stage::Docking { at, lock_at_s } => {
                // Track the docking pose of the predicted target until the lock.
                let at = self.predicted_docking(t_s).unwrap_or(at);
                self.stage = Stage::Docking { at, lock_at_s };
                // Lock as soon as the chaser's own encoders say it is where it should be
                // now (or after the longest settle): no fixed wait.
                let here = self.predicted_docking(now_s).unwrap_or(at);
                let arrived = self.own.is_some_and(|o| {
                    (o.position_mm - here.position_mm).length() < ARRIVED_MM
                        && (o.roll_deg - here.roll_deg).abs() < ARRIVED_DEG
                        && (o.pitch_deg - here.pitch_deg).abs() < ARRIVED_DEG
                        && (o.yaw_deg - here.yaw_deg).abs() < ARRIVED_DEG
                });
                Command {
                    pose: at,
                    phase: 4,
                    lock: arrived || now_s >= lock_at_s,
                }
            }
            Stage::Lost | Stage::Infeasible => Command {
                lock: false,
                ..self.last
            },
        };
        if cmd.pose.is_finite() {
            self.last = cmd;
        }
        self.last
    }

    /// How long the final move from `from` to `to` (Z velocity `v0` at its start) takes:
    /// with the chaser's kinematics, the shortest with every leg within
    /// [`FINAL_LEG_SPEED_FRACTION`] of its speed limit along the move's whole path;
    /// without, at the scene's mean speed.
    fn final_duration(&self, from: &ChaserPose, to: &ChaserPose, v0: f64) -> f64 {
        let rise = (from.position_mm - to.position_mm).length();
        let turn = [
            from.roll_deg - to.roll_deg,
            from.pitch_deg - to.pitch_deg,
            from.yaw_deg - to.yaw_deg,
        ]
        .iter()
        .map(|d| d.abs().to_radians() * ATTITUDE_LEVER_MM)
        .fold(0.0, f64::max);
        let fallback = ((rise + turn) / self.p.final_speed_mm_s).max(MIN_FINAL_MOVE_S);
        let Some(k) = &self.kinematics else {
            return fallback;
        };
        let v_max = k.max_leg_speed_mm_s() * FINAL_LEG_SPEED_FRACTION;
        if v_max.is_nan() || v_max <= 0.0 {
            return fallback;
        }
        const SAMPLES: usize = 40;
        // The path's shape depends on its length through v0·T: a few fixed-point passes.
        let mut t = MIN_FINAL_MOVE_S;
        for _ in 0..6 {
            let mut prev: Option<[f64; 6]> = None;
            let mut rate = 0.0f64; // leg travel per unit of s, mm
            for i in 0..=SAMPLES {
                let s = i as f64 / SAMPLES as f64;
                let Some(l) = k.leg_lengths_mm(&final_move(from, to, v0, t, s)) else {
                    return fallback;
                };
                if let Some(p) = prev {
                    for leg in 0..6 {
                        rate = rate.max((l[leg] - p[leg]).abs() * SAMPLES as f64);
                    }
                }
                prev = Some(l);
            }
            let need = (rate / v_max).max(MIN_FINAL_MOVE_S);
            let done = (need - t).abs() < 1e-3;
            t = need;
            if done {
                break;
            }
        }
        if t.is_finite() { t } else { fallback }
    }

    /// `pose` with the fading re-plan jump added (a smoothstep from 1 to 0 over T_s).
    fn blended(&self, pose: ChaserPose, t_s: f64) -> ChaserPose {
        let Some((t0, d)) = self.blend else {
            return pose;
        };
        let ts = self.p.pose_period_s.max(1e-9);
        let a = ((t_s - t0) / ts).clamp(0.0, 1.0);
        let w = 1.0 - a * a * (3.0 - 2.0 * a);
        ChaserPose {
            position_mm: pose.position_mm + d.position_mm * w,
            roll_deg: pose.roll_deg + d.roll_deg * w,
            pitch_deg: pose.pitch_deg + d.pitch_deg * w,
            yaw_deg: pose.yaw_deg + d.yaw_deg * w,
        }
    }

    /// The time of the first frame at or after `t_s`: frames come every T_s from the
    /// newest one taken in (the controller's own camera trigger).
    fn next_frame_s(&self, t_s: f64) -> f64 {
        let ts = self.p.pose_period_s;
        match self.last_taken_s {
            Some(last) if ts > 0.0 => last + ((t_s - last) / ts - 1e-9).ceil().max(0.0) * ts,
            _ => t_s,
        }
    }

    /// Where the chase stops climbing: the phase-3 height, or `phase3_standoff_mm` before
    /// it along the phase 2 → 3 path (never before phase 2).
    fn stop_z(&self, plan: &ChasePlan) -> f64 {
        let z2 = plan.pose(Phase::Raised).position_mm.z;
        let z3 = plan.pose(Phase::Tilted).position_mm.z;
        z3 + self.p.phase3_standoff_mm.clamp(0.0, (z2 - z3).max(0.0))
    }

    /// The phase-3 pose for the target predicted at `t_s`.
    fn poised_pose(&mut self, t_s: f64) -> Option<ChaserPose> {
        let plan = self.plan_for(t_s)?;
        self.aim = self.predictor.predict(t_s);
        Some(self.pose_on_plan(&plan, self.stop_z(&plan)))
    }

    /// The catch gate: whether the frame taken as a final move begins (at command time
    /// `t_s`) may be one the chaser will not trust, because of the predictor's own miss.
    ///
    /// The move's first set point goes out before that frame is taken (with a command
    /// lead), so the frame is trusted only if the encoders then keep the mechanism's edge
    /// F at least [`FRAME_CLEARANCE_MM`] below the sight lines to the rear tires. The
    /// chaser knows F's clearance to the tires *predicted* for that frame; the real tires
    /// are off by the predictor's miss, which the newest frame measured one frame period
    /// ahead ([`Self::blind_error_mm`]; a tire's sight line moves at F by less than the
    /// tire does). When that clearance less the miss is under the trust margin, the frame
    /// may be dropped, and the move would be blind from the frame before, a frame period
    /// longer, with a predictor just seen to be off: the move waits for the next frame.
    /// Not gated: prediction off (the paper's track 1, flown as the paper does); no
    /// command lead (the frame is taken before the move's first set point: the plan
    /// vouches for it); no encoder reading or too few frames to check; and F within the
    /// margin of the predicted sight lines already (no wait would change that). A
    /// predictor that keeps missing by that much keeps the chaser waiting at phase 3,
    /// clear of the tires, until the episode's time runs out.
    fn move_start_frame_at_risk(&self, t_s: f64) -> bool {
        let ts = self.p.pose_period_s;
        if self.p.predictor == PredictorKind::Off || self.p.command_lead_s <= 0.0 || ts <= 0.0 {
            return false;
        }
        let (Some(last), Some(own)) = (self.last_taken_s, self.own) else {
            return false;
        };
        let frame = last + ((t_s - last) / ts + 1e-9).floor().max(0.0) * ts;
        let (Some(gear), Some(miss)) = (self.predictor.predict(frame), self.blind_error_mm(ts))
        else {
            return false;
        };
        let centres = self.p.gear.tire_centres();
        let clearance = [centres[2], centres[3]]
            .iter()
            .map(|&c| {
                sight_line_clearance(
                    &self.p.mechanism,
                    &own,
                    DVec3::ZERO,
                    gear.to_nav(c),
                    self.p.gear.tire_radius_mm,
                )
                .unwrap_or(f64::NAN)
            })
            .fold(f64::INFINITY, f64::min);
        clearance.is_finite()
            && clearance >= FRAME_CLEARANCE_MM
            && clearance - miss < FRAME_CLEARANCE_MM
    }

    /// Starts the final move at `t_s` from `from` (Z velocity `v0`).
    fn begin_catch(&mut self, t_s: f64, from: ChaserPose, v0: f64) {
        let dock_now = self.predicted_docking(t_s).unwrap_or(from);
        let duration = self.final_duration(&from, &dock_now, v0);
        let to = self.predicted_docking(t_s + duration).unwrap_or(dock_now);
        self.stage = Stage::Catching {
            t0_s: t_s,
            duration_s: duration,
            from,
            v0_mm_s: v0,
            to,
        };
        self.catch_started_s = Some(t_s);
    }

    /// The plan for the target predicted at `t_s`.
    fn plan_for(&self, t_s: f64) -> Option<ChasePlan> {
        let g = self.predictor.predict(t_s)?;
        ChasePlan::with_clearance(
            &self.p.mechanism,
            &self.p.gear,
            &g,
            DVec3::ZERO,
            self.p.clearance_mm,
        )
        .ok()
    }

    /// The docking pose (phase 4) for the target predicted at `t_s`.
    fn predicted_docking(&self, t_s: f64) -> Option<ChaserPose> {
        self.plan_for(t_s).map(|p| p.pose(Phase::Docked))
    }

    /// Phases 1 → 3; `None` when the final move begins (the caller steps again).
    fn chase(&mut self, t_s: f64) -> Option<Command> {
        let own = match self.profile {
            // Past its end a profile holds its goal (the commands stop there).
            Some((t0, prof)) if t_s - t0 >= prof.duration_s => ZState {
                z_mm: prof.position(prof.duration_s),
                v_mm_s: 0.0,
            },
            Some((t0, prof)) => prof.state_at(t_s - t0),
            None => ZState {
                z_mm: self.last.pose.position_mm.z,
                v_mm_s: 0.0,
            },
        };
        if self.fresh || self.profile.is_none() {
            self.fresh = false;
            self.replan(t_s, own);
        }
        let (Some((t0, prof)), Some(plan)) = (self.profile, self.plan) else {
            return Some(self.last);
        };
        let tau = t_s - t0;
        if self.catch_at_end && tau >= prof.duration_s {
            // Phase 3 reached: the final move to the docking pose predicted for its end.
            // Phase 3 reached: wait there for the next frame, then the final move, from
            // the command nearest the frame (the move starts slowly: at the frame the
            // mechanism has not yet risen).
            let lead = self.p.command_lead_s;
            self.stage = Stage::Poised {
                until_s: self.next_frame_s(t_s - lead) + 0.5 * lead,
            };
            return None;
        }
        // Never above the phase-3 height while chasing (it would put F in the sight line
        // and the gripper into the tires): Z1 points down.
        let z3 = plan.pose(Phase::Tilted).position_mm.z;
        let z = prof
            .position(tau.min(prof.duration_s))
            .max(z3 - PHASE3_MARGIN_MM);
        let pose = self.blended(self.pose_on_plan(&plan, z), t_s);
        let phase = phase_of(&plan, z, self.p.phase3_standoff_mm);
        Some(Command {
            pose,
            phase,
            lock: false,
        })
    }

    /// Re-plans at `t_s` from the chaser's own Z state.
    fn replan(&mut self, t_s: f64, own: ZState) {
        let Some(predicted) = self.predictor.predict(t_s + self.horizon_s) else {
            return;
        };
        let plan = match ChasePlan::with_clearance(
            &self.p.mechanism,
            &self.p.gear,
            &predicted,
            DVec3::ZERO,
            self.p.clearance_mm,
        ) {
            Ok(p) => p,
            Err(e) => {
                self.last_plan_error = Some(e);
                if self.plan.is_none() {
                    self.stage = Stage::Infeasible;
                }
                return;
            }
        };
        let goal = self.stop_z(&plan);
        let ts = self.p.pose_period_s;
        let away = (goal - own.z_mm) * own.v_mm_s < 0.0;
        let arrival = if away {
            None
        } else {
            ZProfile::to_arrival(own, goal, self.p.phase3_speed_mm_s).ok()
        };
        let (prof, catch) = match arrival {
            // Eq. 8: Δt_{i+1} = the time to reach the goal; below T_s the catch comes at
            // the end of this profile.
            Some(prof) => (prof, prof.duration_s < ts),
            // The goal moved behind the chaser's motion (no arrival at the phase-3 speed):
            // turn back and reach it in one period, no catch yet.
            None => match ZProfile::reach_in(own, goal, ts) {
                Ok(prof) => (prof, false),
                Err(_) => return,
            },
        };
        let had_plan = self.plan.is_some();
        self.plan = Some(plan);
        self.aim = Some(predicted);
        self.profile = Some((t_s, prof));
        if had_plan {
            // Fade the new plan's jump out instead of commanding it (eq. 9-10 keep the
            // chaser's acceleration small; Z starts from the chaser's own state already).
            let new = self.pose_on_plan(&plan, prof.position(0.0));
            let old = self.last.pose;
            self.blend = Some((
                t_s,
                ChaserPose {
                    position_mm: DVec3::new(
                        old.position_mm.x - new.position_mm.x,
                        old.position_mm.y - new.position_mm.y,
                        0.0,
                    ),
                    roll_deg: old.roll_deg - new.roll_deg,
                    pitch_deg: old.pitch_deg - new.pitch_deg,
                    yaw_deg: old.yaw_deg - new.yaw_deg,
                },
            ));
        }
        self.catch_at_end = catch;
        self.horizon_s = prof.duration_s.min(ts).max(0.0);
    }

    /// The plan's pose at height `z` between phases 1 and 3.
    fn pose_on_plan(&self, plan: &ChasePlan, z: f64) -> ChaserPose {
        let [p1, p2, p3] = [Phase::Start, Phase::Raised, Phase::Tilted].map(|ph| plan.pose(ph));
        let (z1, z2, z3) = (p1.position_mm.z, p2.position_mm.z, p3.position_mm.z);
        let (a, b, f) = if (z - z2) * (z1 - z2) >= 0.0 {
            // Between 1 and 2 (or below 1): straight up, level.
            (p1, p1, 0.0)
        } else {
            let f = if (z2 - z3).abs() > 1e-9 {
                ((z2 - z) / (z2 - z3)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            (p2, p3, f)
        };
        let lerp = |x: f64, y: f64| x + (y - x) * f;
        // Roll and yaw follow the predicted gear all along (Fig. 20: the chaser follows
        // the compound motion), so the final move has only the tilt left to undo; pitch
        // is the plan's (the tilt keeps F under the sight line).
        let (roll, yaw) = self.aim.map_or((0.0, 0.0), |g| (g.roll_deg, g.yaw_deg));
        ChaserPose {
            position_mm: DVec3::new(
                lerp(a.position_mm.x, b.position_mm.x),
                lerp(a.position_mm.y, b.position_mm.y),
                z,
            ),
            roll_deg: lerp(a.roll_deg, b.roll_deg) + roll,
            pitch_deg: lerp(a.pitch_deg, b.pitch_deg),
            yaw_deg: lerp(a.yaw_deg, b.yaw_deg) + yaw,
        }
    }
}

/// Which phase a height is in: 1 below phase 2's height, 2 between 2 and 3, 3 at 3 (or
/// at the stand-off before it).
fn phase_of(plan: &ChasePlan, z: f64, standoff_mm: f64) -> u8 {
    let z2 = plan.pose(Phase::Raised).position_mm.z;
    let z3 = plan.pose(Phase::Tilted).position_mm.z;
    // Z1 points down: climbing lowers z.
    if z > z2 {
        1
    } else if z > z3 + standoff_mm.clamp(0.0, (z2 - z3).max(0.0)) + 0.5 {
        2
    } else {
        3
    }
}

/// Fraction of the final move by which the attitude and the horizontal position are done:
/// the gripper levels (its far end, raised by the phase-3 tilt, comes down) and centres
/// under the tires before the last of the climb, so its rear cradles never meet the rear
/// tires first.
pub const ALIGN_FIRST: f64 = 0.6;

/// Fraction of the final move (and of its alignment) spent speeding up, and again slowing
/// down: a trapezoidal speed profile, whose peak is 1/(1 − r) of the mean (a cubic's is
/// 1.5): the same leg speed limit flies a shorter move.
pub const FINAL_RAMP: f64 = 0.25;

/// The trapezoidal profile from 0 to 1 at `s` ∈ [0, 1]: speed ramps up over
/// [`FINAL_RAMP`], holds, and ramps down; zero speed at both ends.
fn trapezoid(s: f64) -> f64 {
    let r = FINAL_RAMP;
    let v = 1.0 / (1.0 - r);
    let s = s.clamp(0.0, 1.0);
    if s <= r {
        v * s * s / (2.0 * r)
    } else if s >= 1.0 - r {
        1.0 - v * (1.0 - s) * (1.0 - s) / (2.0 * r)
    } else {
        v * (r / 2.0 + (s - r))
    }
}

/// The final move at fraction `s` ∈ [0, 1]: Z from z0 to z1 on the trapezoid, plus the
/// Hermite term s(1 − s)² that starts it at the Z velocity v0 and ends it at rest; the
/// other components on the trapezoid, finished at [`ALIGN_FIRST`].
fn final_move(from: &ChaserPose, to: &ChaserPose, v0: f64, duration_s: f64, s: f64) -> ChaserPose {
    let h = trapezoid(s / ALIGN_FIRST);
    let lerp = |a: f64, b: f64| a + (b - a) * h;
    let (z0, z1) = (from.position_mm.z, to.position_mm.z);
    let z = z0 + (z1 - z0) * trapezoid(s) + s * (1.0 - s) * (1.0 - s) * v0 * duration_s;
    ChaserPose {
        position_mm: DVec3::new(
            lerp(from.position_mm.x, to.position_mm.x),
            lerp(from.position_mm.y, to.position_mm.y),
            z,
        ),
        roll_deg: lerp(from.roll_deg, to.roll_deg),
        pitch_deg: lerp(from.pitch_deg, to.pitch_deg),
        yaw_deg: lerp(from.yaw_deg, to.yaw_deg),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mech() -> Mechanism {
        let (fx, fz) = (190.0f64, 60.0f64);
        Mechanism {
            l_c0_mm: 400.0 - fx,
            h_c_mm: fz,
            a_c_mm: fx.hypot(fz),
            beta0: fz.atan2(fx),
            h_t_mm: 85.0,
            h_ct_mm: 111.2,
        }
    }

    fn params(predictor: PredictorKind) -> ChaseParams {
        let m = mech();
        ChaseParams {
            mechanism: m,
            gear: GearGeometry::default(),
            pose_period_s: 0.26,
            phase3_speed_mm_s: 20.0,
            final_speed_mm_s: 50.0,
            settle_s: 0.05,
            command_lead_s: 0.0,
            lost_timeout_s: 1.0,
            clearance_mm: 3.0,
            predictor,
            phase3_standoff_mm: 0.0,
            start: ChaserPose {
                position_mm: DVec3::new(400.0, 0.0, -111.2 + m.h_ct_mm + m.h_c_mm),
                ..ChaserPose::default()
            },
        }
    }

    fn target(t: f64) -> GearPose {
        let w = std::f64::consts::TAU * 0.15;
        GearPose {
            position_mm: DVec3::new(
                400.0,
                0.0,
                -111.2 - 19.0 * (w * t + std::f64::consts::PI).sin(),
            ),
            ..GearPose::default()
        }
    }

    /// Flies the chase against the paper's sinusoid with perfect poses (latency 0.26 s),
    /// commands every 0.04 s; returns the command at the lock and its time.
    fn fly(kind: PredictorKind) -> Option<(f64, ChaserPose)> {
        let mut c = Chaser::new(params(kind));
        let (ts, lat, dt) = (0.26, 0.26, 0.04);
        let mut next_frame = 0.0;
        let mut pending: Vec<(f64, f64)> = Vec::new();
        let mut t = 0.0;
        while t < 30.0 {
            while next_frame <= t + 1e-9 {
                pending.push((next_frame, next_frame + lat));
                next_frame += ts;
            }
            pending.retain(|&(taken, ready)| {
                if ready <= t + 1e-9 {
                    c.measurement(t, taken, Some(&target(taken)));
                    false
                } else {
                    true
                }
            });
            let cmd = c.step(t);
            assert!(cmd.pose.is_finite());
            if cmd.lock {
                return Some((t, cmd.pose));
            }
            t += dt;
        }
        None
    }

    #[test]
    fn with_prediction_the_lock_is_within_the_tolerance() {
        for kind in [
            PredictorKind::Linear,
            PredictorKind::Sinusoid(Default::default()),
        ] {
            let (t, pose) = fly(kind).expect("locks");
            let want = target(t).position_mm.z + mech().h_t_mm;
            let err = (pose.position_mm.z - want).abs();
            eprintln!("{kind:?}: lock at {t:.2} s, Z error {err:.2} mm");
            assert!(err < 4.0, "{kind:?}: {err} mm");
        }
    }

    /// T_s = 0.5 s and the paper's sinusoid 1.3 times larger and faster, frames solved
    /// 0.2 s after they are taken, set points one command period (0.04 s) ahead and
    /// reached exactly (the encoders read each set point when its time comes), a final
    /// move of `final_speed` mm/s: each catch's start (time, and whether its first frame
    /// was then at risk) and the moves put off.
    fn fly_fast(kind: PredictorKind, final_speed: f64, lead: f64) -> (Vec<(f64, bool)>, usize) {
        let mut p = params(kind);
        p.pose_period_s = 0.5;
        p.final_speed_mm_s = final_speed;
        p.command_lead_s = lead;
        let mut c = Chaser::new(p);
        let w = std::f64::consts::TAU * 0.15 * 1.3;
        let pose = |t: f64| GearPose {
            position_mm: DVec3::new(400.0, 0.0, -111.2 + 1.3 * 19.0 * (w * t).sin()),
            ..GearPose::default()
        };
        let (ts, lat, dt) = (0.5, 0.2, 0.04);
        let (mut next_frame, mut t) = (0.0, 0.0);
        let mut pending: Vec<f64> = Vec::new();
        let mut catches = Vec::new();
        let mut set_points: std::collections::VecDeque<(f64, ChaserPose)> = Default::default();
        while t < 30.0 {
            // The encoders: the set point whose time has come.
            while set_points.len() > 1 && set_points[1].0 <= t + 1e-9 {
                set_points.pop_front();
            }
            let own = set_points
                .front()
                .filter(|(at, _)| *at <= t + 1e-9)
                .map(|(_, p)| *p);
            c.own_pose_at(t, own);
            while next_frame <= t + 1e-9 {
                pending.push(next_frame);
                next_frame += ts;
            }
            pending.retain(|&taken| {
                if taken + lat <= t + 1e-9 {
                    c.measurement(t, taken, Some(&pose(taken)));
                    false
                } else {
                    true
                }
            });
            let poised = matches!(c.stage(), Stage::Poised { .. });
            let cmd = c.step(t);
            set_points.push_back((t + lead, cmd.pose));
            if poised && matches!(c.stage(), Stage::Catching { .. }) {
                catches.push((t, c.move_start_frame_at_risk(t + lead)));
            }
            if cmd.lock {
                return (catches, c.catches_put_off());
            }
            t += dt;
        }
        panic!("no lock in 30 s");
    }

    #[test]
    fn the_final_move_waits_while_its_first_frame_might_not_be_trusted() {
        // Near the turning points the Kalman filter misses this motion by more than F's
        // clearance to the predicted sight lines allows: the frame taken as the move
        // would begin might be dropped, so the move waits for a frame that is not at risk.
        let kal = PredictorKind::Kalman(Default::default());
        let (catches, put_off) = fly_fast(kal, 150.0, 0.04);
        eprintln!("catches {catches:?}, {put_off} put off");
        assert!(put_off >= 1, "the gate never acted");
        assert_eq!(catches.len(), 1);
        assert!(!catches[0].1, "caught with its first frame at risk");
        // Not gated: with no command lead (the frame comes before the move's first set
        // point), and with prediction off.
        for (kind, lead) in [(kal, 0.0), (PredictorKind::Off, 0.04)] {
            let (_, put_off) = fly_fast(kind, 150.0, lead);
            assert_eq!(put_off, 0, "{kind:?}, lead {lead} s");
        }
    }

    #[test]
    fn blind_error_is_the_prediction_from_older_frames_checked_on_the_newest() {
        let mut c = Chaser::new(params(PredictorKind::Linear));
        let at = |z: f64| GearPose {
            position_mm: DVec3::new(400.0, 0.0, z),
            ..GearPose::default()
        };
        assert_eq!(c.blind_error_mm(0.26), None);
        for (k, z) in [-111.2, -112.2, -113.2, -110.2].iter().enumerate() {
            c.measurement(0.3 + 0.26 * k as f64, 0.26 * k as f64, Some(&at(*z)));
        }
        // From frames 0-2 (1 mm a frame), frame 3 was predicted at -114.2: 4 mm off.
        assert!((c.blind_error_mm(0.26).unwrap() - 4.0).abs() < 1e-9);
        // From frames 0-1, two frames ahead: -114.2 too.
        assert!((c.blind_error_mm(0.52).unwrap() - 4.0).abs() < 1e-9);
        // No state kept from three frames back.
        assert_eq!(c.blind_error_mm(0.78), None);
    }

    #[test]
    fn without_prediction_the_chaser_aims_at_the_last_measurement() {
        // Track 1 of Fig. 16: the goal is the stale pose; how far that lands from the
        // moving target is measured by the closed-loop episodes (sim), not asserted here.
        let mut c = Chaser::new(params(PredictorKind::Off));
        c.measurement(0.26, 0.0, Some(&target(0.0)));
        let cmd = c.step(0.3);
        assert_eq!(c.stage(), Stage::Chasing);
        let plan = ChasePlan::new(&mech(), &GearGeometry::default(), &target(0.0)).unwrap();
        assert!(cmd.pose.position_mm.z <= plan.pose(Phase::Start).position_mm.z + 1e-9);
        let later = c.predictor().predict(5.0).unwrap();
        assert_eq!(later.position_mm, target(0.0).position_mm);
    }

    #[test]
    fn the_trapezoid_is_continuous_and_ends_at_rest() {
        assert!(trapezoid(0.0).abs() < 1e-12);
        assert!((trapezoid(1.0) - 1.0).abs() < 1e-12);
        let h = 1e-6;
        let speed = |s: f64| (trapezoid(s + h) - trapezoid(s - h)) / (2.0 * h);
        assert!(speed(h).abs() < 1e-3 && speed(1.0 - h).abs() < 1e-3);
        // Continuous at the ramps' ends, and the peak speed 1/(1 − r).
        for s in [FINAL_RAMP, 1.0 - FINAL_RAMP] {
            assert!((trapezoid(s + 1e-9) - trapezoid(s - 1e-9)).abs() < 1e-8);
        }
        assert!((speed(0.5) - 1.0 / (1.0 - FINAL_RAMP)).abs() < 1e-6);
        // Monotone.
        let mut last = 0.0;
        for i in 0..=1000 {
            let p = trapezoid(f64::from(i) / 1000.0);
            assert!(p >= last - 1e-12);
            last = p;
        }
    }

    #[test]
    fn no_poses_means_lost_and_a_held_finite_command() {
        let mut c = Chaser::new(params(PredictorKind::Linear));
        c.measurement(0.26, 0.0, Some(&target(0.0)));
        c.measurement(0.52, 0.26, Some(&target(0.26)));
        let mut t = 0.52;
        let mut last = c.step(t);
        while t < 3.0 {
            t += 0.04;
            last = c.step(t);
            assert!(last.pose.is_finite());
        }
        assert_eq!(c.stage(), Stage::Lost);
        assert!(!last.lock);
        // A NaN pose is refused.
        assert_eq!(
            c.measurement(
                3.0,
                2.9,
                Some(&GearPose {
                    position_mm: DVec3::NAN,
                    ..GearPose::default()
                })
            ),
            Some(UpdateOutcome::NonFinite)
        );
    }
}
