//! `docksim run`: one closed-loop docking episode.

use std::path::PathBuf;

use anyhow::{Context, Result};

use super::common::{OnOff, PredictorArgs, SceneArgs, at};

/// The arguments of `docksim run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Prediction on (the scene's predictor) or off (chase the last measurement).
    #[arg(long, value_enum)]
    pub prediction: Option<OnOff>,
    #[command(flatten)]
    pub predictor: PredictorArgs,
    /// Seed of the target's perturbation and the pixel noise.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output folder.
    #[arg(long, default_value = "episode")]
    pub out: PathBuf,
}

/// Flies the episode, writes its report and prints a one-line summary.
pub fn run(args: RunArgs) -> Result<()> {
    let s = args.predictor.apply(args.scene.load()?);
    let out = &args.out;
    // The output folder first: an unwritable one fails before the episode runs.
    sim::output::check_dir(out).map_err(|why| at(out, why))?;
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
    let opts = sim::episode::EpisodeOptions {
        prediction: OnOff::flag(args.prediction),
        seed: args.seed,
        keep_frames: true,
        ..Default::default()
    };
    let rec = sim::episode::run_episode(&s, &opts)
        .with_context(|| args.scene.scene.display().to_string())?;
    let chaser = s.chaser.as_ref().context("the scene has no chaser")?;
    sim::report::write_episode(out, &rec, &s.gear, chaser.mechanism.h_t_mm)?;
    println!("{}", sim::report::summary_line(&rec));
    eprintln!(
        "docksim: wrote {} (simulated {:.2} s in {:.2} s of wall time)",
        out.display(),
        rec.end_s,
        rec.wall_s
    );
    Ok(())
}
