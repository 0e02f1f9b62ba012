//! `docksim batch`: Monte Carlo episodes, sharded, resumable.

use std::time::Instant;

use anyhow::Result;

use super::common::{MonteCarloArgs, OnOff, PredictorArgs, SceneArgs, terminal_progress};

/// The arguments of `docksim batch`.
#[derive(clap::Args, Debug)]
pub struct BatchArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Runs in the whole batch.
    #[arg(long)]
    pub runs: u64,
    #[command(flatten)]
    pub mc: MonteCarloArgs,
    /// This shard (else from SLURM_ARRAY_TASK_ID: the id itself with --shard-count,
    /// else (ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP; or
    /// JOB_COMPLETION_INDEX).
    #[arg(long)]
    pub shard_index: Option<u64>,
    /// Shard count (else SLURM_ARRAY_TASK_COUNT). Give it when resubmitting array
    /// tasks (sbatch --array=7 ... --shard-count 50): the task id is then the shard.
    #[arg(long)]
    pub shard_count: Option<u64>,
    /// Prediction on or off (default: the scene's).
    #[arg(long, value_enum)]
    pub prediction: Option<OnOff>,
    #[command(flatten)]
    pub predictor: PredictorArgs,
    /// Apply the camera effects to every pixel of every frame, not only to the
    /// region the controller will read: slower, and the same summary (a check).
    #[arg(long)]
    pub whole_frames: bool,
}

/// Runs (or resumes) the batch and prints a one-line summary.
pub fn run(args: BatchArgs) -> Result<()> {
    let s = args.predictor.apply(args.scene.load()?);
    let workers = args.mc.workers();
    let MonteCarloArgs {
        seed, jobs, out, ..
    } = args.mc;
    let opts = sim::batch::BatchOptions {
        runs: args.runs,
        seed,
        jobs,
        out,
        shard: sim::batch::shard_from(args.shard_index, args.shard_count)?,
        prediction: OnOff::flag(args.prediction),
        progress: terminal_progress(),
        whole_frames: args.whole_frames,
        workers,
    };
    let started = Instant::now();
    let (summary, ran) = sim::batch::run_batch_counted(&s, &opts)?;
    let wall = started.elapsed().as_secs_f64();
    let n = summary.runs;
    println!(
        "{} runs: success {:.3} (Wilson 95 % {:.3}-{:.3}), outcomes {}; {ran} run now in {:.1} s wall, {:.1} runs/min at --jobs {jobs}",
        n,
        summary.success_rate,
        summary.success_wilson_95[0],
        summary.success_wilson_95[1],
        serde_json::to_string(&summary.outcomes).unwrap_or_default(),
        wall,
        60.0 * ran as f64 / wall.max(1e-9)
    );
    Ok(())
}
