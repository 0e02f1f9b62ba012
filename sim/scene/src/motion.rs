//! The target's motion (paper IV-B, V-A, V-B): per axis a sum of sinusoids around the rest
//! pose, plus an optional seeded random low-frequency perturbation for Monte Carlo runs
//! (paper I: "external perturbation ... would cause low frequency oscillations"), plus an
//! optional seeded turbulence-like relative motion ([`Turbulence`]: Dryden-spectrum
//! filtered noise per axis) that no sum-of-sinusoids predictor can fit.
//!
//! The paper's Z motion, z_t = −111.2 − 19.0 sin(2π·0.15 t) mm, is the rest Z of −111.2 mm
//! with one sinusoid of amplitude 19 mm, 0.15 Hz and phase 180°.

use controller::gear::GearPose;
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::issue::{SceneIssue, check_finite, check_non_negative, check_positive};

/// One sinusoid of a position axis: amplitude·sin(2π f t + phase), mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SineMm {
    /// Amplitude, mm (non-negative; use the phase for the sign).
    pub amplitude_mm: f64,
    /// Frequency, Hz.
    pub frequency_hz: f64,
    /// Phase, degrees.
    #[serde(default)]
    pub phase_deg: f64,
}

/// One sinusoid of an angle axis, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SineDeg {
    /// Amplitude, degrees (non-negative).
    pub amplitude_deg: f64,
    /// Frequency, Hz.
    pub frequency_hz: f64,
    /// Phase, degrees.
    #[serde(default)]
    pub phase_deg: f64,
}

/// A seeded random perturbation: on each of the six axes, `components` sinusoids with
/// frequencies uniform in [0.2, 1]·`max_frequency_hz`, random phases, and amplitudes that
/// add up to `amplitude_mm` (position axes) or `amplitude_deg` (angle axes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Perturbation {
    /// Largest excursion on each position axis, mm.
    pub amplitude_mm: f64,
    /// Largest excursion on each angle axis, degrees.
    pub amplitude_deg: f64,
    /// Highest frequency, Hz.
    pub max_frequency_hz: f64,
    /// Sinusoids per axis.
    pub components: u32,
}

/// A seeded turbulence-like relative motion: on each of the six axes an independent
/// stationary random process with the Dryden spectrum, the standard model of gust response
/// (MIL-F-8785C §3.7.2; MIL-HDBK-1797 §4.9), realized by the spectral-representation
/// method (Shinozuka & Deodatis 1991, "Simulation of stochastic processes by spectral
/// representation", Appl. Mech. Rev. 44(4)).
///
/// The one-sided PSD of every axis is the Dryden lateral/vertical form
/// Φ(ω) ∝ (1 + 3 (Tω)²) / (1 + (Tω)²)², T = `time_scale_s` (the Dryden L/V), over
/// ω ∈ [0, 2π·`max_frequency_hz`]. (Dryden's longitudinal axis has the first-order form
/// 1 / (1 + (Tω)²) and each axis its own L; one form and one T for all six axes keep the
/// section small.) The band is cut into `components` equal bands; band k gives one
/// sinusoid a_k sin(ω_k t + φ_k) with a_k² = 2 ∫_band Φ dω (the Dryden integral is closed
/// form), rescaled so that Σ a_k²/2 = σ² exactly: the realized process's mean square over
/// a long window is σ² on each axis. ω_k is uniform inside its band and φ_k uniform in
/// [0, 2π), both from the episode seed, so the sum is not periodic over any episode and
/// differs per seed; the a_k do not depend on the seed, so [`TargetMotion::max_excursion`]
/// bounds every realization.
///
/// Each axis then starts at its rest value: all its phases are turned by the one angle θ
/// that makes Σ a_k sin(φ_k + θ) = 0 (of the two such angles, one drawn at random). This is
/// the stationary process seen from an instant where it crosses zero, as the paper's
/// sinusoid starts at its rest value; `docksim check` needs the target at its rest pose at
/// t = 0 (the chaser's home is placed h_CT + H_C below it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Turbulence {
    /// RMS displacement along X1, Y1, Z1, mm.
    pub sigma_mm: [f64; 3],
    /// RMS roll φ2, pitch θ2, yaw ψ2, degrees.
    pub sigma_deg: [f64; 3],
    /// Correlation time T of the Dryden spectrum (its L/V), s.
    pub time_scale_s: f64,
    /// Spectral lines (sinusoids) per axis, 1..=[`MAX_TURBULENCE_COMPONENTS`].
    #[serde(default = "default_turbulence_components")]
    pub components: u32,
    /// Upper edge of the band, Hz (at most [`MAX_FREQUENCY_HZ`]).
    pub max_frequency_hz: f64,
    /// Natural frequency of the aircraft's response that turns the gusts into relative
    /// displacement, Hz: the Dryden spectrum is then shaped by a second-order low pass
    /// |H(ω)|² = 1 / ((1 − r²)² + (2ζr)²), r = ω/ω_n, ζ = [`RESPONSE_DAMPING`]. Dryden
    /// describes the gust velocity; an airframe holding station responds to it over its
    /// own bandwidth, so its displacement is smooth above it. `None`: the Dryden form
    /// itself as the displacement spectrum (rougher).
    #[serde(default)]
    pub response_hz: Option<f64>,
}

/// Damping ratio of [`Turbulence::response_hz`]'s second-order response (a well-damped
/// station-keeping loop).
pub const RESPONSE_DAMPING: f64 = 0.7;

/// Most spectral lines per axis of a [`Turbulence`].
pub const MAX_TURBULENCE_COMPONENTS: u32 = 256;

/// Largest RMS angle of a [`Turbulence`], degrees: 3 σ at 45° is not a docking attitude.
pub const MAX_TURBULENCE_SIGMA_DEG: f64 = 15.0;

fn default_turbulence_components() -> u32 {
    64
}

/// ∫₀ᵘ (1 + 3 v²) / (1 + v²)² dv = 2 atan u − u / (1 + u²): the Dryden spectrum's
/// cumulative power in the dimensionless frequency u = Tω (π at u → ∞).
fn dryden_cumulative(u: f64) -> f64 {
    2.0 * u.atan() - u / (1.0 + u * u)
}

impl Turbulence {
    /// The same turbulence with its sigmas times `amp` and its frequencies times `freq`
    /// (`time_scale_s` / `freq`, `max_frequency_hz` · `freq`): what the batch's
    /// `amplitude_scale` and `frequency_scale` do to the sinusoids.
    pub fn scaled(&self, amp: f64, freq: f64) -> Turbulence {
        Turbulence {
            sigma_mm: self.sigma_mm.map(|s| s * amp),
            sigma_deg: self.sigma_deg.map(|s| s * amp),
            time_scale_s: self.time_scale_s / freq,
            components: self.components,
            max_frequency_hz: self.max_frequency_hz * freq,
            response_hz: self.response_hz.map(|f| f * freq),
        }
    }

    /// The amplitudes of the spectral lines for σ = 1, lowest band first: Σ a_k²/2 = 1.
    /// They do not depend on the seed.
    pub fn unit_amplitudes(&self) -> Vec<f64> {
        let n = self.components.max(1) as usize;
        let u_max = std::f64::consts::TAU * self.max_frequency_hz * self.time_scale_s;
        let power: Vec<f64> = (0..n)
            .map(|k| {
                let lo = u_max * k as f64 / n as f64;
                let hi = u_max * (k + 1) as f64 / n as f64;
                match self.response_hz {
                    None => (dryden_cumulative(hi) - dryden_cumulative(lo)).max(0.0),
                    Some(f) => {
                        // Simpson's rule over the band (u = Tω).
                        let un = std::f64::consts::TAU * f * self.time_scale_s;
                        let g = |u: f64| {
                            let r = u / un;
                            let h2 = 1.0
                                / ((1.0 - r * r).powi(2) + (2.0 * RESPONSE_DAMPING * r).powi(2));
                            (1.0 + 3.0 * u * u) / (1.0 + u * u).powi(2) * h2
                        };
                        const M: usize = 16;
                        let h = (hi - lo) / M as f64;
                        let sum: f64 = (0..=M)
                            .map(|i| {
                                let w = if i == 0 || i == M {
                                    1.0
                                } else if i % 2 == 1 {
                                    4.0
                                } else {
                                    2.0
                                };
                                w * g(lo + h * i as f64)
                            })
                            .sum();
                        (sum * h / 3.0).max(0.0)
                    }
                }
            })
            .collect();
        let total: f64 = power.iter().sum();
        if total > 0.0 && total.is_finite() {
            power.iter().map(|p| (2.0 * p / total).sqrt()).collect()
        } else {
            vec![0.0; n]
        }
    }

    /// The hard bound of the excursion for σ = 1: Σ a_k.
    pub fn unit_bound(&self) -> f64 {
        self.unit_amplitudes().iter().sum()
    }

    fn validate(&self, p: &str) -> Result<(), SceneIssue> {
        for (i, s) in self.sigma_mm.iter().enumerate() {
            check_non_negative(&format!("{p}.sigma_mm[{i}]"), *s)?;
        }
        for (i, s) in self.sigma_deg.iter().enumerate() {
            let f = format!("{p}.sigma_deg[{i}]");
            check_non_negative(&f, *s)?;
            if *s > MAX_TURBULENCE_SIGMA_DEG {
                return Err(SceneIssue::new(
                    f,
                    format!(
                        "above {MAX_TURBULENCE_SIGMA_DEG}°: 3 σ would pass 45°, not a docking attitude"
                    ),
                ));
            }
        }
        check_positive(&format!("{p}.time_scale_s"), self.time_scale_s)?;
        if let Some(f) = self.response_hz {
            check_positive(&format!("{p}.response_hz"), f)?;
            if f > MAX_FREQUENCY_HZ {
                return Err(SceneIssue::new(
                    format!("{p}.response_hz"),
                    format!("above {MAX_FREQUENCY_HZ} Hz"),
                ));
            }
        }
        if self.components == 0 || self.components > MAX_TURBULENCE_COMPONENTS {
            return Err(SceneIssue::new(
                format!("{p}.components"),
                format!("must be within 1..={MAX_TURBULENCE_COMPONENTS}"),
            ));
        }
        check_positive(&format!("{p}.max_frequency_hz"), self.max_frequency_hz)?;
        if self.max_frequency_hz > MAX_FREQUENCY_HZ {
            return Err(SceneIssue::new(
                format!("{p}.max_frequency_hz"),
                format!("above {MAX_FREQUENCY_HZ} Hz"),
            ));
        }
        Ok(())
    }

    /// The six axes' sinusoids drawn from `rng` (x, y, z mm; roll, pitch, yaw deg).
    fn realize(&self, rng: &mut ChaCha8Rng) -> [Vec<Term>; 6] {
        let unit = self.unit_amplitudes();
        let n = unit.len();
        let d_omega = std::f64::consts::TAU * self.max_frequency_hz / n as f64;
        let sigma = [
            self.sigma_mm[0],
            self.sigma_mm[1],
            self.sigma_mm[2],
            self.sigma_deg[0],
            self.sigma_deg[1],
            self.sigma_deg[2],
        ];
        std::array::from_fn(|axis| {
            let mut terms: Vec<Term> = unit
                .iter()
                .enumerate()
                .map(|(k, a)| Term {
                    amplitude: sigma[axis] * a,
                    omega: d_omega * (k as f64 + rng.random_range(0.0..1.0)),
                    phase: rng.random_range(0.0..std::f64::consts::TAU),
                })
                .collect();
            // Σ a_k sin(φ_k + θ) = Im(e^{iθ} Σ a_k e^{iφ_k}) = |Z| sin(θ + arg Z): zero at
            // θ = −arg Z and θ = π − arg Z.
            let (zs, zc) = terms.iter().fold((0.0, 0.0), |(s, c), t| {
                (
                    s + t.amplitude * t.phase.sin(),
                    c + t.amplitude * t.phase.cos(),
                )
            });
            let flip = if rng.random_bool(0.5) {
                std::f64::consts::PI
            } else {
                0.0
            };
            let theta = flip - zs.atan2(zc);
            for t in &mut terms {
                t.phase += theta;
            }
            terms
        })
    }
}

/// The `target.motion` section.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TargetMotion {
    /// Along X1, mm.
    #[serde(default)]
    pub x: Vec<SineMm>,
    /// Along Y1, mm.
    #[serde(default)]
    pub y: Vec<SineMm>,
    /// Along Z1 (down), mm.
    #[serde(default)]
    pub z: Vec<SineMm>,
    /// Roll φ2, degrees.
    #[serde(default)]
    pub roll: Vec<SineDeg>,
    /// Pitch θ2, degrees.
    #[serde(default)]
    pub pitch: Vec<SineDeg>,
    /// Yaw ψ2, degrees.
    #[serde(default)]
    pub yaw: Vec<SineDeg>,
    /// Optional seeded perturbation on all six axes.
    #[serde(default)]
    pub perturbation: Option<Perturbation>,
    /// Optional seeded turbulence-like motion on all six axes.
    #[serde(default)]
    pub turbulence: Option<Turbulence>,
}

/// Most sinusoids on one axis of `target.motion`. The paper's motions use one or two per
/// axis; `check` evaluates every sinusoid at every 5 ms of the episode (up to 720 001
/// samples for an hour), so 64 on each of the six axes bound that at 2.8·10^8 sine
/// evaluations, about a second, where 10^6 sinusoids took `check` 97 s. A broadband
/// motion is the `turbulence` model's job (up to 256 spectral lines).
pub const MAX_SINES_PER_AXIS: usize = 64;

/// Frequencies above this are not the low-frequency motion the paper studies, and the
/// platforms' 14 ms settling could not follow them.
pub const MAX_FREQUENCY_HZ: f64 = 5.0;

fn check_sine(p: &str, f: f64, phase: f64) -> Result<(), SceneIssue> {
    check_positive(&format!("{p}.frequency_hz"), f)?;
    if f > MAX_FREQUENCY_HZ {
        return Err(SceneIssue::new(
            format!("{p}.frequency_hz"),
            format!(
                "{} Hz is above {MAX_FREQUENCY_HZ} Hz, beyond the testbed's low-frequency motion",
                crate::issue::num(f)
            ),
        ));
    }
    check_finite(&format!("{p}.phase_deg"), phase)
}

impl TargetMotion {
    /// Checks every sinusoid and the perturbation; errors name the field's path.
    pub fn validate(&self, prefix: &str) -> Result<(), SceneIssue> {
        for (axis, n) in [
            ("x", self.x.len()),
            ("y", self.y.len()),
            ("z", self.z.len()),
            ("roll", self.roll.len()),
            ("pitch", self.pitch.len()),
            ("yaw", self.yaw.len()),
        ] {
            if n > MAX_SINES_PER_AXIS {
                return Err(SceneIssue::new(
                    format!("{prefix}.{axis}"),
                    format!(
                        "has {n} sinusoids, more than the {MAX_SINES_PER_AXIS} an axis may have \
                         (for a broad spectrum use `turbulence`)"
                    ),
                ));
            }
        }
        for (axis, list) in [("x", &self.x), ("y", &self.y), ("z", &self.z)] {
            for (i, s) in list.iter().enumerate() {
                let p = format!("{prefix}.{axis}[{i}]");
                check_non_negative(&format!("{p}.amplitude_mm"), s.amplitude_mm)?;
                check_sine(&p, s.frequency_hz, s.phase_deg)?;
            }
        }
        for (axis, list) in [
            ("roll", &self.roll),
            ("pitch", &self.pitch),
            ("yaw", &self.yaw),
        ] {
            for (i, s) in list.iter().enumerate() {
                let p = format!("{prefix}.{axis}[{i}]");
                check_non_negative(&format!("{p}.amplitude_deg"), s.amplitude_deg)?;
                check_sine(&p, s.frequency_hz, s.phase_deg)?;
                if s.amplitude_deg > 45.0 {
                    return Err(SceneIssue::new(
                        format!("{p}.amplitude_deg"),
                        "above 45°: not a docking attitude",
                    ));
                }
            }
        }
        if let Some(pert) = &self.perturbation {
            let p = format!("{prefix}.perturbation");
            check_non_negative(&format!("{p}.amplitude_mm"), pert.amplitude_mm)?;
            check_non_negative(&format!("{p}.amplitude_deg"), pert.amplitude_deg)?;
            check_positive(&format!("{p}.max_frequency_hz"), pert.max_frequency_hz)?;
            if pert.max_frequency_hz > MAX_FREQUENCY_HZ {
                return Err(SceneIssue::new(
                    format!("{p}.max_frequency_hz"),
                    format!("above {MAX_FREQUENCY_HZ} Hz"),
                ));
            }
            if pert.components == 0 || pert.components > 64 {
                return Err(SceneIssue::new(
                    format!("{p}.components"),
                    "must be within 1..=64",
                ));
            }
        }
        if let Some(turb) = &self.turbulence {
            turb.validate(&format!("{prefix}.turbulence"))?;
        }
        Ok(())
    }

    /// The motion with its perturbation drawn from `seed` (stream 1 of ChaCha8) and its
    /// turbulence drawn from `seed` (stream 2): a plain list of sinusoids per axis, cheap to
    /// evaluate at any time.
    pub fn realize(&self, seed: u64) -> RealizedMotion {
        let term = |a: f64, f: f64, ph: f64| Term {
            amplitude: a,
            omega: std::f64::consts::TAU * f,
            phase: ph.to_radians(),
        };
        let mut axes: [Vec<Term>; 6] = Default::default();
        for (k, list) in [&self.x, &self.y, &self.z].into_iter().enumerate() {
            axes[k] = list
                .iter()
                .map(|s| term(s.amplitude_mm, s.frequency_hz, s.phase_deg))
                .collect();
        }
        for (k, list) in [&self.roll, &self.pitch, &self.yaw].into_iter().enumerate() {
            axes[3 + k] = list
                .iter()
                .map(|s| term(s.amplitude_deg, s.frequency_hz, s.phase_deg))
                .collect();
        }
        if let Some(p) = &self.perturbation {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(1);
            for (k, axis) in axes.iter_mut().enumerate() {
                let total = if k < 3 {
                    p.amplitude_mm
                } else {
                    p.amplitude_deg
                };
                let n = p.components.max(1) as usize;
                // Random weights summing to one: the excursion never exceeds `total`.
                let w: Vec<f64> = (0..n).map(|_| rng.random_range(0.2..1.0)).collect();
                let sum: f64 = w.iter().sum();
                for wi in w {
                    let f = rng.random_range(0.2..=1.0) * p.max_frequency_hz;
                    let ph = rng.random_range(0.0..360.0);
                    axis.push(term(total * wi / sum, f, ph));
                }
            }
        }
        if let Some(turb) = &self.turbulence {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(2);
            for (axis, terms) in axes.iter_mut().zip(turb.realize(&mut rng)) {
                axis.extend(terms);
            }
        }
        RealizedMotion { axes }
    }

    /// The largest excursion on each axis (x, y, z mm; roll, pitch, yaw deg): the sum of
    /// the amplitudes, perturbation and turbulence included, a hard bound for every seed
    /// (the turbulence's amplitudes do not depend on the seed). For the turbulence this is
    /// σ·Σ a_k, about 10.3 σ for 64 lines (it grows as √components; the Dryden shape barely
    /// changes it): the supremum over all time of almost every realization (Kronecker: the
    /// jittered frequencies are rationally independent), but far beyond the peaks of a
    /// 20 s episode (about 3 σ). `docksim check` does not rely on it: it samples the
    /// realized motion of the episode's seed.
    pub fn max_excursion(&self) -> [f64; 6] {
        let pm = |l: &[SineMm]| l.iter().map(|s| s.amplitude_mm).sum::<f64>();
        let pd = |l: &[SineDeg]| l.iter().map(|s| s.amplitude_deg).sum::<f64>();
        let (a, d) = self
            .perturbation
            .map_or((0.0, 0.0), |p| (p.amplitude_mm, p.amplitude_deg));
        let (tm, td) = self.turbulence.map_or(([0.0; 3], [0.0; 3]), |t| {
            let b = t.unit_bound();
            (t.sigma_mm.map(|s| s * b), t.sigma_deg.map(|s| s * b))
        });
        [
            pm(&self.x) + a + tm[0],
            pm(&self.y) + a + tm[1],
            pm(&self.z) + a + tm[2],
            pd(&self.roll) + d + td[0],
            pd(&self.pitch) + d + td[1],
            pd(&self.yaw) + d + td[2],
        ]
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Term {
    amplitude: f64,
    omega: f64,
    phase: f64,
}

/// A motion ready to evaluate: sinusoids per axis (x, y, z mm; roll, pitch, yaw deg).
#[derive(Debug, Clone, PartialEq)]
pub struct RealizedMotion {
    axes: [Vec<Term>; 6],
}

impl RealizedMotion {
    /// Offsets from the rest pose at time `t_s`: (x, y, z) mm and (roll, pitch, yaw) deg.
    pub fn offsets(&self, t_s: f64) -> [f64; 6] {
        std::array::from_fn(|k| {
            self.axes[k]
                .iter()
                .map(|s| s.amplitude * (s.omega * t_s + s.phase).sin())
                .sum()
        })
    }

    /// Rates of change of the offsets at `t_s`: mm/s and deg/s.
    pub fn rates(&self, t_s: f64) -> [f64; 6] {
        std::array::from_fn(|k| {
            self.axes[k]
                .iter()
                .map(|s| s.amplitude * s.omega * (s.omega * t_s + s.phase).cos())
                .sum()
        })
    }

    /// The gear's pose at `t_s` around `rest`.
    pub fn pose_at(&self, rest: &GearPose, t_s: f64) -> GearPose {
        let o = self.offsets(t_s);
        GearPose {
            position_mm: rest.position_mm + DVec3::new(o[0], o[1], o[2]),
            roll_deg: rest.roll_deg + o[3],
            pitch_deg: rest.pitch_deg + o[4],
            yaw_deg: rest.yaw_deg + o[5],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_z_motion() {
        let m = TargetMotion {
            z: vec![SineMm {
                amplitude_mm: 19.0,
                frequency_hz: 0.15,
                phase_deg: 180.0,
            }],
            ..TargetMotion::default()
        };
        let r = m.realize(0);
        let rest = GearPose {
            position_mm: DVec3::new(400.0, 0.0, -111.2),
            ..GearPose::default()
        };
        for t in [0.0, 0.7, 1.9, 3.3] {
            let want = -111.2 - 19.0 * (std::f64::consts::TAU * 0.15 * t).sin();
            assert!((r.pose_at(&rest, t).position_mm.z - want).abs() < 1e-9);
        }
    }

    #[test]
    fn perturbation_is_seeded_and_bounded() {
        let m = TargetMotion {
            perturbation: Some(Perturbation {
                amplitude_mm: 5.0,
                amplitude_deg: 2.0,
                max_frequency_hz: 0.3,
                components: 3,
            }),
            ..TargetMotion::default()
        };
        assert_eq!(m.realize(7), m.realize(7));
        assert_ne!(m.realize(7), m.realize(8));
        let r = m.realize(7);
        for i in 0..2000 {
            let o = r.offsets(i as f64 * 0.01);
            assert!(o[..3].iter().all(|v| v.abs() <= 5.0 + 1e-9));
            assert!(o[3..].iter().all(|v| v.abs() <= 2.0 + 1e-9));
        }
    }

    fn turbulence() -> Turbulence {
        Turbulence {
            sigma_mm: [4.0, 4.0, 8.0],
            sigma_deg: [1.0, 1.0, 1.5],
            time_scale_s: 2.0,
            components: 64,
            max_frequency_hz: 0.5,
            response_hz: None,
        }
    }

    #[test]
    fn a_response_keeps_sigma_and_smooths_the_motion() {
        let rough = turbulence();
        let smooth = Turbulence {
            response_hz: Some(0.15),
            ..turbulence()
        };
        let a = smooth.unit_amplitudes();
        let total: f64 = a.iter().map(|x| x * x / 2.0).sum();
        assert!((total - 1.0).abs() < 1e-9, "{total}");
        // Variance above 0.3 Hz (the top 40 % of the 0.5 Hz band): far less once shaped.
        let above = |t: &Turbulence| -> f64 {
            let a = t.unit_amplitudes();
            let n = a.len();
            a.iter().skip(n * 3 / 5).map(|x| x * x / 2.0).sum()
        };
        assert!(
            above(&smooth) < above(&rough) / 10.0,
            "{} {}",
            above(&smooth),
            above(&rough)
        );
        let mut bad = smooth;
        bad.response_hz = Some(-1.0);
        let m = TargetMotion {
            turbulence: Some(bad),
            ..TargetMotion::default()
        };
        let e = m.validate("target.motion").unwrap_err().to_string();
        assert!(e.contains("target.motion.turbulence.response_hz"), "{e}");
    }

    fn turbulent() -> TargetMotion {
        TargetMotion {
            turbulence: Some(turbulence()),
            ..TargetMotion::default()
        }
    }

    #[test]
    fn turbulence_is_seeded() {
        let m = turbulent();
        assert_eq!(m.realize(7), m.realize(7));
        assert_ne!(m.realize(7), m.realize(8));
        let (a, b) = (m.realize(7), m.realize(8));
        assert!((a.offsets(5.0)[2] - b.offsets(5.0)[2]).abs() > 1e-6);
        // Its own stream: adding a perturbation leaves the turbulence's lines as they were.
        let mut p = m.clone();
        p.perturbation = Some(Perturbation {
            amplitude_mm: 1.0,
            amplitude_deg: 0.5,
            max_frequency_hz: 0.3,
            components: 2,
        });
        let q = p.realize(7);
        for k in 0..6 {
            assert_eq!(q.axes[k][2..], a.axes[k][..]);
        }
    }

    #[test]
    fn turbulence_starts_at_rest() {
        let m = turbulent();
        for seed in 0..50 {
            let o = m.realize(seed).offsets(0.0);
            assert!(o.iter().all(|v| v.abs() < 1e-9), "seed {seed}: {o:?}");
        }
    }

    #[test]
    fn turbulence_rms_is_sigma() {
        let t = turbulence();
        let unit = t.unit_amplitudes();
        let var: f64 = unit.iter().map(|a| a * a / 2.0).sum();
        assert!((var - 1.0).abs() < 1e-12, "{var}");
        let want = [
            t.sigma_mm[0],
            t.sigma_mm[1],
            t.sigma_mm[2],
            t.sigma_deg[0],
            t.sigma_deg[1],
            t.sigma_deg[2],
        ];
        for seed in [1, 2, 3] {
            let r = turbulent().realize(seed);
            // 2000 s at 20 Hz.
            let n = 40_000;
            let mut sum_sq = [0.0; 6];
            for i in 0..n {
                let o = r.offsets(i as f64 / 20.0);
                for k in 0..6 {
                    sum_sq[k] += o[k] * o[k];
                }
            }
            for k in 0..6 {
                let rms = (sum_sq[k] / n as f64).sqrt();
                assert!(
                    (rms / want[k] - 1.0).abs() < 0.05,
                    "seed {seed} axis {k}: RMS {rms}, sigma {}",
                    want[k]
                );
            }
        }
    }

    #[test]
    fn turbulence_spectrum_is_dryden() {
        // Most of the variance sits below 1/(2π T): the Dryden form's corner.
        let t = turbulence();
        let unit = t.unit_amplitudes();
        let corner = 1.0 / (std::f64::consts::TAU * t.time_scale_s);
        let band = t.max_frequency_hz / unit.len() as f64;
        let below: f64 = unit
            .iter()
            .enumerate()
            .filter(|(k, _)| (*k as f64 + 1.0) * band <= corner)
            .map(|(_, a)| a * a / 2.0)
            .sum();
        let want = dryden_cumulative(1.0) / dryden_cumulative(std::f64::consts::TAU);
        assert!(
            below > 0.3 && (below - want).abs() < 0.05,
            "{below} vs {want}"
        );
        assert!((dryden_cumulative(1e9) - std::f64::consts::PI).abs() < 1e-6);
    }

    #[test]
    fn turbulence_rates_are_the_derivative() {
        let r = turbulent().realize(11);
        let h = 1e-4;
        for t in [0.0, 0.37, 3.1, 9.9, 17.25] {
            let (a, b) = (r.offsets(t + h), r.offsets(t - h));
            let rate = r.rates(t);
            for k in 0..6 {
                let fd = (a[k] - b[k]) / (2.0 * h);
                assert!(
                    (fd - rate[k]).abs() < 1e-5,
                    "t {t} axis {k}: {fd} vs {}",
                    rate[k]
                );
            }
        }
    }

    #[test]
    fn turbulence_stays_inside_max_excursion() {
        let m = turbulent();
        let bound = m.max_excursion();
        assert!(bound[2] > 8.0 && bound.iter().all(|b| b.is_finite()));
        for seed in [1, 5, 9] {
            let r = m.realize(seed);
            for i in 0..40_000 {
                let o = r.offsets(i as f64 * 0.05);
                for k in 0..6 {
                    assert!(o[k].abs() <= bound[k] + 1e-9, "seed {seed} axis {k}");
                }
            }
        }
    }

    #[test]
    fn turbulence_scaled() {
        let t = turbulence().scaled(1.2, 0.9);
        assert!((t.sigma_mm[2] - 9.6).abs() < 1e-12);
        assert!((t.sigma_deg[2] - 1.8).abs() < 1e-12);
        assert!((t.time_scale_s - 2.0 / 0.9).abs() < 1e-12);
        assert!((t.max_frequency_hz - 0.45).abs() < 1e-12);
        assert_eq!(t.components, 64);
    }

    #[test]
    fn turbulence_validation_names_the_field() {
        let bad = |edit: fn(&mut Turbulence), field: &str| {
            let mut t = turbulence();
            edit(&mut t);
            let m = TargetMotion {
                turbulence: Some(t),
                ..TargetMotion::default()
            };
            let e = m.validate("target.motion").unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        };
        bad(
            |t| t.sigma_mm[2] = -1.0,
            "target.motion.turbulence.sigma_mm[2]",
        );
        bad(
            |t| t.sigma_mm[0] = f64::NAN,
            "target.motion.turbulence.sigma_mm[0]",
        );
        bad(
            |t| t.sigma_deg[1] = 20.0,
            "target.motion.turbulence.sigma_deg[1]",
        );
        bad(
            |t| t.time_scale_s = 0.0,
            "target.motion.turbulence.time_scale_s",
        );
        bad(|t| t.components = 0, "target.motion.turbulence.components");
        bad(
            |t| t.components = 257,
            "target.motion.turbulence.components",
        );
        bad(
            |t| t.max_frequency_hz = 6.0,
            "target.motion.turbulence.max_frequency_hz",
        );
        bad(
            |t| t.max_frequency_hz = -0.1,
            "target.motion.turbulence.max_frequency_hz",
        );
        assert!(turbulent().validate("target.motion").is_ok());
    }

    #[test]
    fn turbulence_reads_from_json() {
        let m: TargetMotion = serde_json::from_str(
            r#"{"turbulence": {"sigma_mm": [4, 4, 8], "sigma_deg": [1, 1, 1.5],
                "time_scale_s": 2.0, "max_frequency_hz": 0.5}}"#,
        )
        .expect("JSON");
        assert_eq!(m.turbulence, Some(turbulence()));
        let e = serde_json::from_str::<TargetMotion>(
            r#"{"turbulence": {"sigma_mm": [4, 4, 8], "sigma_deg": [1, 1, 1.5],
                "time_scale_s": 2.0, "max_frequency_hz": 0.5, "gusts": 1}}"#,
        );
        assert!(e.is_err());
    }

    #[test]
    fn validation_names_the_field() {
        let m = TargetMotion {
            roll: vec![SineDeg {
                amplitude_deg: 3.0,
                frequency_hz: -1.0,
                phase_deg: 0.0,
            }],
            ..TargetMotion::default()
        };
        let e = m.validate("target.motion").unwrap_err().to_string();
        assert!(e.contains("target.motion.roll[0].frequency_hz"), "{e}");
    }
}
