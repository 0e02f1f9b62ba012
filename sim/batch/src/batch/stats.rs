//! A batch's statistics: its summary (outcomes, the Wilson interval of the success
//! rate, quantiles over the docked runs) and McNemar's exact test.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use super::{BatchError, Manifest, RunLine, io_err};
use crate::output::write_atomic;

/// Wilson score interval of k successes in n at 95 %.
pub fn wilson(k: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (z, nf) = (1.959_963_984_540_054, n as f64);
    let p = k as f64 / nf;
    let d = 1.0 + z * z / nf;
    let c = (p + z * z / (2.0 * nf)) / d;
    let h = z * (p * (1.0 - p) / nf + z * z / (4.0 * nf * nf)).sqrt() / d;
    ((c - h).max(0.0), (c + h).min(1.0))
}

fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos - pos.floor());
    let j = (i + 1).min(sorted.len() - 1);
    Some(sorted[i] + (sorted[j] - sorted[i]) * f)
}

/// Quantiles of one figure over the docked runs (`None` when there is none).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quantiles {
    /// The largest.
    pub max: Option<f64>,
    /// How many.
    pub n: usize,
    /// Median.
    pub p50: Option<f64>,
    /// 90th percentile.
    pub p90: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
}

impl Quantiles {
    fn of(sorted: &[f64]) -> Self {
        Self {
            max: sorted.last().copied(),
            n: sorted.len(),
            p50: quantile(sorted, 0.5),
            p90: quantile(sorted, 0.9),
            p95: quantile(sorted, 0.95),
        }
    }
}

/// A batch's `summary.json` (fields in alphabetical order: the file's key order).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    /// Blind time (no pose, the final move) of the docked runs, s.
    pub blind_s_docked: Quantiles,
    /// Docking error of the docked runs, mm.
    pub docking_error_mm: Quantiles,
    /// The batch's master seed.
    pub master_seed: u64,
    /// Runs per outcome (every outcome named, 0 when none).
    pub outcomes: BTreeMap<String, u64>,
    /// The prediction setting forced on every run (`None`: the scene's).
    pub prediction: Option<bool>,
    /// Draws the scene check refused and drew again, over all runs.
    pub redrawn_draws: u64,
    /// Runs summarized.
    pub runs: u64,
    /// Runs the batch plans.
    pub runs_planned: u64,
    /// Scene name.
    pub scene: String,
    /// Scene hash.
    pub scene_hash: String,
    /// Docked / runs.
    pub success_rate: f64,
    /// Wilson 95 % interval of the success rate.
    pub success_wilson_95: [f64; 2],
}

/// The summary of `runs` (deduplicated by index, in index order).
pub fn summary(manifest: &Manifest, runs: &[RunLine]) -> Summary {
    let mut by_index: BTreeMap<u64, &RunLine> = BTreeMap::new();
    for r in runs {
        by_index.entry(r.index).or_insert(r);
    }
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    for o in [
        "docked",
        "collided",
        "missed",
        "lost_target",
        "timeout",
        "refused",
        "error",
        "panic",
    ] {
        counts.insert(o.to_owned(), 0);
    }
    let mut errors = Vec::new();
    let mut blind = Vec::new();
    let mut redraws = 0u64;
    for r in by_index.values() {
        *counts.entry(r.outcome.clone()).or_insert(0) += 1;
        redraws += r.params.get("redraws").and_then(Value::as_u64).unwrap_or(0);
        if r.outcome == "docked" {
            if let Some(e) = r.docking_error_mm {
                errors.push(e);
            }
            if let Some(b) = r.blind_s {
                blind.push(b);
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    blind.sort_by(f64::total_cmp);
    let n = by_index.len() as u64;
    let k = counts.get("docked").copied().unwrap_or(0);
    let (lo, hi) = wilson(k, n);
    Summary {
        blind_s_docked: Quantiles::of(&blind),
        docking_error_mm: Quantiles::of(&errors),
        master_seed: manifest.master_seed,
        outcomes: counts,
        prediction: manifest.prediction,
        redrawn_draws: redraws,
        runs: n,
        runs_planned: manifest.runs,
        scene: manifest.scene.clone(),
        scene_hash: manifest.scene_hash.clone(),
        success_rate: if n > 0 { k as f64 / n as f64 } else { 0.0 },
        success_wilson_95: [lo, hi],
    }
}

pub(super) fn write_summary(
    dir: &Path,
    manifest: &Manifest,
    runs: &[RunLine],
) -> Result<Summary, BatchError> {
    let s = summary(manifest, runs);
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&s).map_err(|e| io_err(&path, e))? + "\n";
    write_atomic(&path, text.as_bytes()).map_err(|e| io_err(&path, e))?;
    Ok(s)
}

/// McNemar's exact two-sided p-value for `b` and `c` discordant pairs.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let k = b.min(c);
    // 2·P(X ≤ k), X ~ Binomial(n, 1/2), in logs.
    let ln_fact = |m: u64| (1..=m).map(|i| (i as f64).ln()).sum::<f64>();
    let ln_n = ln_fact(n);
    let tail: f64 = (0..=k)
        .map(|i| (ln_n - ln_fact(i) - ln_fact(n - i) - n as f64 * std::f64::consts::LN_2).exp())
        .sum();
    (2.0 * tail).min(1.0)
}
