//! `docksim merge`: shard folders of one batch into one folder with one summary.

use std::path::PathBuf;

use anyhow::Result;

/// The arguments of `docksim merge`.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The shard folders.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Output folder: new, empty, or the output of an earlier merge of the same batch
    /// (never one of the inputs).
    #[arg(long)]
    pub out: PathBuf,
    /// Write the merge even when the folders hold fewer than the batch's planned runs.
    #[arg(long)]
    pub partial: bool,
}

/// Merges the shards and prints a one-line summary.
pub fn run(args: MergeArgs) -> Result<()> {
    let MergeArgs { dirs, out, partial } = args;
    let summary = sim::batch::merge_with(&dirs, &out, partial)?;
    let (n, planned) = (summary.runs, summary.runs_planned);
    if n < planned {
        eprintln!("docksim: warning: partial merge: {n} of the {planned} planned runs (--partial)");
    }
    println!(
        "merged {n} of {planned} planned runs into {}: success {:.3}",
        out.display(),
        summary.success_rate
    );
    Ok(())
}
