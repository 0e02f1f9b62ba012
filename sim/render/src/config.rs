//! The camera effects' settings (a scene's `noise` section); [`crate::effects`] applies
//! them.

use docksim_world::config::ConfigIssue;
use serde::{Deserialize, Serialize};

/// The camera effects, the scene's `noise` section: each off by default (see
/// `render::effects` for what each does and in which order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraEffects {
    /// Gaussian pixel noise σ, grey levels (0..255 scale); 0 = off.
    pub pixel_sigma: f64,
    /// Exposure factor on the scene's radiance (1 = as rendered).
    pub exposure: f64,
    /// Sensor gain (1 = unity); the image is scaled by exposure · gain and clipped.
    pub gain: f64,
    /// Defocus blur: σ of a Gaussian point-spread function, pixels; 0 = sharp.
    pub defocus_sigma_px: f64,
    /// Motion blur: the shutter is open this long before the frame's time, s; 0 = off.
    pub exposure_time_s: f64,
    /// Sub-frames averaged over the exposure when motion blur is on.
    pub motion_samples: u32,
}

impl Default for CameraEffects {
    fn default() -> Self {
        Self {
            pixel_sigma: 0.0,
            exposure: 1.0,
            gain: 1.0,
            defocus_sigma_px: 0.0,
            exposure_time_s: 0.0,
            motion_samples: 5,
        }
    }
}

impl CameraEffects {
    /// True when every effect is off (frames pass through unchanged).
    pub fn is_identity(&self) -> bool {
        self.pixel_sigma == 0.0
            && self.exposure * self.gain == 1.0
            && self.defocus_sigma_px == 0.0
            && self.exposure_time_s == 0.0
    }

    /// The sub-frame time offsets before the frame's time, s (one, 0, without blur).
    pub fn subframe_offsets_s(&self) -> Vec<f64> {
        if self.exposure_time_s <= 0.0 || self.motion_samples <= 1 {
            return vec![0.0];
        }
        let n = self.motion_samples;
        (0..n)
            .map(|k| self.exposure_time_s * f64::from(k) / f64::from(n - 1))
            .collect()
    }

    /// Checks the values, naming the field under `prefix`.
    pub fn validate(&self, prefix: &str) -> Result<(), ConfigIssue> {
        let bad = |field: &str, reason: &str| ConfigIssue::new(format!("{prefix}.{field}"), reason);
        for (field, v) in [
            ("pixel_sigma", self.pixel_sigma),
            ("exposure", self.exposure),
            ("gain", self.gain),
            ("defocus_sigma_px", self.defocus_sigma_px),
            ("exposure_time_s", self.exposure_time_s),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(bad(field, "must be finite and ≥ 0"));
            }
        }
        if self.pixel_sigma > 255.0 {
            return Err(bad("pixel_sigma", "must be at most 255 grey levels"));
        }
        if self.defocus_sigma_px > 50.0 {
            return Err(bad("defocus_sigma_px", "must be at most 50 px"));
        }
        if self.exposure_time_s > 1.0 {
            return Err(bad("exposure_time_s", "must be at most 1 s"));
        }
        if self.motion_samples == 0 || self.motion_samples > 64 {
            return Err(bad("motion_samples", "must be 1..=64"));
        }
        Ok(())
    }
}
