//! The platform's 1 mm step response (paper II-B: 9.6 % overshoot, 0.014 s settling) and
//! the verdict against the paper's figures.

use super::*;

/// A base-frame axis of the top plate's motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// Base x.
    X,
    /// Base y.
    Y,
    /// Base z (toward the top plate).
    Z,
}

impl Axis {
    /// The unit vector.
    pub fn unit(self) -> DVec3 {
        match self {
            Self::X => DVec3::X,
            Self::Y => DVec3::Y,
            Self::Z => DVec3::Z,
        }
    }
}

/// A measured step response of the top plate's centre along one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResponse {
    /// `(peak − final) / final`, %.
    pub overshoot_pct: f64,
    /// The time after the step from which the displacement stays within 2 % of the final
    /// value, s (interpolated between samples).
    pub settling_s: f64,
    /// 10 % to 90 % of the final value, s (interpolated).
    pub rise_s: f64,
    /// The final value: the mean displacement over the last 10 % of the record, mm.
    pub final_mm: f64,
    /// `(t_s, displacement_mm)` after every physics step, from the step (t = 0, the
    /// settled position before the step) on.
    pub samples: Vec<(f64, f64)>,
}

/// The paper's measured overshoot of a 1 mm step (II-B), %.
pub const PAPER_OVERSHOOT_PCT: f64 = 9.6;

/// The paper's measured settling time of a 1 mm step (II-B), s.
pub const PAPER_SETTLING_S: f64 = 0.014;

/// The tolerance accepted around each of the paper's figures: ±20 % of the figure.
pub const PAPER_TOLERANCE: f64 = 0.2;

/// [`PAPER_TOLERANCE`] as it is printed (and written in `docksim step-response --json`).
pub const PAPER_TOLERANCE_TEXT: &str = "±20 %";

/// Whether `measured` lies within [`PAPER_TOLERANCE`] of the paper's figure `paper`
/// (bounds included; a NaN or infinite `measured` never does).
pub fn within_paper_tolerance(measured: f64, paper: f64) -> bool {
    (measured - paper).abs() <= PAPER_TOLERANCE * paper
}

/// A [`StepResponse`] held against the paper's figures (II-B), each within
/// [`PAPER_TOLERANCE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepVerdict {
    /// The overshoot is within ±20 % of [`PAPER_OVERSHOOT_PCT`].
    pub overshoot_within: bool,
    /// The settling time is within ±20 % of [`PAPER_SETTLING_S`].
    pub settling_within: bool,
}

impl StepVerdict {
    /// The verdict on a measured step response.
    pub fn of(r: &StepResponse) -> Self {
        Self {
            overshoot_within: within_paper_tolerance(r.overshoot_pct, PAPER_OVERSHOOT_PCT),
            settling_within: within_paper_tolerance(r.settling_s, PAPER_SETTLING_S),
        }
    }

    /// Both figures are within the tolerance.
    pub fn all_within(self) -> bool {
        self.overshoot_within && self.settling_within
    }
}

impl StepResponse {
    /// This response against the paper's figures: [`StepVerdict::of`].
    pub fn verdict(&self) -> StepVerdict {
        StepVerdict::of(self)
    }
}

/// How long the platform settles at home before the step, s.
pub const SETTLE_S: f64 = 0.1;

/// How long the step response is recorded, s.
pub const RECORD_S: f64 = 0.2;

/// The step response of a default-configured ([`RigConfig::default`] with `gains`)
/// upright platform: see [`step_response_with`].
pub fn step_response(
    geometry: &StewartGeometry,
    gains: MotorGains,
    dt_s: f64,
    substeps: usize,
    axis: Axis,
    step_mm: f64,
) -> Result<StepResponse, StewartError> {
    let config = RigConfig {
        gains,
        ..RigConfig::default()
    };
    step_response_with(
        geometry,
        &config,
        PhysicsTiming {
            dt_s,
            substeps,
            ..PhysicsTiming::default()
        },
        axis,
        step_mm,
    )
}

/// Builds a fresh world (gravity −9.81 m/s² along the platform's −z, no colliders), lets
/// the platform settle at home for [`SETTLE_S`], commands a step of `step_mm` of the top
/// plate along `axis` (no feed-forward, no speed clamp) and records [`RECORD_S`].
pub fn step_response_with(
    geometry: &StewartGeometry,
    config: &RigConfig,
    timing: PhysicsTiming,
    axis: Axis,
    step_mm: f64,
) -> Result<StepResponse, StewartError> {
    if !(step_mm.is_finite() && step_mm != 0.0) {
        return Err(StewartError::InvalidInput {
            input: "step_mm".to_owned(),
            reason: format!("must be finite and non-zero, got {step_mm}"),
        });
    }
    if !(timing.dt_s.is_finite() && timing.dt_s > 0.0) {
        return Err(StewartError::InvalidInput {
            input: "dt_s".to_owned(),
            reason: format!("must be positive, got {}", timing.dt_s),
        });
    }
    let config = RigConfig {
        gravity_m_s2: DVec3::new(0.0, 0.0, -9.81),
        command_period_s: None,
        colliders: false,
        ..*config
    };
    let mut world = PhysicsWorld {
        gravity: config.gravity_m_s2.as_vec3(),
        integration_parameters: timing.integration_parameters(),
        ..PhysicsWorld::default()
    };
    let mut rig = StewartRig::new(
        geometry,
        &config,
        &RigMount::default(),
        &mut world.bodies,
        &mut world.colliders,
        &mut world.impulse_joints,
    )?;
    let settle_steps = (SETTLE_S / timing.dt_s).round() as usize;
    for _ in 0..settle_steps {
        world.step();
    }
    let dir = axis.unit();
    let start = rig.top_pose(&world.bodies).translation_mm.dot(dir);
    rig.set_pose_target(
        &mut world.impulse_joints,
        &PlatformPose::new(dir * step_mm, DQuat::IDENTITY),
        None,
    )?;
    let record_steps = (RECORD_S / timing.dt_s).round() as usize;
    let mut samples = Vec::with_capacity(record_steps + 1);
    samples.push((0.0, 0.0));
    for k in 1..=record_steps {
        world.step();
        let x = rig.top_pose(&world.bodies).translation_mm.dot(dir) - start;
        samples.push((k as f64 * timing.dt_s, x));
    }
    Ok(analyse_step(samples))
}

/// Overshoot, 2 % settling and 10-90 % rise of a recorded step (`samples` from t = 0).
fn analyse_step(samples: Vec<(f64, f64)>) -> StepResponse {
    let n = samples.len();
    let tail = &samples[n - (n / 10).max(1)..];
    let final_mm = tail.iter().map(|s| s.1).sum::<f64>() / tail.len() as f64;
    // Work on the response normalized to a positive final value of 1.
    let y: Vec<(f64, f64)> = samples.iter().map(|&(t, x)| (t, x / final_mm)).collect();
    let peak = y.iter().map(|s| s.1).fold(f64::MIN, f64::max);
    let overshoot_pct = (peak - 1.0).max(0.0) * 100.0;
    // Interpolated time at which y crosses `level` between samples i-1 and i.
    let cross = |i: usize, level: f64| {
        let ((t0, y0), (t1, y1)) = (y[i - 1], y[i]);
        if y1 == y0 {
            t1
        } else {
            t0 + (t1 - t0) * (level - y0) / (y1 - y0)
        }
    };
    let settling_s = match y.iter().rposition(|s| (s.1 - 1.0).abs() > 0.02) {
        None => 0.0,
        Some(i) if i + 1 >= n => f64::INFINITY,
        Some(i) => {
            let level = if y[i].1 > 1.0 { 1.02 } else { 0.98 };
            cross(i + 1, level)
        }
    };
    let first_above = |level: f64| {
        y.iter()
            .position(|s| s.1 >= level)
            .map(|i| cross(i.max(1), level))
    };
    let rise_s = match (first_above(0.1), first_above(0.9)) {
        (Some(a), Some(b)) => b - a,
        _ => f64::INFINITY,
    };
    StepResponse {
        overshoot_pct,
        settling_s,
        rise_s,
        final_mm,
        samples,
    }
}
