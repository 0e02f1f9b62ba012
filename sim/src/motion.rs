//! The target's motion (paper IV-B, V-A, V-B): per axis a sum of sinusoids around the rest
//! pose, plus an optional seeded random low-frequency perturbation for Monte Carlo runs
//! (paper I: "external perturbation ... would cause low frequency oscillations").
//!
//! The paper's Z motion, z_t = −111.2 − 19.0 sin(2π·0.15 t) mm, is the rest Z of −111.2 mm
//! with one sinusoid of amplitude 19 mm, 0.15 Hz and phase 180°.

use controller::gear::GearPose;
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::scene::{SceneIssue, check_finite, check_non_negative, check_positive};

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
}

/// Frequencies above this are not the low-frequency motion the paper studies, and the
/// platforms' 14 ms settling could not follow them.
pub const MAX_FREQUENCY_HZ: f64 = 5.0;

fn check_sine(p: &str, f: f64, phase: f64) -> Result<(), SceneIssue> {
    check_positive(&format!("{p}.frequency_hz"), f)?;
    if f > MAX_FREQUENCY_HZ {
        return Err(SceneIssue::new(
            format!("{p}.frequency_hz"),
            format!(
                "{f} Hz is above {MAX_FREQUENCY_HZ} Hz, beyond the testbed's low-frequency motion"
            ),
        ));
    }
    check_finite(&format!("{p}.phase_deg"), phase)
}

impl TargetMotion {
    /// Checks every sinusoid and the perturbation; errors name the field's path.
    pub fn validate(&self, prefix: &str) -> Result<(), SceneIssue> {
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
        Ok(())
    }

    /// The motion with its perturbation drawn from `seed` (stream 1 of ChaCha8): a plain
    /// list of sinusoids per axis, cheap to evaluate at any time.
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
        RealizedMotion { axes }
    }

    /// The largest excursion on each axis (x, y, z mm; roll, pitch, yaw deg): the sum of
    /// the amplitudes, perturbation included.
    pub fn max_excursion(&self) -> [f64; 6] {
        let pm = |l: &[SineMm]| l.iter().map(|s| s.amplitude_mm).sum::<f64>();
        let pd = |l: &[SineDeg]| l.iter().map(|s| s.amplitude_deg).sum::<f64>();
        let (a, d) = self
            .perturbation
            .map_or((0.0, 0.0), |p| (p.amplitude_mm, p.amplitude_deg));
        [
            pm(&self.x) + a,
            pm(&self.y) + a,
            pm(&self.z) + a,
            pd(&self.roll) + d,
            pd(&self.pitch) + d,
            pd(&self.yaw) + d,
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
