//! Vision settings: the scene file's `vision` section.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, check_positive};

/// How the closed grey image is binarized.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Threshold {
    /// Otsu's threshold of each frame (default).
    #[default]
    Otsu,
    /// A fixed grey level: values at or below it are tire.
    Fixed(u8),
}

/// Vision settings (paper III-B). Sizes are in full-resolution pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionConfig {
    /// Grid cell size of the whole-frame steps (1 = full resolution), pixels.
    pub downsample: u32,
    /// Radius of the closing's square structuring element, grid cells.
    pub closing_radius: u32,
    /// Binarization.
    pub threshold: Threshold,
    /// Least contrast between the dark and bright classes to look for tires, grey levels.
    pub min_contrast: u8,
    /// Smallest long side of a tire's outline, pixels.
    pub min_tire_size_px: f64,
    /// Largest long side of a tire's outline, pixels.
    pub max_tire_size_px: f64,
    /// Largest ratio of long to short side.
    pub max_aspect: f64,
    /// Least fill (area over the moment-equivalent rectangle's: 1.00 rectangle, 1.05 oval).
    pub min_fill: f64,
    /// Largest fill.
    pub max_fill: f64,
    /// Largest edge length over the equivalent rectangle's perimeter.
    pub max_edge_ratio: f64,
}

impl Default for VisionConfig {
    fn default() -> Self {
        Self {
            downsample: 4,
            closing_radius: 1,
            threshold: Threshold::Otsu,
            min_contrast: 40,
            min_tire_size_px: 24.0,
            max_tire_size_px: 900.0,
            max_aspect: 8.0,
            min_fill: 0.85,
            max_fill: 1.15,
            max_edge_ratio: 1.6,
        }
    }
}

impl VisionConfig {
    /// Checks every field; the error names it under `prefix` (e.g. `vision`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let f = |n: &str| format!("{prefix}.{n}");
        if !(1..=16).contains(&self.downsample) {
            return Err(Error::invalid(f("downsample"), "must be within 1..=16"));
        }
        if self.closing_radius > 8 {
            return Err(Error::invalid(f("closing_radius"), "must be within 0..=8"));
        }
        check_positive(&f("min_tire_size_px"), self.min_tire_size_px)?;
        check_positive(&f("max_tire_size_px"), self.max_tire_size_px)?;
        if self.max_tire_size_px <= self.min_tire_size_px {
            return Err(Error::invalid(
                f("max_tire_size_px"),
                "must exceed min_tire_size_px",
            ));
        }
        if self.min_tire_size_px < 2.0 * self.downsample as f64 {
            return Err(Error::invalid(
                f("min_tire_size_px"),
                "must be at least two grid cells (2 × downsample)",
            ));
        }
        check_positive(&f("max_aspect"), self.max_aspect)?;
        if self.max_aspect < 1.0 {
            return Err(Error::invalid(f("max_aspect"), "must be at least 1"));
        }
        check_positive(&f("min_fill"), self.min_fill)?;
        check_positive(&f("max_fill"), self.max_fill)?;
        if self.max_fill <= self.min_fill {
            return Err(Error::invalid(f("max_fill"), "must exceed min_fill"));
        }
        check_positive(&f("max_edge_ratio"), self.max_edge_ratio)?;
        Ok(())
    }
}
