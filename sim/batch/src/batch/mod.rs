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

mod compare;
mod draw;
mod manifest;
mod merge;
mod run;
mod shard;
mod stats;
#[cfg(test)]
mod tests;
mod worker;

use std::path::{Path, PathBuf};

use crate::scene::Scene;

pub use compare::{Comparison, PairTable, compare};
pub use draw::{MAX_REDRAWS, RunDraw, draw_run};
pub use manifest::Manifest;
pub(crate) use manifest::renderers_clash;
pub use merge::{merge, merge_with};
pub use run::{RunLine, run_batch, run_batch_counted, run_one};
pub use shard::{shard_from, shard_from_env};
pub use stats::{Quantiles, Summary, mcnemar_exact, summary, wilson};
pub(crate) use worker::read_line;
pub use worker::{
    INLINE_LOOPS, INLINE_RASTER, MALLOC_TUNABLES, WORKER_COMMAND, WorkerSpec, Workers,
    inline_raster, serve as serve_worker,
};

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
    /// A worker process (or the pool of threads) failed: the batch stopped, resumable.
    #[error("{0}")]
    Worker(String),
    /// Folders that cannot be merged.
    #[error("cannot merge: {0}")]
    Merge(String),
    /// A path of the batch holds something else than what is meant (a file, a folder).
    #[error("{path}")]
    Path {
        /// The file or folder.
        path: PathBuf,
        /// What it holds instead.
        #[source]
        source: crate::output::PathError,
    },
    /// The folder's lock cannot be taken.
    #[error("{}", .0.path().display())]
    Lock(#[from] crate::output::LockError),
    /// A manifest cannot be read.
    #[error("{path}")]
    Read {
        /// The manifest.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::input::ReadError,
    },
    /// The comparison's plot cannot be written.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// The renderer could not start.
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
}

fn path_err(path: &Path, source: crate::output::PathError) -> BatchError {
    BatchError::Path {
        path: path.to_owned(),
        source,
    }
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
    /// Develop every frame whole ([`crate::episode::EpisodeOptions::whole_frames`]): the same runs,
    /// slower.
    pub whole_frames: bool,
    /// Where the jobs run: threads of this process, or worker processes of a docksim
    /// binary (the CLI's choice; see [`Workers`]).
    pub workers: Workers,
}

/// The simulated testbed's version, bumped whenever the same scene and seed would give
/// other runs (physics, rendering, sensor model, controller), so that a batch never
/// resumes or merges runs of two models: 2 added the gear's struts, axles and belly
/// and the counter-based pixel noise.
pub const MODEL_VERSION: u32 = 2;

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
