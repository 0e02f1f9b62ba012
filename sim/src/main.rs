//! `docksim`: the command-line front door. The commands live in [`cli`], one module each
//! (its arguments and its `run`); this file holds the command list and the dispatch.

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cli;

use cli::{
    adapters::AdaptersArgs, batch::BatchArgs, check::CheckArgs, compare::CompareArgs,
    dataset::DatasetArgs, locate::LocateArgs, merge::MergeArgs, render::RenderArgs, run::RunArgs,
    step_response::StepResponseArgs,
};

#[derive(Parser, Debug)]
#[command(
    name = "docksim",
    version,
    about = "Visual docking testbed simulator (Wang et al.)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Find the landing gear in a camera frame and print its keypoints and pose (JSON, O1).
    Locate(LocateArgs),
    /// Parse and validate a scene, and prove its geometry: the target follows its whole
    /// motion, the chaser reaches its start and every docking pose, the camera sees all
    /// four tires at the start.
    Check(CheckArgs),
    /// Step the chaser's top plate (the articulated Rapier platform at the scene's physics
    /// step and gains) and measure overshoot and settling, against the paper's 9.6 % and
    /// 0.014 s for a 1 mm move (II-B). Writes a plot.
    StepResponse(StepResponseArgs),
    /// Render the scene's testbed at time t (the target flown along its motion by the
    /// physics, the chaser at its start) through the navigation camera, or a third-person
    /// overview, to a PNG or JPEG.
    Render(RenderArgs),
    /// Write a synthetic camera dataset: frames of the testbed at random target poses
    /// within the scene's motion ranges, labelled in BOP's scenewise layout (cam_K,
    /// cam_R_m2c, cam_t_m2c, boxes, visible fractions) and COCO keypoints (A, B, C and the
    /// four tire centres with visibility).
    Dataset(DatasetArgs),
    /// Fly one closed-loop docking episode: frames rendered every T_s, the controller's
    /// vision, prediction, plan and speed control commanding the chaser, the contacts
    /// scoring it. Writes DIR/episode.json, trajectory.csv, frames.csv and the paper's
    /// plots; prints a one-line summary. Exits 0 whatever the outcome.
    Run(RunArgs),
    /// Monte Carlo: N episodes with parameters drawn from the scene's `randomize`
    /// section, in parallel; appends DIR/runs.jsonl as runs finish, writes
    /// DIR/summary.json; resumes into the same DIR. Shards for clusters.
    Batch(BatchArgs),
    /// Merge shard folders of one batch into one folder with one summary.
    Merge(MergeArgs),
    /// Paired runs with prediction on and off on the same seeds: table, paired
    /// difference with its interval, McNemar's test, a Fig. 16-style plot.
    Compare(CompareArgs),
    /// List the graphics adapters wgpu finds and say which one docksim draws on (a GPU
    /// before a CPU rasterizer; `WGPU_ADAPTER_NAME`, `WGPU_BACKEND` and `WGPU_POWER_PREF`
    /// change the choice).
    Adapters(AdaptersArgs),
    /// A batch's worker process (started by `docksim batch --jobs N`, not by hand): reads
    /// its spec and run indices on standard input, writes run lines on standard output.
    #[command(name = "batch-worker", hide = true)]
    BatchWorker,
    /// A dataset's worker process (started by `docksim dataset`, not by hand): reads its
    /// spec on standard input, writes its frames into the folder its parent holds locked
    /// and their label lines on standard output.
    #[command(name = "dataset-worker", hide = true)]
    DatasetWorker,
}

fn main() -> ExitCode {
    if let Err(e) = cli::cpu::check() {
        eprintln!("docksim: error: {e}");
        return ExitCode::from(2);
    }
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("docksim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Locate(args) => cli::locate::run(args),
        Command::Check(args) => cli::check::run(args),
        Command::StepResponse(args) => cli::step_response::run(args),
        Command::Render(args) => cli::render::run(args),
        Command::Dataset(args) => cli::dataset::run(args),
        Command::Run(args) => cli::run::run(args),
        Command::Batch(args) => cli::batch::run(args),
        Command::Merge(args) => cli::merge::run(args),
        Command::Compare(args) => cli::compare::run(args),
        Command::Adapters(args) => cli::adapters::run(args),
        Command::BatchWorker => Ok(sim::batch::serve_worker(
            std::io::stdin().lock(),
            std::io::stdout().lock(),
        )?),
        Command::DatasetWorker => Ok(sim::dataset::serve_worker(
            std::io::BufReader::new(std::io::stdin()),
            std::io::stdout(),
        )?),
    }
}
