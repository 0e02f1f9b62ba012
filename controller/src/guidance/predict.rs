//! Prediction of the target's pose (paper IV-A, eq. 5-8).
//!
//! Solving a frame takes time: the pose of a frame taken at t_k is available at
//! t_k + latency, and the chaser uses it to reach the target one step later. A predictor
//! takes each measurement with the time its frame was *taken* ([`PosePredictor::update`])
//! and answers for any time ([`PosePredictor::predict`]), so the latency is simply the
//! gap between the two times the caller passes.
//!
//! All six components (x, y, z, roll, pitch, yaw) go through the same scalar predictor,
//! one independent instance each, with the same parameters in each component's own unit
//! (mm or degrees). Angles are unwrapped first (each new angle is taken within 180° of the
//! previous one) so a yaw crossing ±180° is no jump; predicted angles are wrapped back
//! into (−180°, 180°].
//!
//! The predictors ([`PredictorKind`]):
//! - `Off`: the last measurement (the paper's track 1);
//! - `Linear`: eq. 5-6, the line through the last two measurements: zp = z_i + k_i·Δt
//!   with k_i = (z_i − z_{i−1}) / (t_i − t_{i−1}). The paper divides by T_s; with frames
//!   every T_s that is the same number, and the actual gap stays right when a frame is
//!   lost. Eq. 6's zp_{t,i+1} is `predict(t_i + Δt_i)`.
//! - `Kalman`: a constant-acceleration Kalman filter ([`KalmanParams`]);
//! - `Sinusoid`: a sliding-window least-squares fit of a + b·sin ωt + c·cos ωt, ω found
//!   by a 1-D search ([`SinusoidParams`]).
//!
//! Eq. 7-8's step rule (Δt_{i+1} = S_z / v_z, capped at T_s, "catch next step" once it is
//! below T_s) is [`step_timing`].
//!
//! # Measured errors
//!
//! On z_t = −111.2 − 19·sin(2π·0.15·t) mm, frames every T_s = 0.26 s with 0.26 s latency,
//! each prediction checked at its use time t_k + latency + T_s = t_k + 0.52 s (the end of
//! the step it commands), max |error| over use times up to 20 s (test
//! `prediction_errors_on_the_paper_sinusoid`; defaults; noise seeded):
//!
//! | predictor | clean, from 2 s | clean, from 8 s | 0.3 mm noise (1σ), from 8 s |
//! |---|---|---|---|
//! | Off | 9.22 mm | 9.22 mm | 9.54 mm |
//! | Linear (eq. 5-6) | 3.38 mm | 3.38 mm | 4.75 mm |
//! | Kalman | 2.01 mm | 2.01 mm | 4.22 mm |
//! | Sinusoid fit | 3.38 mm (linear until 12 frames) | 6e-9 mm | 0.37 mm |
//!
//! Linear matches the paper's ≤ 4 mm (Fig. 19). The constant-acceleration Kalman filter
//! cannot reach 1 mm at this horizon: its floor, with q/σ² → ∞ (a quadratic through the
//! last frames), is 0.83 mm clean but then 10.8 mm with 0.3 mm noise. The sinusoid fit is
//! the predictor that meets < 1 mm, once its window holds 12 frames (3.1 s). With 1 mm
//! noise (from 8 s): Linear 9.0 mm, Kalman 9.5 mm, Sinusoid 1.2 mm.

use std::collections::VecDeque;

use crate::gear::GearPose;

/// Number of pose components predicted: x, y, z (mm), roll, pitch, yaw (degrees).
pub const COMPONENTS: usize = 6;

/// Which predictor, with its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PredictorKind {
    /// The last measurement (no prediction).
    Off,
    /// Eq. 5-6: the line through the last two measurements.
    #[default]
    Linear,
    /// Constant-acceleration Kalman filter.
    Kalman(KalmanParams),
    /// Sliding-window sinusoid fit.
    Sinusoid(SinusoidParams),
}

/// Parameters of the constant-acceleration Kalman filter, in each component's unit u
/// (mm or degrees).
///
/// State (value, rate, acceleration); process noise is continuous white jerk of spectral
/// density q = `jerk_psd`, so over a gap dt
/// Q = q·[dt⁵/20, dt⁴/8, dt³/6; dt⁴/8, dt³/3, dt²/2; dt³/6, dt²/2, dt].
/// Only q/σ² matters to the estimate. The default, σ = 0.3 and q = 100 u²/s⁵, was chosen
/// on the paper's sinusoid (jerk amplitude A·ω³ = 15.9 mm/s³) at the 0.52 s horizon: max
/// error clean / with 0.3 mm noise was 3.73 / 5.11 mm at q = 10, 2.01 / 4.22 at q = 100,
/// 1.27 / 4.74 at q = 1000, 0.95 / 7.29 at q = 10⁴: q = 100 is the best with noise and
/// beats Linear (3.38 / 4.75) in both.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanParams {
    /// q, spectral density of the white jerk, u²/s⁵.
    pub jerk_psd: f64,
    /// Measurement noise, 1σ, u.
    pub measurement_sigma: f64,
    /// Prior 1σ of the rate at the first measurement, u/s.
    pub initial_rate_sigma: f64,
    /// Prior 1σ of the acceleration at the first measurement, u/s².
    pub initial_acceleration_sigma: f64,
}

impl Default for KalmanParams {
    fn default() -> Self {
        Self {
            jerk_psd: 100.0,
            measurement_sigma: 0.3,
            initial_rate_sigma: 50.0,
            initial_acceleration_sigma: 50.0,
        }
    }
}

/// Parameters of the sliding-window sinusoid fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinusoidParams {
    /// Measurements in the window.
    pub window: usize,
    /// Fewer measurements than this (and never fewer than 5) predict as `Linear`: a fit
    /// over a small part of a period amplifies noise.
    pub min_samples: usize,
    /// Lowest frequency searched, Hz.
    pub min_freq_hz: f64,
    /// Highest frequency searched, Hz.
    pub max_freq_hz: f64,
    /// Frequencies on the coarse, log-spaced grid before the golden-section refinement.
    pub grid: usize,
}

impl Default for SinusoidParams {
    /// 32 frames (8.3 s at T_s = 0.26 s, 1.25 periods of the paper's 0.15 Hz), a fit from
    /// 12 frames on (3.1 s), 0.05-1 Hz, 40 grid points.
    fn default() -> Self {
        Self {
            window: 32,
            min_samples: 12,
            min_freq_hz: 0.05,
            max_freq_hz: 1.0,
            grid: 40,
        }
    }
}

/// One component's predictor: the seam every predictor fits.
pub trait ScalarPredictor {
    /// Adds the measurement `value` of a frame taken at `t_s`. Callers pass
    /// non-decreasing, finite times; a repeated time replaces (or, for the Kalman filter,
    /// refines) the last measurement.
    fn update(&mut self, t_s: f64, value: f64);
    /// The predicted value at `t_s`; `None` before the first measurement.
    fn predict(&self, t_s: f64) -> Option<f64>;
    /// The last measurement (time, value).
    fn last(&self) -> Option<(f64, f64)>;
}

/// `Off`: holds the last measurement.
#[derive(Debug, Clone, Default)]
pub struct Hold {
    last: Option<(f64, f64)>,
}

impl ScalarPredictor for Hold {
    fn update(&mut self, t_s: f64, value: f64) {
        self.last = Some((t_s, value));
    }
    fn predict(&self, _t_s: f64) -> Option<f64> {
        self.last.map(|(_, v)| v)
    }
    fn last(&self) -> Option<(f64, f64)> {
        self.last
    }
}

/// `Linear`: eq. 5-6, extrapolation along the last two measurements.
#[derive(Debug, Clone, Default)]
pub struct LinearExtrapolation {
    last: Option<(f64, f64)>,
    previous: Option<(f64, f64)>,
}

impl LinearExtrapolation {
    /// Eq. 5's rate k_i, per second; `None` with fewer than two distinct times.
    pub fn rate(&self) -> Option<f64> {
        let ((t1, v1), (t0, v0)) = (self.last?, self.previous?);
        let k = (v1 - v0) / (t1 - t0);
        (t1 > t0 && k.is_finite()).then_some(k)
    }
}

impl ScalarPredictor for LinearExtrapolation {
    fn update(&mut self, t_s: f64, value: f64) {
        match self.last {
            Some((t, _)) if t == t_s => {}
            other => self.previous = other,
        }
        self.last = Some((t_s, value));
    }
    fn predict(&self, t_s: f64) -> Option<f64> {
        let (t1, v1) = self.last?;
        let Some(k) = self.rate() else {
            return Some(v1);
        };
        Some(finite_or(v1 + k * (t_s - t1), v1))
    }
    fn last(&self) -> Option<(f64, f64)> {
        self.last
    }
}

/// `Kalman`: constant-acceleration Kalman filter ([`KalmanParams`]).
#[derive(Debug, Clone)]
pub struct ConstantAccelerationKalman {
    params: KalmanParams,
    /// Time of the state, s.
    t_s: f64,
    /// (value, rate, acceleration).
    x: [f64; 3],
    /// Covariance of `x`.
    p: [[f64; 3]; 3],
    last: Option<(f64, f64)>,
}

impl ConstantAccelerationKalman {
    /// A filter with no measurement yet.
    pub fn new(params: KalmanParams) -> Self {
        Self {
            params,
            t_s: 0.0,
            x: [0.0; 3],
            p: [[0.0; 3]; 3],
            last: None,
        }
    }

    /// The state (value, rate, acceleration) at the last measurement.
    pub fn state(&self) -> Option<[f64; 3]> {
        self.last.map(|_| self.x)
    }

    fn transition(dt: f64) -> [[f64; 3]; 3] {
        [[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]]
    }

    #[allow(clippy::needless_range_loop)] // 3×3 matrix products read best indexed
    fn propagate(&mut self, dt: f64) {
        let f = Self::transition(dt);
        let q = self.params.jerk_psd.abs();
        let (d2, d3) = (dt * dt, dt * dt * dt);
        let qm = [
            [d3 * d2 / 20.0, d2 * d2 / 8.0, d3 / 6.0],
            [d2 * d2 / 8.0, d3 / 3.0, d2 / 2.0],
            [d3 / 6.0, d2 / 2.0, dt],
        ];
        let mut x = [0.0; 3];
        for (i, xi) in x.iter_mut().enumerate() {
            *xi = (0..3).map(|j| f[i][j] * self.x[j]).sum();
        }
        let mut fp = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                fp[i][j] = (0..3).map(|k| f[i][k] * self.p[k][j]).sum();
            }
        }
        let mut p = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                p[i][j] = (0..3).map(|k| fp[i][k] * f[j][k]).sum::<f64>() + q * qm[i][j];
            }
        }
        self.x = x;
        self.p = p;
    }
}

impl ScalarPredictor for ConstantAccelerationKalman {
    #[allow(clippy::needless_range_loop)] // the covariance update reads best indexed
    fn update(&mut self, t_s: f64, value: f64) {
        let r = self.params.measurement_sigma.powi(2).max(1e-12);
        if self.last.is_none() {
            self.t_s = t_s;
            self.x = [value, 0.0, 0.0];
            self.p = [
                [r, 0.0, 0.0],
                [0.0, self.params.initial_rate_sigma.powi(2), 0.0],
                [0.0, 0.0, self.params.initial_acceleration_sigma.powi(2)],
            ];
            self.last = Some((t_s, value));
            return;
        }
        let saved = (self.t_s, self.x, self.p);
        self.propagate((t_s - self.t_s).max(0.0));
        self.t_s = self.t_s.max(t_s);
        let s = self.p[0][0] + r;
        let k = [self.p[0][0] / s, self.p[1][0] / s, self.p[2][0] / s];
        let innovation = value - self.x[0];
        let row0 = self.p[0];
        for i in 0..3 {
            self.x[i] += k[i] * innovation;
            for j in 0..3 {
                self.p[i][j] -= k[i] * row0[j];
            }
        }
        for i in 0..3 {
            for j in 0..i {
                let m = 0.5 * (self.p[i][j] + self.p[j][i]);
                self.p[i][j] = m;
                self.p[j][i] = m;
            }
        }
        let finite =
            self.x.iter().all(|v| v.is_finite()) && self.p.iter().flatten().all(|v| v.is_finite());
        if !finite {
            // Overflow on absurd inputs: restart from this measurement rather than carry NaN.
            (self.t_s, self.x, self.p) = saved;
            self.last = None;
            self.update(t_s, value);
            return;
        }
        self.last = Some((t_s, value));
    }

    fn predict(&self, t_s: f64) -> Option<f64> {
        let (_, v) = self.last?;
        let dt = t_s - self.t_s;
        let [p, r, a] = self.x;
        Some(finite_or(p + r * dt + 0.5 * a * dt * dt, v))
    }

    fn last(&self) -> Option<(f64, f64)> {
        self.last
    }
}

/// `Sinusoid`: least squares of a + b·sin ω(t − t_i) + c·cos ω(t − t_i) over the last
/// `window` measurements, ω minimising the residual on a log-spaced grid, then refined by
/// golden-section search between the best grid point's neighbours. A fit whose amplitude
/// exceeds ten times the window's range (an ill-conditioned, low-ω fit) is rejected; with
/// fewer than [`SinusoidParams::min_samples`] measurements, or no acceptable ω, it
/// predicts as `Linear`.
#[derive(Debug, Clone)]
pub struct SinusoidFit {
    params: SinusoidParams,
    samples: VecDeque<(f64, f64)>,
    fit: Option<SineModel>,
    linear: LinearExtrapolation,
}

/// A fitted a + b·sin ω(t − t_ref) + c·cos ω(t − t_ref).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SineModel {
    /// a, u.
    pub offset: f64,
    /// b, u.
    pub sin: f64,
    /// c, u.
    pub cos: f64,
    /// ω, rad/s.
    pub omega: f64,
    /// t_ref, s (the newest measurement's time).
    pub t_ref_s: f64,
}

impl SineModel {
    /// The model's value at `t_s`.
    pub fn at(&self, t_s: f64) -> f64 {
        let ph = self.omega * (t_s - self.t_ref_s);
        self.offset + self.sin * ph.sin() + self.cos * ph.cos()
    }
}

impl SinusoidFit {
    /// A fit with no measurement yet.
    pub fn new(params: SinusoidParams) -> Self {
        Self {
            params,
            samples: VecDeque::with_capacity(params.window.max(1)),
            fit: None,
            linear: LinearExtrapolation::default(),
        }
    }

    /// The current fit, if any.
    pub fn model(&self) -> Option<SineModel> {
        self.fit
    }

    /// Least squares at one ω: the model and its residual sum of squares.
    fn fit_at(&self, omega: f64, t_ref: f64, range: f64) -> Option<(SineModel, f64)> {
        let mut ata = [[0.0; 3]; 3];
        let mut atb = [0.0; 3];
        for &(t, v) in &self.samples {
            let ph = omega * (t - t_ref);
            let row = [1.0, ph.sin(), ph.cos()];
            for i in 0..3 {
                atb[i] += row[i] * v;
                for j in 0..3 {
                    ata[i][j] += row[i] * row[j];
                }
            }
        }
        let [a, b, c] = solve3(ata, atb)?;
        let model = SineModel {
            offset: a,
            sin: b,
            cos: c,
            omega,
            t_ref_s: t_ref,
        };
        if b.hypot(c) > 10.0 * range + 1e-9 {
            return None;
        }
        let rss = self
            .samples
            .iter()
            .map(|&(t, v)| (v - model.at(t)).powi(2))
            .sum::<f64>();
        rss.is_finite().then_some((model, rss))
    }

    fn refit(&mut self) {
        self.fit = None;
        let n = self.samples.len();
        let p = self.params;
        let (Some(&(t_ref, _)), true) = (self.samples.back(), n >= p.min_samples.max(5)) else {
            return;
        };
        let (lo, hi) = self
            .samples
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &(_, v)| {
                (lo.min(v), hi.max(v))
            });
        let range = hi - lo;
        let w_lo = std::f64::consts::TAU * p.min_freq_hz.abs().max(1e-6);
        let w_hi = std::f64::consts::TAU * p.max_freq_hz.abs().max(p.min_freq_hz.abs() * 1.01);
        let grid = p.grid.max(3);
        let omega_at = |i: usize| w_lo * (w_hi / w_lo).powf(i as f64 / (grid - 1) as f64);
        let cost = |s: &Self, w: f64| s.fit_at(w, t_ref, range).map_or(f64::INFINITY, |f| f.1);
        let mut best: Option<(usize, f64)> = None;
        for i in 0..grid {
            let c = cost(self, omega_at(i));
            if c.is_finite() && best.is_none_or(|(_, b)| c < b) {
                best = Some((i, c));
            }
        }
        let Some((i, _)) = best else {
            return;
        };
        // Golden-section search on [ω_{i−1}, ω_{i+1}].
        let (mut a, mut b) = (
            omega_at(i.saturating_sub(1)),
            omega_at((i + 1).min(grid - 1)),
        );
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
        let (mut f1, mut f2) = (cost(self, x1), cost(self, x2));
        for _ in 0..40 {
            if f1 < f2 {
                b = x2;
                (x2, f2) = (x1, f1);
                x1 = b - g * (b - a);
                f1 = cost(self, x1);
            } else {
                a = x1;
                (x1, f1) = (x2, f2);
                x2 = a + g * (b - a);
                f2 = cost(self, x2);
            }
        }
        let candidates = [omega_at(i), x1, x2];
        self.fit = candidates
            .iter()
            .filter_map(|&w| self.fit_at(w, t_ref, range))
            .min_by(|p, q| p.1.total_cmp(&q.1))
            .map(|f| f.0);
    }
}

impl ScalarPredictor for SinusoidFit {
    fn update(&mut self, t_s: f64, value: f64) {
        self.linear.update(t_s, value);
        if self.samples.back().is_some_and(|&(t, _)| t == t_s) {
            self.samples.pop_back();
        }
        self.samples.push_back((t_s, value));
        while self.samples.len() > self.params.window.max(1) {
            self.samples.pop_front();
        }
        self.refit();
    }
    fn predict(&self, t_s: f64) -> Option<f64> {
        let (_, v) = self.last()?;
        match self.fit {
            Some(m) => Some(finite_or(m.at(t_s), v)),
            None => self.linear.predict(t_s),
        }
    }
    fn last(&self) -> Option<(f64, f64)> {
        self.samples.back().copied()
    }
}

/// Gaussian elimination with partial pivoting; `None` when (nearly) singular.
#[allow(clippy::needless_range_loop)]
fn solve3(mut a: [[f64; 3]; 3], mut b: [f64; 3]) -> Option<[f64; 3]> {
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    for col in 0..3 {
        let piv = (col..3).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() <= 1e-12 * scale {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..3 {
            let f = a[row][col] / a[col][col];
            for k in col..3 {
                a[row][k] -= f * a[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 3];
    for row in (0..3).rev() {
        let s: f64 = (row + 1..3).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

fn finite_or(v: f64, fallback: f64) -> f64 {
    if v.is_finite() { v } else { fallback }
}

/// The wrap of an angle difference into (−180°, 180°].
fn wrap_deg(d: f64) -> f64 {
    let w = (d + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 { 180.0 } else { w }
}

#[derive(Debug, Clone)]
enum Scalar {
    Off(Hold),
    Linear(LinearExtrapolation),
    Kalman(ConstantAccelerationKalman),
    Sinusoid(Box<SinusoidFit>),
}

impl Scalar {
    fn new(kind: PredictorKind) -> Self {
        match kind {
            PredictorKind::Off => Self::Off(Hold::default()),
            PredictorKind::Linear => Self::Linear(LinearExtrapolation::default()),
            PredictorKind::Kalman(p) => Self::Kalman(ConstantAccelerationKalman::new(p)),
            PredictorKind::Sinusoid(p) => Self::Sinusoid(Box::new(SinusoidFit::new(p))),
        }
    }

    fn inner(&self) -> &dyn ScalarPredictor {
        match self {
            Self::Off(p) => p,
            Self::Linear(p) => p,
            Self::Kalman(p) => p,
            Self::Sinusoid(p) => p.as_ref(),
        }
    }

    fn inner_mut(&mut self) -> &mut dyn ScalarPredictor {
        match self {
            Self::Off(p) => p,
            Self::Linear(p) => p,
            Self::Kalman(p) => p,
            Self::Sinusoid(p) => p.as_mut(),
        }
    }
}

/// What [`PosePredictor::update`] did with a measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdateOutcome {
    /// Taken in.
    Accepted,
    /// Older than the newest measurement: ignored.
    Stale,
    /// A time or component was NaN or infinite: ignored.
    NonFinite,
}

/// Predicts the target's six pose components, one [`ScalarPredictor`] each.
#[derive(Debug, Clone)]
pub struct PosePredictor {
    kind: PredictorKind,
    components: [Scalar; COMPONENTS],
    /// Newest measurement: frame time and pose as measured.
    latest: Option<(f64, GearPose)>,
    /// Unwrapped roll, pitch, yaw of the newest measurement, degrees.
    unwrapped_deg: [f64; 3],
}

impl PosePredictor {
    /// A predictor with no measurement yet.
    pub fn new(kind: PredictorKind) -> Self {
        Self {
            kind,
            components: std::array::from_fn(|_| Scalar::new(kind)),
            latest: None,
            unwrapped_deg: [0.0; 3],
        }
    }

    /// The predictor's kind.
    pub fn kind(&self) -> PredictorKind {
        self.kind
    }

    /// Forgets every measurement.
    pub fn reset(&mut self) {
        *self = Self::new(self.kind);
    }

    /// The newest measurement: the time its frame was taken (s) and the pose.
    pub fn latest(&self) -> Option<(f64, GearPose)> {
        self.latest
    }

    /// Adds the pose solved from a frame taken at `taken_at_s` (not when the solution
    /// became available). A time equal to the newest replaces it; an older one is stale.
    pub fn update(&mut self, taken_at_s: f64, pose: &GearPose) -> UpdateOutcome {
        if !taken_at_s.is_finite() || !pose.is_finite() {
            return UpdateOutcome::NonFinite;
        }
        if self.latest.is_some_and(|(t, _)| taken_at_s < t) {
            return UpdateOutcome::Stale;
        }
        let raw = [pose.roll_deg, pose.pitch_deg, pose.yaw_deg];
        let angles = match self.latest {
            None => raw,
            Some((_, prev)) => {
                let prev_raw = [prev.roll_deg, prev.pitch_deg, prev.yaw_deg];
                std::array::from_fn(|i| self.unwrapped_deg[i] + wrap_deg(raw[i] - prev_raw[i]))
            }
        };
        let p = pose.position_mm;
        let values = [p.x, p.y, p.z, angles[0], angles[1], angles[2]];
        for (c, v) in self.components.iter_mut().zip(values) {
            c.inner_mut().update(taken_at_s, v);
        }
        self.unwrapped_deg = angles;
        self.latest = Some((taken_at_s, *pose));
        UpdateOutcome::Accepted
    }

    /// The predicted pose at `t_s`; `None` before the first measurement. A non-finite
    /// `t_s`, or a component that would not be finite, gives the newest measurement.
    pub fn predict(&self, t_s: f64) -> Option<GearPose> {
        let (_, last) = self.latest?;
        if !t_s.is_finite() {
            return Some(last);
        }
        let v: [f64; COMPONENTS] = std::array::from_fn(|i| {
            let c = self.components[i].inner();
            let fallback = c.last().map_or(0.0, |(_, v)| v);
            c.predict(t_s).map_or(fallback, |p| finite_or(p, fallback))
        });
        Some(GearPose {
            position_mm: glam::DVec3::new(v[0], v[1], v[2]),
            roll_deg: wrap_deg(v[3]),
            pitch_deg: wrap_deg(v[4]),
            yaw_deg: wrap_deg(v[5]),
        })
    }

    /// The predicted Z1 of O2 at `t_s`, mm.
    pub fn predict_z(&self, t_s: f64) -> Option<f64> {
        self.predict(t_s).map(|p| p.position_mm.z)
    }
}

/// Eq. 8's verdict for the next step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTiming {
    /// Δt_{i+1}: time to move to the predicted value, s (at most T_s).
    pub dt_s: f64,
    /// Δt_{i+1} < T_s: the catch happens at the next step, at `dt_s`.
    pub catch_next: bool,
}

/// Eq. 7-8: with S_z = `gap_mm` (the predicted target Z for the chaser, zp_{t,i+1} plus
/// H_T for O3, minus the chaser's Z z_{c,i}) and v_z = `chaser_velocity_mm_s`,
/// Δt_{i+1} = S_z / v_z; Δt_{i+1} ≥ T_s is capped at T_s (keep chasing), Δt_{i+1} < T_s
/// means the catch happens at the next step. A chaser at rest or moving away
/// (S_z·v_z ≤ 0 with S_z ≠ 0), or non-finite input, keeps chasing with Δt = T_s;
/// S_z = 0 catches at once (Δt = 0). A non-positive or non-finite T_s gives Δt = 0 and no
/// catch.
pub fn step_timing(gap_mm: f64, chaser_velocity_mm_s: f64, sample_period_s: f64) -> StepTiming {
    let t_s = if sample_period_s.is_finite() && sample_period_s > 0.0 {
        sample_period_s
    } else {
        return StepTiming {
            dt_s: 0.0,
            catch_next: false,
        };
    };
    let keep = StepTiming {
        dt_s: t_s,
        catch_next: false,
    };
    if !(gap_mm.is_finite() && chaser_velocity_mm_s.is_finite()) {
        return keep;
    }
    if gap_mm == 0.0 {
        return StepTiming {
            dt_s: 0.0,
            catch_next: true,
        };
    }
    let dt = gap_mm / chaser_velocity_mm_s;
    if !(dt.is_finite() && dt > 0.0) || dt >= t_s {
        return keep;
    }
    StepTiming {
        dt_s: dt,
        catch_next: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;
    use proptest::prelude::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;

    const TS: f64 = 0.26;
    const LATENCY: f64 = 0.26;

    fn z_true(t: f64) -> f64 {
        -111.2 - 19.0 * (std::f64::consts::TAU * 0.15 * t).sin()
    }

    fn pose_z(z: f64) -> GearPose {
        GearPose {
            position_mm: DVec3::new(400.0, 0.0, z),
            ..GearPose::default()
        }
    }

    /// Max |error| at each prediction's use time t_k + latency + T_s, over 20 s of use
    /// times, skipping predictions used before `warmup_s`.
    fn max_error(kind: PredictorKind, noise_mm: f64, warmup_s: f64) -> f64 {
        let mut pred = PosePredictor::new(kind);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut worst = 0.0f64;
        for k in 0.. {
            let t_k = k as f64 * TS;
            let use_t = t_k + LATENCY + TS;
            if use_t > 20.0 {
                break;
            }
            let z = z_true(t_k) + noise_mm * rng.sample::<f64, _>(StandardNormal);
            assert_eq!(pred.update(t_k, &pose_z(z)), UpdateOutcome::Accepted);
            // Predictions are computed when the pose is available, at t_k + latency.
            let p = pred.predict_z(use_t).unwrap();
            if use_t >= warmup_s {
                worst = worst.max((p - z_true(use_t)).abs());
            }
        }
        worst
    }

    #[test]
    fn prediction_errors_on_the_paper_sinusoid() {
        let kal = PredictorKind::Kalman(KalmanParams::default());
        let sine = PredictorKind::Sinusoid(SinusoidParams::default());
        let off = max_error(PredictorKind::Off, 0.0, 2.0);
        let lin = max_error(PredictorKind::Linear, 0.0, 2.0);
        let k = max_error(kal, 0.0, 2.0);
        let s_early = max_error(sine, 0.0, 2.0);
        let s = max_error(sine, 0.0, 8.0);
        let (lin_n, k_n, s_n) = (
            max_error(PredictorKind::Linear, 0.3, 8.0),
            max_error(kal, 0.3, 8.0),
            max_error(sine, 0.3, 8.0),
        );
        eprintln!("clean: off {off:.3} linear {lin:.3} kalman {k:.3} sine {s_early:.3} / {s:.2e}");
        eprintln!("noisy 0.3 mm: linear {lin_n:.3} kalman {k_n:.3} sine {s_n:.3}");
        assert!((9.0..9.5).contains(&off), "off {off}");
        assert!(lin < 3.5, "linear {lin} (paper: ≤ 4 mm)");
        assert!(k < 2.1 && k < lin, "kalman {k}");
        assert!(s_early < 3.5, "sinusoid before its window fills {s_early}");
        assert!(s < 1e-6, "sinusoid {s}");
        assert!(lin_n < 5.0 && k_n < 4.5 && s_n < 0.5, "{lin_n} {k_n} {s_n}");
        assert!(k_n < lin_n && s_n < k_n, "{lin_n} {k_n} {s_n}");
    }

    #[test]
    fn linear_is_eq_5_and_6() {
        let mut p = LinearExtrapolation::default();
        assert_eq!(p.predict(1.0), None);
        p.update(0.0, -111.2);
        assert_eq!(p.predict(5.0), Some(-111.2));
        p.update(TS, -113.0);
        let k = (-113.0 - -111.2) / TS;
        assert!((p.rate().unwrap() - k).abs() < 1e-12);
        // zp_{i+1} = z_i + k_i·Δt_i with Δt_i = T_s initially.
        assert!((p.predict(TS + TS).unwrap() - (-113.0 + k * TS)).abs() < 1e-12);
        // A repeated timestamp replaces the newest value and keeps the older one.
        p.update(TS, -114.0);
        assert!((p.rate().unwrap() - (-114.0 - -111.2) / TS).abs() < 1e-12);
    }

    #[test]
    fn step_rule_is_eq_7_and_8() {
        // Chaser below the target (larger Z1) moving up (negative v).
        let far = step_timing(-50.0, -20.0, TS);
        assert_eq!(
            far,
            StepTiming {
                dt_s: TS,
                catch_next: false
            }
        );
        let near = step_timing(-2.0, -20.0, TS);
        assert!(near.catch_next && (near.dt_s - 0.1).abs() < 1e-12);
        // At rest, or moving away: keep chasing.
        assert!(!step_timing(-2.0, 0.0, TS).catch_next);
        assert!(!step_timing(-2.0, 20.0, TS).catch_next);
        assert!(step_timing(0.0, 0.0, TS).catch_next);
        assert!(!step_timing(f64::NAN, 1.0, TS).catch_next);
        // The paper's Fig. 17: at 5 mm/s the same 2 mm gap is not caught in one step.
        assert!(!step_timing(-2.0, -5.0, TS).catch_next);
    }

    #[test]
    fn single_and_repeated_measurements_return_the_last() {
        for kind in [
            PredictorKind::Off,
            PredictorKind::Linear,
            PredictorKind::Kalman(KalmanParams::default()),
            PredictorKind::Sinusoid(SinusoidParams::default()),
        ] {
            let mut p = PosePredictor::new(kind);
            assert_eq!(p.predict(1.0), None);
            let pose = GearPose {
                position_mm: DVec3::new(400.0, 3.0, -111.2),
                roll_deg: 1.0,
                pitch_deg: -2.0,
                yaw_deg: 179.0,
            };
            p.update(1.0, &pose);
            let q = p.predict(2.0).unwrap();
            assert!(
                q.error_to(&pose).0 < 1e-9 && q.error_to(&pose).1 < 1e-9,
                "{kind:?} {q:?}"
            );
            for _ in 0..10 {
                p.update(1.0, &pose);
            }
            let q = p.predict(3.0).unwrap();
            assert!(
                q.error_to(&pose).0 < 1e-6 && q.error_to(&pose).1 < 1e-6,
                "{kind:?} {q:?}"
            );
            assert_eq!(p.update(0.5, &pose), UpdateOutcome::Stale);
            assert_eq!(p.update(f64::NAN, &pose), UpdateOutcome::NonFinite);
            assert_eq!(p.predict(f64::INFINITY).unwrap(), pose);
        }
    }

    #[test]
    fn yaw_crossing_180_is_no_jump() {
        let mut p = PosePredictor::new(PredictorKind::Linear);
        let at = |yaw| GearPose {
            yaw_deg: yaw,
            ..GearPose::default()
        };
        p.update(0.0, &at(178.0));
        p.update(1.0, &at(-179.0));
        // +3°/s: at t = 2 the yaw is −176°.
        let q = p.predict(2.0).unwrap();
        assert!((q.yaw_deg - -176.0).abs() < 1e-9, "{q:?}");
    }

    #[test]
    fn kalman_tracks_a_line_exactly_and_all_six_components() {
        let mut p = PosePredictor::new(PredictorKind::Kalman(KalmanParams::default()));
        let at = |t: f64| GearPose {
            position_mm: DVec3::new(400.0 + 2.0 * t, -t, -111.2 + 3.0 * t),
            roll_deg: 0.5 * t,
            pitch_deg: -0.25 * t,
            yaw_deg: 0.1 * t,
        };
        for k in 0..60 {
            let t = k as f64 * TS;
            p.update(t, &at(t));
        }
        let t = 59.0 * TS + 0.52;
        let (dp, da) = p.predict(t).unwrap().error_to(&at(t));
        assert!(dp < 1e-3 && da < 1e-3, "{dp} {da}");
    }

    #[test]
    fn sinusoid_fit_recovers_the_frequency() {
        let mut s = SinusoidFit::new(SinusoidParams::default());
        for k in 0..30 {
            let t = k as f64 * TS;
            s.update(t, z_true(t));
        }
        let m = s.model().unwrap();
        assert!(
            (m.omega - std::f64::consts::TAU * 0.15).abs() < 1e-6,
            "{m:?}"
        );
    }

    fn kinds() -> impl Strategy<Value = PredictorKind> {
        prop_oneof![
            Just(PredictorKind::Off),
            Just(PredictorKind::Linear),
            Just(PredictorKind::Kalman(KalmanParams::default())),
            Just(PredictorKind::Sinusoid(SinusoidParams::default())),
        ]
    }

    proptest! {
        #[test]
        fn predictions_are_finite(
            kind in kinds(),
            samples in prop::collection::vec(
                (0.0f64..1.0, -1e6f64..1e6, -1e3f64..1e3, -720.0f64..720.0), 1..40),
            horizon in -10.0f64..1e3,
            repeat in any::<bool>(),
        ) {
            let mut p = PosePredictor::new(kind);
            let mut t = 0.0;
            for (dt, pos, small, ang) in samples {
                if !repeat { t += dt; }
                let pose = GearPose {
                    position_mm: DVec3::new(pos, small, -pos),
                    roll_deg: ang,
                    pitch_deg: -ang,
                    yaw_deg: small,
                };
                p.update(t, &pose);
                let q = p.predict(t + horizon).unwrap();
                prop_assert!(q.is_finite(), "{q:?}");
            }
        }

        #[test]
        fn step_timing_is_bounded(gap in -1e6f64..1e6, v in -1e3f64..1e3, ts in 0.01f64..1.0) {
            let s = step_timing(gap, v, ts);
            prop_assert!(s.dt_s.is_finite() && s.dt_s >= 0.0 && s.dt_s <= ts);
            prop_assert_eq!(s.catch_next, s.dt_s < ts);
        }
    }
}
