//! The distributions a scene declares for Monte Carlo batches (the scene's optional
//! `randomize` section) and their validation. Drawing and applying them is `batch`'s.

use serde::{Deserialize, Serialize};

/// One scalar distribution: `{"fixed": v}`, `{"uniform": [lo, hi]}` or
/// `{"normal": {"mean": m, "sd": s}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Dist {
    /// Always this value.
    Fixed(f64),
    /// Uniform on [lo, hi].
    Uniform([f64; 2]),
    /// Gaussian.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (≥ 0).
        sd: f64,
    },
}

/// Why a [`Dist`]'s parameters are refused ([`Dist::validate`]); the message is the
/// reason, without the field (the caller names it).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DistError {
    /// A fixed value that is not finite.
    #[error("the fixed value must be finite")]
    FixedNotFinite,
    /// A uniform bound that is not finite.
    #[error("uniform bounds must be finite")]
    UniformNotFinite,
    /// A uniform range whose minimum is above its maximum.
    #[error("uniform min {} is above max {}", crate::issue::num(*.min), crate::issue::num(*.max))]
    UniformReversed {
        /// The minimum given.
        min: f64,
        /// The maximum given.
        max: f64,
    },
    /// A normal mean or sd that is not finite.
    #[error("normal mean and sd must be finite")]
    NormalNotFinite,
    /// A negative normal sd.
    #[error("normal sd {} is negative", crate::issue::num(*.0))]
    NegativeSd(f64),
}

impl Dist {
    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), DistError> {
        match *self {
            Self::Fixed(v) if !v.is_finite() => Err(DistError::FixedNotFinite),
            Self::Uniform([lo, hi]) if !(lo.is_finite() && hi.is_finite()) => {
                Err(DistError::UniformNotFinite)
            }
            Self::Uniform([lo, hi]) if lo > hi => {
                Err(DistError::UniformReversed { min: lo, max: hi })
            }
            Self::Normal { mean, sd } if !(mean.is_finite() && sd.is_finite()) => {
                Err(DistError::NormalNotFinite)
            }
            Self::Normal { sd, .. } if sd < 0.0 => Err(DistError::NegativeSd(sd)),
            _ => Ok(()),
        }
    }

    /// The smallest and largest value it can give (±4 sd for a normal).
    pub fn range(&self) -> (f64, f64) {
        match *self {
            Self::Fixed(v) => (v, v),
            Self::Uniform([lo, hi]) => (lo, hi),
            Self::Normal { mean, sd } => (mean - 4.0 * sd, mean + 4.0 * sd),
        }
    }
}

/// What a batch randomizes per run, each optional (absent: the scene's value).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Randomize {
    /// Factor on every target sinusoid's amplitude.
    pub amplitude_scale: Option<Dist>,
    /// Factor on every target sinusoid's frequency.
    pub frequency_scale: Option<Dist>,
    /// Added to every target sinusoid's phase, degrees (drawn per sinusoid).
    pub phase_offset_deg: Option<Dist>,
    /// Added to the target's rest X1 and Y1, mm (drawn per axis).
    pub start_offset_mm: Option<Dist>,
    /// The controller's focal lengths off the camera's by this, percent (calibration
    /// error: the frames are rendered with the true camera).
    pub focal_error_pct: Option<Dist>,
    /// The controller's principal point off the camera's by this, pixels (per axis).
    pub principal_error_px: Option<Dist>,
    /// Gaussian pixel noise σ, grey levels.
    pub pixel_sigma: Option<Dist>,
    /// The solve latency, s (every draw at most the scene's T_s: the solve finishes
    /// before the next frame, paper V-A).
    pub solve_latency_s: Option<Dist>,
    /// The camera's rotation against its nominal mount, degrees (drawn per axis): the
    /// controller still believes the nominal mount (an extrinsic calibration error).
    pub mount_rotation_deg: Option<Dist>,
    /// The camera's offset from its nominal mount, mm (drawn per axis).
    pub mount_offset_mm: Option<Dist>,
    /// Leg-encoder noise σ, mm (Gaussian, each reading of each leg).
    pub encoder_sigma_mm: Option<Dist>,
}

impl Randomize {
    /// Every distribution checked, the error naming `prefix.field` and the reason.
    pub fn validate(&self, prefix: &str) -> Result<(), (String, String)> {
        let fields = [
            ("amplitude_scale", self.amplitude_scale, Some(0.0)),
            ("frequency_scale", self.frequency_scale, Some(0.0)),
            ("phase_offset_deg", self.phase_offset_deg, None),
            ("start_offset_mm", self.start_offset_mm, None),
            ("focal_error_pct", self.focal_error_pct, None),
            ("principal_error_px", self.principal_error_px, None),
            ("pixel_sigma", self.pixel_sigma, Some(0.0)),
            ("solve_latency_s", self.solve_latency_s, Some(0.0)),
            ("mount_rotation_deg", self.mount_rotation_deg, None),
            ("mount_offset_mm", self.mount_offset_mm, None),
            ("encoder_sigma_mm", self.encoder_sigma_mm, Some(0.0)),
        ];
        for (name, d, min) in fields {
            let Some(d) = d else { continue };
            let field = format!("{prefix}.{name}");
            d.validate().map_err(|r| (field.clone(), r.to_string()))?;
            if let Some(min) = min
                && d.range().0 < min
            {
                return Err((
                    field,
                    format!(
                        "can draw {} (below {min}): every draw must be ≥ {min}",
                        crate::issue::num(d.range().0)
                    ),
                ));
            }
        }
        if let Some(d) = self.focal_error_pct
            && d.range().0 <= -50.0
        {
            return Err((
                format!("{prefix}.focal_error_pct"),
                "can draw −50 % or less".into(),
            ));
        }
        Ok(())
    }
}
