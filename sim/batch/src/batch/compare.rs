//! The paired prediction on/off comparison (`docksim compare`, paper V-A) and its
//! Fig. 16 plot.

use std::collections::BTreeMap;

use super::manifest::{read_manifest, read_runs};
use super::{
    BatchError, BatchOptions, MODEL_VERSION, Manifest, RunLine, Summary, draw_run, io_err,
    mcnemar_exact, path_err, run_batch, run_seed, scene_hash, summary,
};
use crate::episode::{EpisodeOptions, EpisodeRecord, run_episode_with};
use crate::frames::{FrameSource, ViewKind};
use crate::output::write_atomic;
use crate::scene::Scene;

/// The 2×2 table of paired runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairTable {
    /// Docked with prediction and without.
    pub both_docked: u64,
    /// Docked with neither.
    pub neither: u64,
    /// Docked only without prediction.
    pub off_only: u64,
    /// Docked only with prediction.
    pub on_only: u64,
}

/// `compare.json` (fields in alphabetical order: the file's key order).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Comparison {
    /// McNemar's exact two-sided p of the discordant pairs.
    pub mcnemar_exact_p: f64,
    /// Pairs compared.
    pub pairs: u64,
    /// The arm without prediction.
    pub prediction_off: Summary,
    /// The arm with prediction.
    pub prediction_on: Summary,
    /// Scene name.
    pub scene: String,
    /// Success with minus without prediction.
    pub success_difference: f64,
    /// Its 95 % interval (Wald on the paired difference).
    pub success_difference_95: [f64; 2],
    /// The 2×2 table.
    pub table: PairTable,
}

/// Paired prediction on/off comparison (`docksim compare`): the same runs (seeds, drawn
/// parameters) with prediction on and off, the table, the paired difference in success
/// rate with a 95 % interval (Wald on the paired difference) and McNemar's exact test,
/// and a plot in the style of Fig. 16 for run 0.
pub fn compare(scene: &Scene, opts: &BatchOptions) -> Result<Comparison, BatchError> {
    let arm = |on: bool| BatchOptions {
        out: opts.out.join(if on { "on" } else { "off" }),
        prediction: Some(on),
        ..opts.clone()
    };
    crate::output::check_dir(&opts.out).map_err(|e| path_err(&opts.out, e))?;
    run_batch(scene, &arm(true))?;
    run_batch(scene, &arm(false))?;
    let read_arm = |on: bool| {
        let dir = arm(on).out;
        let m = read_manifest(&dir.join("batch.json"))?;
        read_runs(&dir.join("runs.jsonl"), &m)
    };
    let on = read_arm(true)?;
    let off = read_arm(false)?;
    let docked = |v: &[RunLine]| -> BTreeMap<u64, bool> {
        v.iter().map(|r| (r.index, r.outcome == "docked")).collect()
    };
    let (a, b) = (docked(&on), docked(&off));
    let (mut both, mut on_only, mut off_only, mut neither) = (0u64, 0u64, 0u64, 0u64);
    for (k, &x) in &a {
        let Some(&y) = b.get(k) else { continue };
        match (x, y) {
            (true, true) => both += 1,
            (true, false) => on_only += 1,
            (false, true) => off_only += 1,
            (false, false) => neither += 1,
        }
    }
    let n = both + on_only + off_only + neither;
    let nf = n.max(1) as f64;
    let d = (on_only as f64 - off_only as f64) / nf;
    let var =
        ((on_only + off_only) as f64 - (on_only as f64 - off_only as f64).powi(2) / nf) / (nf * nf);
    let half = 1.959_963_984_540_054 * var.max(0.0).sqrt();
    let p = mcnemar_exact(on_only, off_only);
    let m = Manifest {
        scene: scene.name.clone(),
        scene_hash: scene_hash(scene),
        master_seed: opts.seed,
        runs: opts.runs,
        prediction: Some(true),
        shard: [0, 1],
        model_version: MODEL_VERSION,
        renderer: None,
    };
    let s_on = summary(&m, &on);
    let s_off = summary(
        &Manifest {
            prediction: Some(false),
            ..m.clone()
        },
        &off,
    );
    let result = Comparison {
        mcnemar_exact_p: p,
        pairs: n,
        prediction_off: s_off.clone(),
        prediction_on: s_on.clone(),
        scene: scene.name.clone(),
        success_difference: d,
        success_difference_95: [d - half, d + half],
        table: PairTable {
            both_docked: both,
            neither,
            off_only,
            on_only,
        },
    };
    let path = opts.out.join("compare.json");
    let text = serde_json::to_string_pretty(&result).map_err(|e| io_err(&path, e))? + "\n";
    write_atomic(&path, text.as_bytes()).map_err(|e| io_err(&path, e))?;
    let md = format!(
        "# Prediction on vs off: scene `{}`, {n} paired runs, master seed {}\n\n\
         | | off docked | off not docked |\n|---|---|---|\n\
         | **on docked** | {both} | {on_only} |\n| **on not docked** | {off_only} | {neither} |\n\n\
         Success with prediction {:.3} (Wilson 95 % {:.3}-{:.3}), without {:.3} ({:.3}-{:.3}).\n\
         Paired difference {d:+.3} (95 % {:+.3} to {:+.3}, Wald on the paired difference); \
         McNemar's exact p = {p:.4}.\n",
        scene.name,
        opts.seed,
        s_on.success_rate,
        s_on.success_wilson_95[0],
        s_on.success_wilson_95[1],
        s_off.success_rate,
        s_off.success_wilson_95[0],
        s_off.success_wilson_95[1],
        d - half,
        d + half,
    );
    let mdp = opts.out.join("compare.md");
    write_atomic(&mdp, md.as_bytes()).map_err(|e| io_err(&mdp, e))?;
    fig16(scene, opts)?;
    Ok(result)
}

/// Fig. 16's picture for run 0: the chaser's O3 Z with prediction on and off against the
/// gear's true Z (plus H_T, where O3 must be at the lock) and the predicted Z.
fn fig16(scene: &Scene, opts: &BatchOptions) -> Result<(), BatchError> {
    let seed = run_seed(opts.seed, 0);
    let (s, rd, _) = draw_run(scene, seed)
        .map_err(|(_, reason)| BatchError::Option(format!("run 0 for the plot: {reason}")))?;
    let mut source = FrameSource::new(&s, ViewKind::Camera)?;
    let h_t = s.chaser.as_ref().map_or(0.0, |c| c.mechanism.h_t_mm);
    let mut recs = Vec::new();
    for on in [true, false] {
        let o = EpisodeOptions {
            prediction: Some(on),
            seed: Some(seed),
            keep_frames: false,
            controller_camera: rd.believed,
            mount_error: rd.mount_error,
            encoder_sigma_mm: rd.encoder_sigma_mm,
            whole_frames: opts.whole_frames,
            // `draw_run` has just checked `s`, whose episode seed is `seed`.
            scene_checked: true,
        };
        let rec = run_episode_with(&s, &o, &mut source)
            .map_err(|e| BatchError::Option(format!("run 0 for the plot: {e}")))?;
        recs.push(rec);
    }
    let pts = |r: &EpisodeRecord,
               f: &dyn Fn(&crate::episode::Sample) -> Option<f64>|
     -> Vec<(f64, f64)> {
        r.samples
            .iter()
            .filter_map(|x| f(x).map(|v| (x.t_s, v)))
            .collect()
    };
    let target = pts(&recs[0], &|x| Some(x.target_true.position_mm.z + h_t));
    let predicted = pts(&recs[0], &|x| {
        x.target_predicted.map(|p| p.position_mm.z + h_t)
    });
    let on = pts(&recs[0], &|x| Some(x.chaser_true.position_mm.z));
    let off = pts(&recs[1], &|x| Some(x.chaser_true.position_mm.z));
    let series = [
        crate::plot::Series {
            label: "gear Z + H_T (actual)",
            points: &target,
            dashed: false,
        },
        crate::plot::Series {
            label: "gear Z + H_T (predicted)",
            points: &predicted,
            dashed: false,
        },
        crate::plot::Series {
            label: "chaser O3, prediction on (track 2)",
            points: &on,
            dashed: false,
        },
        crate::plot::Series {
            label: "chaser O3, prediction off (track 1)",
            points: &off,
            dashed: false,
        },
    ];
    let path = opts.out.join("fig16_tracks.png");
    crate::plot::line_plot(
        &path,
        &format!(
            "Fig. 16 style, run 0: on {} / off {}",
            recs[0].outcome.as_str(),
            recs[1].outcome.as_str()
        ),
        "t (s)",
        "Z1 (down, mm)",
        &series,
    )?;
    Ok(())
}
