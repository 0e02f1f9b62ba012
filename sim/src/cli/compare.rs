//! `docksim compare`: paired runs with prediction on and off on the same seeds.

use anyhow::Result;

use super::common::{MonteCarloArgs, SceneArgs, terminal_progress};

/// The arguments of `docksim compare`.
#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Pairs.
    #[arg(long, default_value_t = 20)]
    pub runs: u64,
    #[command(flatten)]
    pub mc: MonteCarloArgs,
}

/// Runs the pairs, writes the comparison and prints a one-line summary.
pub fn run(args: CompareArgs) -> Result<()> {
    let s = args.scene.load()?;
    let workers = args.mc.workers();
    let MonteCarloArgs {
        seed, jobs, out, ..
    } = args.mc;
    let opts = sim::batch::BatchOptions {
        runs: args.runs,
        seed,
        jobs,
        out: out.clone(),
        shard: (0, 1),
        prediction: None,
        progress: terminal_progress(),
        whole_frames: false,
        workers,
    };
    let r = sim::batch::compare(&s, &opts)?;
    println!(
        "{} pairs: success on {:.3}, off {:.3}; paired difference {:+.3} (95 % {:+.3} to {:+.3}); McNemar p = {:.3}; wrote {}",
        r.pairs,
        r.prediction_on.success_rate,
        r.prediction_off.success_rate,
        r.success_difference,
        r.success_difference_95[0],
        r.success_difference_95[1],
        r.mcnemar_exact_p,
        out.display()
    );
    Ok(())
}
