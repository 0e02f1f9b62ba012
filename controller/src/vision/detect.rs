//! The detector: one call from a frame to four labelled tires and the keypoints A, B, C.

use glam::DVec2;
use serde::Serialize;

use super::binary::{self, Grid};
use super::config::{Threshold, VisionConfig};
use super::frame::Frame;
use super::tires::{self, TireBlob};
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::gear::GearGeometry;
use crate::pose::fit::Occluder;

/// What the vision found in one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection {
    /// The four tires in [`crate::gear::TireId::ALL`] order (front right, front left, B, C).
    pub tires: [TireBlob; 4],
    /// Keypoints A (midpoint of the front pair's centroids), B, C, pixels.
    pub keypoints_px: [DVec2; 3],
    /// How many blobs passed the outline test.
    pub candidates: usize,
    /// True when the front pair was one blob (seen at a slant, one tire behind the other):
    /// `tires[0]` and `tires[1]` are then that blob, and A is its centroid.
    pub front_merged: bool,
    /// The binarization threshold used, grey level.
    pub threshold: u8,
}

/// Reusable detector: owns its scratch buffers so that a frame allocates almost nothing.
#[derive(Debug)]
pub struct TireDetector {
    config: VisionConfig,
    camera: Camera,
    gear: GearGeometry,
    grid: Grid,
    /// The frame's grey grid before the closing (split on it).
    raw: Grid,
    tmp: Vec<u8>,
    mask: Vec<u8>,
    edges: Vec<u8>,
    labels: Vec<u32>,
    parent: Vec<u32>,
    row: Vec<u8>,
    /// Pseudo-tires of the last frame's large blobs that are no tire (two tires
    /// overlapping), by [`tires::two_means`].
    pieces: Vec<TireBlob>,
    /// The last frame's blobs that may hold two tires, split into [`Self::pieces`] on
    /// demand.
    piece_comps: Vec<(usize, tires::Component)>,
}

impl TireDetector {
    /// A detector with these settings for this camera and gear (all validated).
    pub fn new(config: VisionConfig, camera: Camera, gear: GearGeometry) -> Result<Self> {
        config.validate("vision")?;
        camera.validate("camera")?;
        gear.validate("gear")?;
        Ok(Self {
            config,
            camera,
            gear,
            grid: Grid::default(),
            raw: Grid::default(),
            tmp: Vec::new(),
            mask: Vec::new(),
            edges: Vec::new(),
            labels: Vec::new(),
            parent: Vec::new(),
            row: Vec::new(),
            pieces: Vec::new(),
            piece_comps: Vec::new(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &VisionConfig {
        &self.config
    }

    /// Every blob that passes the outline test, measured at full resolution, largest first.
    pub fn candidates(&mut self, frame: &Frame<'_>) -> Result<(Vec<TireBlob>, u8)> {
        self.candidates_masked(frame, &[])
    }

    /// [`Self::candidates`], with the cells inside `occluders` (the chaser's own body)
    /// taken as background: a tire partly behind them is its visible part, never merged
    /// with the wall.
    pub fn candidates_masked(
        &mut self,
        frame: &Frame<'_>,
        occluders: &[Occluder],
    ) -> Result<(Vec<TireBlob>, u8)> {
        if !frame.is_complete() {
            return Err(Error::FrameIncomplete);
        }
        let cfg = self.config;
        let s = cfg.downsample as usize;
        if (frame.width() as usize) < 8 * s || (frame.height() as usize) < 8 * s {
            return Err(Error::BadFrame(format!(
                "{}×{} is too small to hold a landing gear (need at least {}×{})",
                frame.width(),
                frame.height(),
                8 * s,
                8 * s
            )));
        }
        binary::decimate_gray(frame, s, &mut self.raw);
        binary::close_into(
            &self.raw,
            &mut self.grid,
            cfg.closing_radius as usize,
            &mut self.tmp,
        );
        let hist = binary::histogram(&self.grid.data);
        let two = binary::levels_from_histogram(&hist);
        // Otsu with a third, mid-grey population (the chaser's gripper beside the tires):
        // the tires against the brightest class, not the grey with them.
        let levels = match cfg.threshold {
            Threshold::Otsu => {
                binary::three_class_levels(&hist, f64::from(cfg.min_contrast)).unwrap_or(two)
            }
            Threshold::Fixed(_) => two,
        };
        if levels.bright_mean - levels.dark_mean < cfg.min_contrast as f64 {
            return Err(Error::NoContrast {
                min: levels.min,
                max: levels.max,
            });
        }
        let threshold = match cfg.threshold {
            Threshold::Otsu => levels.threshold,
            Threshold::Fixed(t) => t,
        };
        let (w, h) = (self.grid.width, self.grid.height);
        binary::binarize_dark(&self.grid, threshold, &mut self.mask);
        if !occluders.is_empty() {
            let sc = self.grid.scale as f64;
            let mut spans = Vec::new();
            for gy in 0..h {
                let row = &mut self.mask[gy * w..(gy + 1) * w];
                for oc in occluders {
                    oc.row_spans((gy as f64 + 0.5) * sc, &mut spans);
                    for &(x0, x1) in &spans {
                        let a = ((x0 / sc - 0.5).ceil().max(0.0) as usize).min(w);
                        let b = ((x1 / sc - 0.5).floor() + 1.0).clamp(0.0, w as f64) as usize;
                        row[a..b.max(a)].fill(0);
                    }
                }
            }
        }
        binary::edges(&self.mask, w, h, &mut self.edges);
        let comps = tires::components(
            &self.mask,
            &self.edges,
            w,
            h,
            &mut self.labels,
            &mut self.parent,
        );
        // (component index or usize::MAX for a split piece, blob)
        let mut accepted: Vec<(usize, TireBlob)> = Vec::new();
        for (k, c) in comps.iter().enumerate() {
            if tires::outline_reject(c, &self.grid, &cfg, true).is_some() {
                continue;
            }
            let label = k as u32 + 1;
            if let Some(b) = tires::measure(
                frame,
                &self.grid,
                &self.labels,
                label,
                c,
                &levels,
                &mut self.row,
            ) {
                accepted.push((k, b));
            }
        }
        self.pieces.clear();
        self.piece_comps.clear();
        if accepted.len() < 4 {
            let replaced = self.split_merged(frame, &comps, &levels, threshold, &mut accepted);
            // What is left of the large blobs: pieces for the cold start's hypotheses.
            let min_cells = self.min_cells();
            for (k, c) in comps.iter().enumerate() {
                // An accepted blob may be two tires too (one over the other, still
                // tire-shaped).
                if c.area() < 2 * min_cells || replaced.contains(&k) {
                    continue;
                }
                let why = tires::outline_reject(c, &self.grid, &cfg, true);
                if matches!(why, Some("too small" | "smaller than a tire")) {
                    continue;
                }
                self.piece_comps.push((k, *c));
            }
        }
        let mut blobs: Vec<TireBlob> = accepted.into_iter().map(|(_, b)| b).collect();
        blobs.sort_by(|a, b| b.area_px.total_cmp(&a.area_px));
        Ok((blobs, threshold))
    }

    /// Least cells of a tire-sized piece on the grid.
    fn min_cells(&self) -> u32 {
        let side = (self.config.min_tire_size_px / self.grid.scale.max(1) as f64).ceil() as u32;
        (side * side / 4).max(4)
    }

    /// True when the last frame's closed, binarized grid is dark at pixel `px` (false
    /// outside the frame).
    pub fn is_dark(&self, px: DVec2) -> bool {
        let s = self.grid.scale.max(1) as f64;
        let (x, y) = (px.x / s, px.y / s);
        if !(x >= 0.0 && y >= 0.0) {
            return false;
        }
        let (x, y) = (x as usize, y as usize);
        x < self.grid.width && y < self.grid.height && self.mask[y * self.grid.width + x] != 0
    }

    /// Pseudo-tires from the last frame's blobs that hold two overlapping tires (empty
    /// when four tires stood apart).
    pub fn pieces(&mut self) -> &[TireBlob] {
        let (w, s) = (self.grid.width, self.grid.scale);
        for (k, c) in std::mem::take(&mut self.piece_comps) {
            if let Some(p) = tires::two_means(&c, k as u32 + 1, &self.labels, w, s) {
                self.pieces.extend(p);
            }
        }
        &self.pieces
    }

    /// Fewer than four tires stood apart: tries to split the largest blobs into touching
    /// tires (see [`tires::split`]); a split that yields two or more tire-sized pieces
    /// replaces its blob. Returns the components replaced.
    fn split_merged(
        &mut self,
        frame: &Frame<'_>,
        comps: &[tires::Component],
        levels: &binary::Levels,
        threshold: u8,
        accepted: &mut Vec<(usize, TireBlob)>,
    ) -> Vec<usize> {
        let cfg = self.config;
        let (w, h) = (self.grid.width, self.grid.height);
        let min_cells = self.min_cells();
        let mut replaced = Vec::new();
        let mut order: Vec<usize> = (0..comps.len())
            .filter(|&k| comps[k].area() >= 2 * min_cells && !comps[k].touches_border(w, h))
            .collect();
        order.sort_by_key(|&k| std::cmp::Reverse(comps[k].area()));
        // The closing bridges the narrow gap between touching tires: split on the frame's
        // grey grid before it, thresholded alike.
        let dark: Vec<bool> = self.raw.data.iter().map(|&v| v <= threshold).collect();
        let mut next = comps.len() as u32 + 1;
        for k in order.into_iter().take(4) {
            if accepted.len() >= 4 {
                break;
            }
            let Some(pieces) = tires::split(
                &comps[k],
                k as u32 + 1,
                &dark,
                &mut self.labels,
                w,
                tires::SplitOptions {
                    first_label: next,
                    max_erosions: 8,
                    min_cells,
                },
            ) else {
                continue;
            };
            let mut found = Vec::new();
            for (j, p) in pieces.iter().enumerate() {
                if tires::outline_reject(p, &self.grid, &cfg, false).is_some() {
                    continue;
                }
                let label = next + j as u32;
                if let Some(b) = tires::measure(
                    frame,
                    &self.grid,
                    &self.labels,
                    label,
                    p,
                    levels,
                    &mut self.row,
                ) {
                    found.push((usize::MAX, TireBlob { split: true, ..b }));
                }
            }
            if found.len() >= 2 {
                accepted.retain(|(c, _)| *c != k);
                accepted.extend(found);
                replaced.push(k);
            } else {
                // Not split after all: the blob's cells get their own label back.
                let c = &comps[k];
                let range = next..next + pieces.len() as u32;
                for y in c.y0()..=c.y1() {
                    for l in &mut self.labels[y * w + c.x0()..=y * w + c.x1()] {
                        if range.contains(l) {
                            *l = k as u32 + 1;
                        }
                    }
                }
            }
            next += pieces.len() as u32;
        }
        replaced
    }

    /// Finds the four tires and the keypoints A, B, C.
    pub fn detect(&mut self, frame: &Frame<'_>) -> Result<Detection> {
        let (blobs, threshold) = self.candidates(frame)?;
        let (order, keypoints_px, front_merged) = tires::label(&blobs, &self.camera, &self.gear)?;
        Ok(Detection {
            tires: order.map(|i| blobs[i]),
            keypoints_px,
            candidates: blobs.len(),
            front_merged,
            threshold,
        })
    }
}
