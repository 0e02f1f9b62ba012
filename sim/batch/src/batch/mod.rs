//! Monte Carlo batches (`docksim batch`, `merge`, `compare`): many closed-loop episodes with
//! scene parameters drawn from the scene's `randomize` section, in parallel, appended to
//! `DIR/runs.jsonl` as each finishes, summarized in `DIR/summary.json`.
//!
//! - **Seeds.** Run k's seed is SplitMix64(master seed, k): any run can be redone alone, on
//!   any machine, and the same command gives the same runs.
//! - **Resume.** `DIR/batch.json` names the scene (a hash of its contents) and the master
//!   seed; running again into the same DIR skips the runs already in `runs.jsonl`, and a
//!   DIR holding another scene's or seed's runs is refused.
//! - **Shards.** A shard runs the global indices k with k mod n = i; `merge` joins shards
//!   into exactly the summary one machine gives, copying each run's line byte for byte.
//!   A task's shard comes from the options or its scheduler's variables
//!   ([`shard_from_env`]: Slurm arrays of any range and step, Kubernetes Indexed Jobs).
//! - **Failures.** An error or a panic inside one run is that run's outcome (`error`,
//!   `panic`) and the batch goes on.
//! - **Summary.** Counts per outcome, the success (docked) rate with its 95 % Wilson
//!   interval, docking-error quantiles over the docked runs. Runs are summarized in index
//!   order and no wall time enters it: the file is byte-identical for the same runs.

use std::collections::BTreeMap;
use std::fs::{self, OpenOptions};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use controller::camera::Camera;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::distributions::Dist;
use crate::episode::{EpisodeOptions, EpisodeRecord, run_episode_with};
use crate::frames::{FrameSource, ViewKind};
use crate::output::write_atomic;
use crate::scene::Scene;

/// Why a batch could not run or merge.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The output folder cannot be used.
    #[error("{path}: {reason}")]
    Output {
        /// The file or folder.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A bad option.
    #[error("{0}")]
    Option(String),
    /// Folders that cannot be merged.
    #[error("cannot merge: {0}")]
    Merge(String),
    /// The renderer could not start.
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> BatchError {
    BatchError::Output {
        path: path.to_owned(),
        reason: e.to_string(),
    }
}

/// SplitMix64 of (master, index): run `index`'s seed.
pub fn run_seed(master: u64, index: u64) -> u64 {
    let mut z = master.wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(index.wrapping_add(1)));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a 64 of the scene's canonical JSON, hex: names the scene in `batch.json`.
pub fn scene_hash(scene: &Scene) -> String {
    let text = serde_json::to_string(scene).unwrap_or_default();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    format!("{h:016x}")
}

fn draw(d: &Option<Dist>, rng: &mut ChaCha8Rng) -> Option<f64> {
    Some(match (*d)? {
        Dist::Fixed(v) => v,
        Dist::Uniform([lo, hi]) if hi > lo => rng.random_range(lo..=hi),
        Dist::Uniform([lo, _]) => lo,
        Dist::Normal { mean, sd } if sd > 0.0 => {
            Normal::new(mean, sd).map_or(mean, |n| n.sample(rng))
        }
        Dist::Normal { mean, .. } => mean,
    })
}

/// Most draws tried for one run before it is recorded as refused.
pub const MAX_REDRAWS: u32 = 20;

/// What a run's draw changes besides its scene: the controller's camera (with the
/// calibration error), the camera's mount error and the encoder noise.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunDraw {
    /// The camera the controller believes.
    pub believed: Option<Camera>,
    /// The camera's true pose against the nominal mount: offset (mm), rotation.
    pub mount_error: Option<(glam::DVec3, glam::DMat3)>,
    /// Leg-encoder noise σ, mm.
    pub encoder_sigma_mm: f64,
}

/// Run `seed`'s scene (drawn from `scene.randomize`), what else the draw changes, and
/// the values drawn. A draw that `docksim check` refuses (say two tires' images touch at
/// the start) is drawn again, from the next stream, up to [`MAX_REDRAWS`] times: the
/// values say how many were redrawn (`redraws`); `Err` when none passed.
pub fn draw_run(scene: &Scene, seed: u64) -> Result<(Scene, RunDraw, Value), (Value, String)> {
    let mut last = String::new();
    for attempt in 0..MAX_REDRAWS {
        let (s, draw, mut values) = draw_once(scene, seed, attempt);
        match crate::check::check(&s) {
            Ok(_) => {
                if let Value::Object(m) = &mut values
                    && scene.randomize.is_some()
                {
                    m.insert("redraws".into(), json!(attempt));
                }
                return Ok((s, draw, values));
            }
            Err(e) if scene.randomize.is_some() => last = e.to_string(),
            Err(e) => return Err((values, e.to_string())),
        }
    }
    Err((
        json!({ "redraws": MAX_REDRAWS }),
        format!("{MAX_REDRAWS} draws refused by the scene check, the last: {last}"),
    ))
}

fn draw_once(scene: &Scene, seed: u64, attempt: u32) -> (Scene, RunDraw, Value) {
    let mut s = scene.clone();
    if let Some(e) = s.episode.as_mut() {
        e.seed = seed;
    }
    let Some(r) = scene.randomize else {
        return (s, RunDraw::default(), json!({}));
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(u64::from(attempt));
    let mut drawn = serde_json::Map::new();
    if let Some(t) = s.target.as_mut() {
        let amp = draw(&r.amplitude_scale, &mut rng);
        let freq = draw(&r.frequency_scale, &mut rng);
        let m = &mut t.motion;
        for axis in [&mut m.x, &mut m.y, &mut m.z] {
            for sine in axis.iter_mut() {
                sine.amplitude_mm *= amp.unwrap_or(1.0);
                sine.frequency_hz *= freq.unwrap_or(1.0);
                sine.phase_deg += draw(&r.phase_offset_deg, &mut rng).unwrap_or(0.0);
            }
        }
        for axis in [&mut m.roll, &mut m.pitch, &mut m.yaw] {
            for sine in axis.iter_mut() {
                sine.amplitude_deg *= amp.unwrap_or(1.0);
                sine.frequency_hz *= freq.unwrap_or(1.0);
                sine.phase_deg += draw(&r.phase_offset_deg, &mut rng).unwrap_or(0.0);
            }
        }
        if let Some(tb) = m.turbulence.as_mut() {
            *tb = tb.scaled(amp.unwrap_or(1.0), freq.unwrap_or(1.0));
        }
        if let Some(a) = amp {
            drawn.insert("amplitude_scale".into(), json!(a));
        }
        if let Some(f) = freq {
            drawn.insert("frequency_scale".into(), json!(f));
        }
        if r.start_offset_mm.is_some() {
            let dx = draw(&r.start_offset_mm, &mut rng).unwrap_or(0.0);
            let dy = draw(&r.start_offset_mm, &mut rng).unwrap_or(0.0);
            t.rest_position_mm[0] += dx;
            t.rest_position_mm[1] += dy;
            drawn.insert("start_offset_mm".into(), json!([dx, dy]));
        }
    }
    let mut out = RunDraw::default();
    if r.focal_error_pct.is_some() || r.principal_error_px.is_some() {
        let mut c = s.camera;
        let f = draw(&r.focal_error_pct, &mut rng).unwrap_or(0.0);
        let dx = draw(&r.principal_error_px, &mut rng).unwrap_or(0.0);
        let dy = draw(&r.principal_error_px, &mut rng).unwrap_or(0.0);
        c.fx_px *= 1.0 + f / 100.0;
        c.fy_px *= 1.0 + f / 100.0;
        c.cx_px += dx;
        c.cy_px += dy;
        out.believed = Some(c);
        drawn.insert("focal_error_pct".into(), json!(f));
        drawn.insert("principal_error_px".into(), json!([dx, dy]));
    }
    if let Some(v) = draw(&r.pixel_sigma, &mut rng) {
        s.noise.pixel_sigma = v;
        drawn.insert("pixel_sigma".into(), json!(v));
    }
    if let (Some(v), Some(c)) = (draw(&r.solve_latency_s, &mut rng), s.controller.as_mut()) {
        c.solve_latency_s = v;
        drawn.insert("solve_latency_s".into(), json!(v));
    }
    if r.mount_rotation_deg.is_some() || r.mount_offset_mm.is_some() {
        let rot: [f64; 3] =
            std::array::from_fn(|_| draw(&r.mount_rotation_deg, &mut rng).unwrap_or(0.0));
        let off: [f64; 3] =
            std::array::from_fn(|_| draw(&r.mount_offset_mm, &mut rng).unwrap_or(0.0));
        let m = glam::DMat3::from_rotation_z(rot[2].to_radians())
            * glam::DMat3::from_rotation_y(rot[1].to_radians())
            * glam::DMat3::from_rotation_x(rot[0].to_radians());
        out.mount_error = Some((glam::DVec3::from_array(off), m));
        drawn.insert("mount_rotation_deg".into(), json!(rot));
        drawn.insert("mount_offset_mm".into(), json!(off));
    }
    if let Some(v) = draw(&r.encoder_sigma_mm, &mut rng) {
        out.encoder_sigma_mm = v;
        drawn.insert("encoder_sigma_mm".into(), json!(v));
    }
    (s, out, Value::Object(drawn))
}

/// One line of `runs.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunLine {
    /// Global run index.
    pub index: u64,
    /// Its seed.
    pub seed: u64,
    /// Prediction on (the scene's predictor) or off.
    pub prediction: bool,
    /// `docked`, `collided`, `missed`, `lost_target`, `timeout`, or `error`/`panic`.
    pub outcome: String,
    /// Why.
    pub reason: String,
    /// Worst keypoint's distance from its cradle at the lock, mm.
    pub docking_error_mm: Option<f64>,
    /// Time of the lock, s.
    pub time_to_dock_s: Option<f64>,
    /// Largest |predicted − measured| Z, mm.
    pub max_prediction_error_mm: Option<f64>,
    /// Frames and frames located.
    pub frames: usize,
    /// Frames located.
    pub frames_located: usize,
    /// Undesired collisions.
    pub collisions: usize,
    /// Blind time before the lock attempt, s.
    #[serde(default)]
    pub blind_s: Option<f64>,
    /// The values drawn for this run.
    pub params: Value,
    /// Wall time, s (not in the summary).
    pub wall_s: f64,
}

impl RunLine {
    fn from_record(
        index: u64,
        seed: u64,
        prediction: bool,
        rec: &EpisodeRecord,
        params: Value,
    ) -> Self {
        Self {
            index,
            seed,
            prediction,
            outcome: rec.outcome.as_str().into(),
            reason: rec.reason.clone(),
            docking_error_mm: rec.metrics.docking_error_mm,
            time_to_dock_s: rec.metrics.time_to_dock_s,
            max_prediction_error_mm: rec.metrics.max_prediction_error_mm,
            frames: rec.metrics.frames,
            frames_located: rec.metrics.frames_located,
            collisions: rec.metrics.collisions.len(),
            blind_s: rec.metrics.blind_s,
            params,
            wall_s: rec.wall_s,
        }
    }

    fn failed(
        index: u64,
        seed: u64,
        prediction: bool,
        outcome: &str,
        reason: String,
        params: Value,
    ) -> Self {
        Self {
            index,
            seed,
            prediction,
            outcome: outcome.into(),
            reason,
            docking_error_mm: None,
            time_to_dock_s: None,
            max_prediction_error_mm: None,
            frames: 0,
            frames_located: 0,
            collisions: 0,
            blind_s: None,
            params,
            wall_s: 0.0,
        }
    }
}

/// Runs global index `index` of a batch of `scene` with `master` seed.
pub fn run_one(
    scene: &Scene,
    master: u64,
    index: u64,
    prediction: Option<bool>,
    whole_frames: bool,
    source: &mut Option<FrameSource>,
) -> RunLine {
    let seed = run_seed(master, index);
    let (s, rd, params) = match draw_run(scene, seed) {
        Ok(d) => d,
        Err((params, reason)) => {
            let pred_on = prediction.unwrap_or(true);
            return RunLine::failed(index, seed, pred_on, "refused", reason, params);
        }
    };
    let pred_on = match prediction {
        Some(p) => p,
        None => s
            .controller
            .is_some_and(|c| c.predictor != crate::scene::Predictor::Off),
    };
    if source.is_none() {
        match FrameSource::new(&s, ViewKind::Camera) {
            Ok(f) => *source = Some(f),
            Err(e) => return RunLine::failed(index, seed, pred_on, "error", e.to_string(), params),
        }
    }
    let Some(src) = source.as_mut() else {
        return RunLine::failed(index, seed, pred_on, "error", "no renderer".into(), params);
    };
    let opts = EpisodeOptions {
        prediction,
        seed: Some(seed),
        keep_frames: false,
        controller_camera: rd.believed,
        mount_error: rd.mount_error,
        encoder_sigma_mm: rd.encoder_sigma_mm,
        whole_frames,
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_episode_with(&s, &opts, src)
    }));
    match result {
        Ok(Ok(rec)) => RunLine::from_record(index, seed, pred_on, &rec, params),
        Ok(Err(e)) => RunLine::failed(index, seed, pred_on, "error", e.to_string(), params),
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "panic".into());
            // A panic may leave the renderer mid-frame: start a fresh one next time.
            *source = None;
            RunLine::failed(index, seed, pred_on, "panic", msg, params)
        }
    }
}

/// What a batch runs.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchOptions {
    /// Runs in the whole batch (all shards).
    pub runs: u64,
    /// Master seed.
    pub seed: u64,
    /// Parallel jobs.
    pub jobs: usize,
    /// Output folder.
    pub out: PathBuf,
    /// This shard and the shard count.
    pub shard: (u64, u64),
    /// Prediction override.
    pub prediction: Option<bool>,
    /// Where progress goes (nowhere by default).
    pub progress: crate::output::ProgressSink,
    /// Develop every frame whole ([`EpisodeOptions::whole_frames`]): the same runs,
    /// slower.
    pub whole_frames: bool,
}

/// The manifest `batch.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Scene name.
    pub scene: String,
    /// [`scene_hash`].
    pub scene_hash: String,
    /// Master seed.
    pub master_seed: u64,
    /// Runs of the whole batch.
    pub runs: u64,
    /// Prediction override (`None`: the scene's).
    pub prediction: Option<bool>,
    /// Shard index and count (`[0, 1]`: the whole batch).
    pub shard: [u64; 2],
    /// [`MODEL_VERSION`] of the docksim that ran it (1 when the manifest has none).
    #[serde(default = "first_model_version")]
    pub model_version: u32,
}

/// The simulated testbed's version, bumped whenever the same scene and seed would give
/// other runs (physics, rendering, sensor model, controller), so that a batch never
/// resumes or merges runs of two models: 2 added the gear's struts, axles and belly
/// and the counter-based pixel noise.
pub const MODEL_VERSION: u32 = 2;

fn first_model_version() -> u32 {
    1
}

/// Most runs in one batch (`--runs`).
pub const MAX_RUNS: u64 = 10_000_000;

/// Most parallel jobs per available core (`--jobs` is capped at this many times the cores).
pub const JOBS_PER_CORE: usize = 4;

/// The lock file of a batch, merge or dataset folder: one writer per folder.
pub use crate::output::LOCK_FILE;

/// The record a merge leaves in its output folder (`merge.json`): which batch it merged.
pub const MERGE_RECORD: &str = "merge.json";

/// The most `--jobs` this machine takes: [`JOBS_PER_CORE`] × its available cores.
pub fn max_jobs() -> usize {
    JOBS_PER_CORE * std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
}

/// Holds `dir`'s advisory lock until dropped (see [`crate::output::lock_folder`]).
fn lock_folder(dir: &Path) -> Result<fs::File, BatchError> {
    crate::output::lock_folder(dir).map_err(|(path, why)| io_err(&path, why))
}

/// Reads and parses a `batch.json`.
fn read_manifest(path: &Path) -> Result<Manifest, BatchError> {
    let bytes =
        crate::input::read_bounded(path, crate::input::MAX_MANIFEST_BYTES, "batch manifest")
            .map_err(|why| io_err(path, why))?;
    let text = String::from_utf8(bytes).map_err(|_| io_err(path, "not UTF-8 text"))?;
    serde_json::from_str(&text).map_err(|e| io_err(path, format!("not a batch manifest: {e}")))
}

/// Why `r` does not belong to the batch `m` names, if it does not.
fn foreign_line(r: &RunLine, m: &Manifest) -> Option<String> {
    if r.index >= m.runs {
        return Some(format!(
            "run index {} is outside this batch of {} runs (batch.json)",
            r.index, m.runs
        ));
    }
    let want = run_seed(m.master_seed, r.index);
    if r.seed != want {
        return Some(format!(
            "run {} has seed {}, but batch.json's master seed {} gives {want}: the line is another batch's",
            r.index, r.seed, m.master_seed
        ));
    }
    let [i, n] = m.shard;
    if n > 0 && r.index % n != i {
        return Some(format!(
            "run {} is not in shard {i} of {n} (batch.json)",
            r.index
        ));
    }
    None
}

/// The runs of `path`, each checked against the manifest `m`: a line of another batch
/// (a seed, an index or a shard that `m` does not give) is refused, naming its line.
fn read_runs(path: &Path, m: &Manifest) -> Result<Vec<RunLine>, BatchError> {
    Ok(read_run_lines(path, m)?
        .into_iter()
        .map(|(r, _)| r)
        .collect())
}

/// [`read_runs`], each run with its line as written (no newline): a merge copies the
/// lines byte for byte, so a merged record equals the run's own (serde_json's default
/// float parsing may move a value by one unit in the last place, which re-serializing
/// would write).
fn read_run_lines(path: &Path, m: &Manifest) -> Result<Vec<(RunLine, String)>, BatchError> {
    let Ok(f) = fs::File::open(path) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (n, line) in std::io::BufReader::new(f).lines().enumerate() {
        let line = line.map_err(|e| io_err(path, e))?;
        if line.trim().is_empty() {
            continue;
        }
        // A line cut by a crash is skipped (that run is redone).
        if let Ok(r) = serde_json::from_str::<RunLine>(&line) {
            if let Some(why) = foreign_line(&r, m) {
                return Err(io_err(
                    path,
                    format!("line {}: {why}; refusing to adopt it", n + 1),
                ));
            }
            out.push((r, line));
        } else {
            eprintln!(
                "{}: line {} unreadable, its run will be redone",
                path.display(),
                n + 1
            );
        }
    }
    Ok(out)
}

/// The shard from the options or the environment; [`shard_from_env`] with the process's
/// environment.
pub fn shard_from(index: Option<u64>, count: Option<u64>) -> Result<(u64, u64), BatchError> {
    shard_from_env(index, count, &|k| {
        std::env::var_os(k).map(|v| v.to_string_lossy().into_owned())
    })
}

/// The shard (index, count) of this task, from the options or the environment `env`:
///
/// 1. `--shard-index i --shard-count n`: shard i of n; the environment is not read.
/// 2. `SLURM_ARRAY_TASK_ID` set, with `--shard-count n`: the array task id is the shard
///    index (it must be below n). A resubmitted task (`sbatch --array=7 ... --shard-count
///    50`) runs its own shard.
/// 3. `SLURM_ARRAY_TASK_ID` set, no `--shard-count`: the task's place in the array,
///    (ID − `SLURM_ARRAY_TASK_MIN`) / `SLURM_ARRAY_TASK_STEP`, of `SLURM_ARRAY_TASK_COUNT`
///    shards: `--array=0-3`, `--array=1-4` and `--array=0-6:2` each run shards 0-3 of 4.
///    Refused when a variable is missing or not an integer, the id is not on the grid
///    MIN + k·STEP, the array is not a regular range (MIN + (COUNT − 1)·STEP ≠ MAX, or k
///    ≥ COUNT), or COUNT is 1 (most likely one task of a larger array resubmitted, which
///    would otherwise run the whole batch): each message names the variables and the fix.
/// 4. `JOB_COMPLETION_INDEX` (Kubernetes Indexed Jobs) with `--shard-count n`.
/// 5. Otherwise shard 0 of `--shard-count` (default 1: the whole batch).
pub fn shard_from_env(
    index: Option<u64>,
    count: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<(u64, u64), BatchError> {
    let bad = |m: String| BatchError::Option(m);
    // The variable `k` as an integer; `None` when unset.
    let int = |k: &str| -> Result<Option<u64>, BatchError> {
        match env(k) {
            None => Ok(None),
            Some(v) => v.trim().parse::<u64>().map(Some).map_err(|_| {
                bad(format!(
                    "{k}={v:?} is not a non-negative integer: cannot tell this task's shard; give --shard-count N (with SLURM_ARRAY_TASK_ID the array task id is then the shard index), or --shard-index i --shard-count N"
                ))
            }),
        }
    };
    let (i, n) = match (index, count) {
        (Some(i), Some(n)) => (i, n),
        (Some(_), None) => return Err(bad("--shard-index needs --shard-count".into())),
        (None, count) => {
            if let Some(id) = int("SLURM_ARRAY_TASK_ID")? {
                match count {
                    Some(n) => {
                        if id >= n {
                            return Err(bad(format!(
                                "SLURM_ARRAY_TASK_ID={id} with --shard-count {n}: with --shard-count the array task id is the shard index, which must be below {n}; submit --array=0-{} (resubmit a failed task by its own id, e.g. --array=3), give --shard-index i for another numbering, or drop --shard-count to number the tasks from SLURM_ARRAY_TASK_MIN/_STEP/_COUNT",
                                n.saturating_sub(1),
                            )));
                        }
                        (id, n)
                    }
                    None => slurm_array_shard(id, &int)?,
                }
            } else if let Some(i) = int("JOB_COMPLETION_INDEX")? {
                let n = count.ok_or_else(|| {
                    bad(format!(
                        "JOB_COMPLETION_INDEX={i} is set: give --shard-count (the Job's completions)"
                    ))
                })?;
                (i, n)
            } else {
                (0, count.unwrap_or(1))
            }
        }
    };
    if n == 0 || i >= n {
        return Err(bad(format!(
            "shard index {i} must be below the shard count {n} (> 0)"
        )));
    }
    Ok((i, n))
}

/// Rule 3 of [`shard_from_env`]: the shard of array task `id` from the array's
/// `SLURM_ARRAY_TASK_MIN`/`_STEP`/`_COUNT`/`_MAX`.
fn slurm_array_shard(
    id: u64,
    int: &dyn Fn(&str) -> Result<Option<u64>, BatchError>,
) -> Result<(u64, u64), BatchError> {
    let fix = "give --shard-count N (N: the array's task count; the array task id is then the shard index, so submit --array=0-(N-1))";
    let need = |k: &str| -> Result<u64, BatchError> {
        int(k)?.ok_or_else(|| {
            BatchError::Option(format!(
                "SLURM_ARRAY_TASK_ID={id} is set but {k} is not: the shard count is unknown (running the whole batch in every task would repeat it); {fix}"
            ))
        })
    };
    let count = need("SLURM_ARRAY_TASK_COUNT")?;
    let min = need("SLURM_ARRAY_TASK_MIN")?;
    let step = need("SLURM_ARRAY_TASK_STEP")?;
    let array = format!(
        "SLURM_ARRAY_TASK_ID={id}, SLURM_ARRAY_TASK_MIN={min}, SLURM_ARRAY_TASK_STEP={step}, SLURM_ARRAY_TASK_COUNT={count}"
    );
    if count == 0 || step == 0 {
        return Err(BatchError::Option(format!(
            "{array}: a count or step of 0 is not an array; {fix}"
        )));
    }
    if count == 1 {
        return Err(BatchError::Option(format!(
            "{array}: a one-task array is most likely one task of a larger array resubmitted (sbatch --array={id}), and would run the whole batch; give --shard-count N (the original array's task count) to run shard {id} of N, or --shard-index 0 --shard-count 1 to run the whole batch in this task"
        )));
    }
    if id < min || !(id - min).is_multiple_of(step) {
        return Err(BatchError::Option(format!(
            "{array}: the id is not on the array's grid MIN + k·STEP; submit a range (--array=0-(N-1), or with a :step) or {fix}"
        )));
    }
    let k = (id - min) / step;
    let max = int("SLURM_ARRAY_TASK_MAX")?;
    let regular = max.is_none_or(|max| {
        Some(max)
            == (count - 1)
                .checked_mul(step)
                .and_then(|d| d.checked_add(min))
    });
    if k >= count || !regular {
        return Err(BatchError::Option(format!(
            "{array}, SLURM_ARRAY_TASK_MAX={}: the array is not a regular range MIN, MIN+STEP, ..., MIN+(COUNT-1)·STEP (a list such as --array=0,3,7, for which Slurm 22.05 sets STEP=1, or a part of an array resubmitted?); submit a range or {fix}",
            max.map_or_else(|| "unset".to_owned(), |m| m.to_string())
        )));
    }
    Ok((k, count))
}

/// Runs (or resumes) a batch; returns the summary.
pub fn run_batch(scene: &Scene, opts: &BatchOptions) -> Result<Summary, BatchError> {
    run_batch_counted(scene, opts).map(|(s, _)| s)
}

/// [`run_batch`], also returning how many runs this call ran (the rest were resumed).
pub fn run_batch_counted(
    scene: &Scene,
    opts: &BatchOptions,
) -> Result<(Summary, usize), BatchError> {
    if opts.runs == 0 {
        return Err(BatchError::Option("--runs must be at least 1".into()));
    }
    if opts.runs > MAX_RUNS {
        return Err(BatchError::Option(format!(
            "--runs {}: at most {MAX_RUNS} runs in one batch",
            opts.runs
        )));
    }
    if opts.jobs == 0 {
        return Err(BatchError::Option("--jobs must be at least 1".into()));
    }
    let jobs = if opts.jobs > max_jobs() {
        eprintln!(
            "docksim: --jobs {} capped at {} ({JOBS_PER_CORE} × the {} cores available)",
            opts.jobs,
            max_jobs(),
            max_jobs() / JOBS_PER_CORE
        );
        max_jobs()
    } else {
        opts.jobs
    };
    crate::check::check(scene)
        .map_err(|e| BatchError::Option(format!("the scene is refused: {e}")))?;
    crate::output::check_dir(&opts.out).map_err(|why| io_err(&opts.out, why))?;
    fs::create_dir_all(&opts.out)
        .map_err(|e| io_err(&opts.out, format!("cannot create it: {e}")))?;
    let _lock = lock_folder(&opts.out)?;
    let manifest = Manifest {
        scene: scene.name.clone(),
        scene_hash: scene_hash(scene),
        master_seed: opts.seed,
        runs: opts.runs,
        prediction: opts.prediction,
        shard: [opts.shard.0, opts.shard.1],
        model_version: MODEL_VERSION,
    };
    let mpath = opts.out.join("batch.json");
    let rpath = opts.out.join("runs.jsonl");
    for p in [&mpath, &rpath, &opts.out.join("summary.json")] {
        crate::output::check_file(p).map_err(|why| io_err(p, why))?;
    }
    let has_runs = fs::metadata(&rpath).is_ok_and(|m| m.len() > 0);
    let old = if fs::symlink_metadata(&mpath).is_ok() {
        match read_manifest(&mpath) {
            Ok(m) => Some(m),
            Err(e) if has_runs => {
                return Err(io_err(
                    &mpath,
                    format!(
                        "{e}; {} holds runs whose batch is therefore unknown: refusing to adopt them (move runs.jsonl away or use another --out)",
                        rpath.display()
                    ),
                ));
            }
            Err(_) => None,
        }
    } else if has_runs {
        return Err(io_err(
            &rpath,
            "holds runs but the folder has no batch.json: whose batch they are is unknown; refusing to adopt them (move runs.jsonl away or use another --out)",
        ));
    } else {
        None
    };
    if let Some(old) = old {
        if old != manifest
            && old.shard != manifest.shard
            && (Manifest {
                shard: manifest.shard,
                ..old.clone()
            }) == manifest
        {
            let ([i, n], [j, m]) = (old.shard, manifest.shard);
            return Err(io_err(
                &mpath,
                format!(
                    "holds shard {i} of {n} of this batch, but this task is shard {j} of {m}: a resubmitted Slurm array task (its shard is then taken from the new array)? give --shard-count {n} (the array task id is then the shard index) or --shard-index {i} --shard-count {n}; else use another --out"
                ),
            ));
        }
        if old.model_version != manifest.model_version {
            return Err(io_err(
                &mpath,
                format!(
                    "holds a batch of another docksim model (version {}; this docksim runs version {}, see `MODEL_VERSION`): its runs would not match new ones; use another --out",
                    old.model_version, manifest.model_version
                ),
            ));
        }
        if old != manifest {
            return Err(io_err(
                &mpath,
                format!(
                    "holds another batch (scene {} {}, seed {}, {} runs, prediction {:?}, shard {:?}); this one is scene {} {}, seed {}, {} runs, prediction {:?}, shard {:?}: use another --out",
                    old.scene,
                    old.scene_hash,
                    old.master_seed,
                    old.runs,
                    old.prediction,
                    old.shard,
                    manifest.scene,
                    manifest.scene_hash,
                    manifest.master_seed,
                    manifest.runs,
                    manifest.prediction,
                    manifest.shard
                ),
            ));
        }
    } else {
        let text = serde_json::to_string_pretty(&manifest).map_err(|e| io_err(&mpath, e))?;
        write_atomic(&mpath, text.as_bytes()).map_err(|e| io_err(&mpath, e))?;
    }
    let done: std::collections::HashSet<u64> = read_runs(&rpath, &manifest)?
        .iter()
        .map(|r| r.index)
        .collect();
    // The shard's indices, lazily: nothing is allocated in proportion to --runs.
    let (shard_i, shard_n) = opts.shard;
    let in_shard = if shard_i < opts.runs {
        (opts.runs - shard_i).div_ceil(shard_n)
    } else {
        0
    };
    let todo_len = in_shard.saturating_sub(done.len() as u64);
    let step = usize::try_from(shard_n).unwrap_or(usize::MAX);
    let todo = (shard_i..opts.runs)
        .step_by(step)
        .filter(|k| !done.contains(k));
    let mut file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&rpath)
        .map_err(|e| io_err(&rpath, e))?;
    // A line cut by a crash ends without a newline: end it, so the next run's line
    // starts on its own (the cut line is skipped when read, its run redone).
    if fs::read(&rpath).is_ok_and(|b| b.last().is_some_and(|&c| c != b'\n')) {
        writeln!(file).map_err(|e| io_err(&rpath, e))?;
    }
    let file = Mutex::new(file);
    let bar = &opts.progress;
    bar.start("runs", todo_len);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| BatchError::Option(format!("--jobs {jobs}: {e}")))?;
    // The first write error stops the batch: no run starts after it (those running on
    // other jobs finish, and their lines are not written), and it is the error returned.
    let first_error: Mutex<Option<std::io::Error>> = Mutex::new(None);
    let stopped = std::sync::atomic::AtomicBool::new(false);
    let ran = AtomicUsize::new(0);
    let recorded = AtomicUsize::new(0);
    let _ = pool.install(|| {
        todo.par_bridge().try_for_each_init(
            || None::<FrameSource>,
            |source, k| {
                if stopped.load(Ordering::SeqCst) {
                    return Err(());
                }
                let line = run_one(
                    scene,
                    opts.seed,
                    k,
                    opts.prediction,
                    opts.whole_frames,
                    source,
                );
                ran.fetch_add(1, Ordering::Relaxed);
                // The whole line, newline included, in one write.
                let mut text = serde_json::to_string(&line).unwrap_or_default();
                text.push('\n');
                let Ok(mut f) = file.lock() else {
                    return Err(());
                };
                if stopped.load(Ordering::SeqCst) {
                    return Err(());
                }
                if let Err(e) = f.write_all(text.as_bytes()).and_then(|()| f.flush()) {
                    stopped.store(true, Ordering::SeqCst);
                    if let Ok(mut w) = first_error.lock() {
                        w.get_or_insert(e);
                    }
                    return Err(());
                }
                recorded.fetch_add(1, Ordering::Relaxed);
                bar.advance(1, &line.outcome);
                Ok(())
            },
        )
    });
    bar.finish();
    if let Some(e) = first_error.into_inner().ok().flatten() {
        let (ran, recorded) = (ran.into_inner(), recorded.into_inner());
        return Err(io_err(
            &rpath,
            format!(
                "{e}: the batch stopped at this first write error, after {ran} runs this time \
                 ({recorded} recorded; the {} not recorded and every run not started are run \
                 when the batch is resumed into the same folder)",
                ran - recorded
            ),
        ));
    }
    let runs = read_runs(&rpath, &manifest)?;
    Ok((
        write_summary(&opts.out, &manifest, &runs)?,
        ran.into_inner(),
    ))
}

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

fn write_summary(dir: &Path, manifest: &Manifest, runs: &[RunLine]) -> Result<Summary, BatchError> {
    let s = summary(manifest, runs);
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&s).map_err(|e| io_err(&path, e))? + "\n";
    write_atomic(&path, text.as_bytes()).map_err(|e| io_err(&path, e))?;
    Ok(s)
}

/// Merges shard folders into `out`: the same runs and summary one machine gives. Refuses
/// a merge that covers fewer than the planned runs; see [`merge_with`].
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Summary, BatchError> {
    merge_with(dirs, out, false)
}

/// `p` made absolute with its links resolved, though it may not exist yet: the longest
/// existing ancestor canonicalized, the rest appended (`None` when that fails, or the
/// rest holds `..`).
fn resolved(p: &Path) -> Option<PathBuf> {
    let abs = if p.is_absolute() {
        p.to_owned()
    } else {
        std::env::current_dir().ok()?.join(p)
    };
    let mut existing = abs.as_path();
    let mut rest = Vec::new();
    loop {
        if let Ok(c) = fs::canonicalize(existing) {
            let mut out = c;
            out.extend(rest.iter().rev());
            return Some(out);
        }
        rest.push(existing.file_name()?);
        existing = existing.parent()?;
    }
}

/// Why `out` cannot take this merge (of the batch `m`), if it cannot: it must be new,
/// empty, or the output of a merge of the same batch (its [`MERGE_RECORD`] says so).
fn merge_target_refusal(out: &Path, m: &Manifest) -> Option<String> {
    let entries: Vec<String> = fs::read_dir(out)
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != LOCK_FILE)
        .collect();
    if entries.is_empty() {
        return None;
    }
    let record = out.join(MERGE_RECORD);
    let previous =
        crate::input::read_bounded(&record, crate::input::MAX_MANIFEST_BYTES, "merge record")
            .ok()
            .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
            .and_then(|v| serde_json::from_value::<Manifest>(v.get("merge_of")?.clone()).ok());
    match previous {
        Some(p) if p == *m => None,
        Some(p) => Some(format!(
            "holds the merge of another batch (scene {} {}, seed {}, {} runs): merge into a new or empty folder",
            p.scene, p.scene_hash, p.master_seed, p.runs
        )),
        None => {
            let mut names = entries;
            names.sort();
            let shown = names.iter().take(4).cloned().collect::<Vec<_>>().join(", ");
            let what = if names.iter().any(|n| n == "batch.json") {
                "holds a batch that no merge wrote"
            } else {
                "is not empty"
            };
            Some(format!(
                "{what} ({shown}{}): refusing to overwrite it; merge into a new or empty folder",
                if names.len() > 4 { ", ..." } else { "" }
            ))
        }
    }
}

/// [`merge`]; with `partial`, a merge covering fewer than the planned runs is written too
/// (the summary's `runs` and `runs_planned` say how many of how many).
pub fn merge_with(dirs: &[PathBuf], out: &Path, partial: bool) -> Result<Summary, BatchError> {
    crate::output::check_dir(out).map_err(|why| io_err(out, why))?;
    if let Some(out_c) = resolved(out) {
        for d in dirs {
            let Ok(c) = fs::canonicalize(d) else { continue };
            let why = if c == out_c {
                "is one of the merge's inputs"
            } else if out_c.starts_with(&c) {
                "is inside one of the merge's inputs"
            } else if c.starts_with(&out_c) {
                "holds one of the merge's inputs"
            } else {
                continue;
            };
            return Err(io_err(
                out,
                format!(
                    "{why} ({}): merging there would write into a shard's folder; merge into a new or empty folder beside them",
                    d.display()
                ),
            ));
        }
    }
    let mut manifest: Option<Manifest> = None;
    // Each run with its line as its shard wrote it.
    let mut runs: BTreeMap<u64, (RunLine, String)> = BTreeMap::new();
    for d in dirs {
        let mpath = d.join("batch.json");
        let m = read_manifest(&mpath)?;
        if let Some(first) = &manifest {
            let same = (
                first.scene_hash.as_str(),
                first.master_seed,
                first.runs,
                first.prediction,
            ) == (m.scene_hash.as_str(), m.master_seed, m.runs, m.prediction);
            if !same {
                return Err(BatchError::Merge(format!(
                    "{} is scene {} {} seed {} ({} runs), {} is scene {} {} seed {} ({} runs)",
                    dirs[0].display(),
                    first.scene,
                    first.scene_hash,
                    first.master_seed,
                    first.runs,
                    d.display(),
                    m.scene,
                    m.scene_hash,
                    m.master_seed,
                    m.runs
                )));
            }
        } else {
            manifest = Some(m.clone());
        }
        for (r, line) in read_run_lines(&d.join("runs.jsonl"), &m)? {
            runs.entry(r.index).or_insert((r, line));
        }
    }
    let Some(mut m) = manifest else {
        return Err(BatchError::Merge("no folders given".into()));
    };
    m.shard = [0, 1];
    let covered = runs.len() as u64;
    if covered < m.runs && !partial {
        return Err(BatchError::Merge(format!(
            "the folders hold {covered} of the batch's {} planned runs: give every shard (complete), or --partial to write a summary of these {covered}",
            m.runs
        )));
    }
    if let Some(why) = merge_target_refusal(out, &m) {
        return Err(io_err(out, why));
    }
    fs::create_dir_all(out).map_err(|e| io_err(out, format!("cannot create it: {e}")))?;
    let _lock = lock_folder(out)?;
    // Again under the lock: another merge may have written it meanwhile.
    if let Some(why) = merge_target_refusal(out, &m) {
        return Err(io_err(out, why));
    }
    // The record first: an interrupted merge can be redone into the same folder.
    let rec = out.join(MERGE_RECORD);
    let inputs: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    let text = serde_json::to_string_pretty(&json!({ "merge_of": m, "inputs": inputs }))
        .map_err(|e| io_err(&rec, e))?
        + "\n";
    write_atomic(&rec, text.as_bytes()).map_err(|e| io_err(&rec, e))?;
    let mpath = out.join("batch.json");
    let text = serde_json::to_string_pretty(&m).map_err(|e| io_err(&mpath, e))?;
    write_atomic(&mpath, text.as_bytes()).map_err(|e| io_err(&mpath, e))?;
    let mut lines = String::new();
    for (_, line) in runs.values() {
        // Byte for byte: never re-serialized.
        lines.push_str(line);
        lines.push('\n');
    }
    let rpath = out.join("runs.jsonl");
    write_atomic(&rpath, lines.as_bytes()).map_err(|e| io_err(&rpath, e))?;
    let all: Vec<RunLine> = runs.into_values().map(|(r, _)| r).collect();
    write_summary(out, &m, &all)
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
    crate::output::check_dir(&opts.out).map_err(|why| io_err(&opts.out, why))?;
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
    let target = pts(&recs[0], &|x| Some(x.target_true[2] + h_t));
    let predicted = pts(&recs[0], &|x| x.target_predicted.map(|p| p[2] + h_t));
    let on = pts(&recs[0], &|x| Some(x.chaser_true[2]));
    let off = pts(&recs[1], &|x| Some(x.chaser_true[2]));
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
    )
    .map_err(|e| io_err(&path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shard of a task with the variables `vars` and the options `index`/`count`.
    fn shard_with(
        vars: &[(&str, &str)],
        index: Option<u64>,
        count: Option<u64>,
    ) -> Result<(u64, u64), BatchError> {
        let map: BTreeMap<String, String> = vars
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        shard_from_env(index, count, &|k| map.get(k).cloned())
    }

    /// The variables Slurm sets in task `id` of `--array=min-max:step`.
    fn array_task(id: u64, min: u64, max: u64, step: u64) -> Vec<(&'static str, String)> {
        let count = (max - min) / step + 1;
        vec![
            ("SLURM_ARRAY_TASK_ID", id.to_string()),
            ("SLURM_ARRAY_TASK_MIN", min.to_string()),
            ("SLURM_ARRAY_TASK_MAX", max.to_string()),
            ("SLURM_ARRAY_TASK_STEP", step.to_string()),
            ("SLURM_ARRAY_TASK_COUNT", count.to_string()),
        ]
    }

    #[test]
    fn slurm_arrays_of_any_range_and_step_give_every_shard_once() {
        for (min, max, step) in [(0, 3, 1), (1, 4, 1), (0, 6, 2), (5, 14, 3), (0, 49, 1)] {
            let count = (max - min) / step + 1;
            let mut seen = Vec::new();
            for id in (min..=max).step_by(step as usize) {
                let vars = array_task(id, min, max, step);
                let vars: Vec<(&str, &str)> = vars.iter().map(|(k, v)| (*k, v.as_str())).collect();
                let (i, n) = shard_with(&vars, None, None)
                    .unwrap_or_else(|e| panic!("--array={min}-{max}:{step} task {id}: {e}"));
                assert_eq!(n, count, "--array={min}-{max}:{step} task {id}");
                seen.push(i);
            }
            assert_eq!(
                seen,
                (0..count).collect::<Vec<_>>(),
                "--array={min}-{max}:{step}"
            );
        }
        // Explicit options win over the environment.
        let vars = array_task(1, 1, 4, 1);
        let vars: Vec<(&str, &str)> = vars.iter().map(|(k, v)| (*k, v.as_str())).collect();
        assert_eq!(
            shard_with(&vars, Some(3), Some(5)).expect("explicit"),
            (3, 5)
        );
        // With --shard-count the id is the shard: a resubmitted task keeps its shard.
        let again = array_task(2, 2, 2, 1);
        let again: Vec<(&str, &str)> = again.iter().map(|(k, v)| (*k, v.as_str())).collect();
        assert_eq!(
            shard_with(&again, None, Some(4)).expect("resubmitted"),
            (2, 4)
        );
        // ... and without it, it is refused rather than run as the whole batch.
        let e = shard_with(&again, None, None).expect_err("one-task array");
        assert!(e.to_string().contains("--shard-count N"), "{e}");
        let e = shard_with(&vars[..1], None, Some(1)).expect_err("id 1 of --shard-count 1");
        assert!(e.to_string().contains("must be below 1"), "{e}");
    }

    #[test]
    fn inconsistent_slurm_variables_are_refused_naming_them() {
        let full = [
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_MAX", "6"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ];
        let with = |k: &str, v: Option<&'static str>| -> Vec<(&'static str, &'static str)> {
            let mut out: Vec<(&'static str, &'static str)> = full
                .iter()
                .copied()
                .filter(|(name, _)| *name != k)
                .collect();
            if let Some(v) = v {
                out.push((full.iter().find(|(n, _)| *n == k).expect("known").0, v));
            }
            out
        };
        assert_eq!(shard_with(&full, None, None).expect("consistent"), (1, 4));
        for (vars, needle) in [
            (
                with("SLURM_ARRAY_TASK_COUNT", None),
                "SLURM_ARRAY_TASK_COUNT is not",
            ),
            (
                with("SLURM_ARRAY_TASK_COUNT", Some("four")),
                "SLURM_ARRAY_TASK_COUNT=\"four\"",
            ),
            (
                with("SLURM_ARRAY_TASK_COUNT", Some("")),
                "SLURM_ARRAY_TASK_COUNT=\"\"",
            ),
            (
                with("SLURM_ARRAY_TASK_ID", Some("2a")),
                "SLURM_ARRAY_TASK_ID=\"2a\"",
            ),
            (
                with("SLURM_ARRAY_TASK_MIN", None),
                "SLURM_ARRAY_TASK_MIN is not",
            ),
            (
                with("SLURM_ARRAY_TASK_STEP", None),
                "SLURM_ARRAY_TASK_STEP is not",
            ),
            (
                with("SLURM_ARRAY_TASK_STEP", Some("0")),
                "a count or step of 0",
            ),
            (
                with("SLURM_ARRAY_TASK_ID", Some("3")),
                "not on the array's grid",
            ),
            (
                with("SLURM_ARRAY_TASK_MIN", Some("4")),
                "not on the array's grid",
            ),
            (
                with("SLURM_ARRAY_TASK_ID", Some("8")),
                "not a regular range",
            ),
            (
                with("SLURM_ARRAY_TASK_MAX", Some("9")),
                "not a regular range",
            ),
            (with("SLURM_ARRAY_TASK_COUNT", Some("1")), "resubmitted"),
        ] {
            let e = shard_with(&vars, None, None).expect_err(needle).to_string();
            assert!(e.contains(needle), "{vars:?}: {e}");
            assert!(
                e.contains("--shard-count"),
                "{vars:?}: the fix is named: {e}"
            );
        }
        // Without MAX (not needed) the others still decide.
        assert_eq!(
            shard_with(&with("SLURM_ARRAY_TASK_MAX", None), None, None).expect("no MAX"),
            (1, 4)
        );
        // Kubernetes: the index needs --shard-count; a non-integer one is refused.
        let k8s = [("JOB_COMPLETION_INDEX", "3")];
        assert_eq!(
            shard_with(&k8s, None, Some(5)).expect("indexed job"),
            (3, 5)
        );
        assert!(shard_with(&k8s, None, None).is_err());
        assert!(shard_with(&[("JOB_COMPLETION_INDEX", "x")], None, Some(5)).is_err());
        // No environment: the whole batch, or shard 0 of --shard-count.
        assert_eq!(shard_with(&[], None, None).expect("plain"), (0, 1));
    }

    #[test]
    fn wilson_matches_known_values() {
        // 8 of 10: Wilson 95 % [0.490, 0.943].
        let (lo, hi) = wilson(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        assert_eq!(wilson(0, 0), (0.0, 1.0));
        let (lo, hi) = wilson(20, 20);
        assert!(hi == 1.0 && (lo - 0.8389).abs() < 1e-3, "{lo}");
    }

    #[test]
    fn mcnemar_exact_matches_the_binomial() {
        // b = 9, c = 1: 2·P(X ≤ 1 | n = 10) = 2·11/1024.
        assert!((mcnemar_exact(9, 1) - 22.0 / 1024.0).abs() < 1e-12);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        assert_eq!(mcnemar_exact(5, 5), 1.0);
    }

    #[test]
    fn seeds_are_distinct_and_stable() {
        let a: Vec<u64> = (0..1000).map(|k| run_seed(7, k)).collect();
        let set: std::collections::HashSet<_> = a.iter().collect();
        assert_eq!(set.len(), 1000);
        assert_eq!(run_seed(7, 3), run_seed(7, 3));
        assert_ne!(run_seed(7, 3), run_seed(8, 3));
    }

    #[test]
    fn shards_partition_the_indices() {
        assert_eq!(shard_from(Some(2), Some(4)).unwrap(), (2, 4));
        assert!(shard_from(Some(4), Some(4)).is_err());
        assert!(shard_from(Some(1), None).is_err());
    }

    #[test]
    fn summary_ignores_duplicates_and_wall_time() {
        let m = Manifest {
            scene: "s".into(),
            scene_hash: "h".into(),
            master_seed: 1,
            runs: 3,
            prediction: None,
            shard: [0, 1],
            model_version: MODEL_VERSION,
        };
        let line = |i: u64, o: &str, e: Option<f64>, w: f64| RunLine {
            docking_error_mm: e,
            wall_s: w,
            ..RunLine::failed(i, i, true, o, String::new(), json!({}))
        };
        let a = vec![
            line(0, "docked", Some(1.0), 0.1),
            line(1, "missed", None, 0.2),
            line(2, "docked", Some(3.0), 0.3),
        ];
        let b = vec![
            line(2, "docked", Some(3.0), 9.0),
            line(0, "docked", Some(1.0), 8.0),
            line(1, "missed", None, 7.0),
            line(1, "missed", None, 7.0),
        ];
        assert_eq!(summary(&m, &a), summary(&m, &b));
        let s = summary(&m, &a);
        assert_eq!(s.outcomes["docked"], 2);
        assert_eq!(s.docking_error_mm.p50, Some(2.0));
    }
}
