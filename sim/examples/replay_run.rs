//! Replays one run of a Monte Carlo batch as a single episode, with its plots: the same
//! draw (`sim::batch::draw_run` of the run's seed) and the same episode the batch flew.
//!
//! `cargo run --release -p sim --example replay_run -- SCENE MASTER_SEED INDEX OUT_DIR`

use std::path::PathBuf;

use anyhow::{Context, bail};
use sim::Scene;
use sim::batch::{draw_run, run_seed};
use sim::episode::{EpisodeOptions, run_episode_with};
use sim::frames::{FrameSource, ViewKind};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [scene, master, index, out] = args.as_slice() else {
        bail!("usage: replay_run SCENE MASTER_SEED INDEX OUT_DIR");
    };
    let scene = Scene::load(&PathBuf::from(scene))?;
    let master: u64 = master.parse().context("MASTER_SEED")?;
    let index: u64 = index.parse().context("INDEX")?;
    let seed = run_seed(master, index);
    let (s, draw, params) = draw_run(&scene, seed).map_err(|(_, why)| anyhow::anyhow!(why))?;
    println!("run {index} (seed {seed}): {params}");
    let mut source = FrameSource::new(&s, ViewKind::Camera)?;
    let opts = EpisodeOptions {
        seed: Some(seed),
        keep_frames: true,
        controller_camera: draw.believed,
        mount_error: draw.mount_error,
        encoder_sigma_mm: draw.encoder_sigma_mm,
        ..Default::default()
    };
    let rec = run_episode_with(&s, &opts, &mut source)?;
    let out = PathBuf::from(out);
    std::fs::create_dir_all(&out)?;
    let chaser = s.chaser.as_ref().context("no chaser")?;
    sim::report::write_episode(&out, &rec, &s.gear, chaser.mechanism.h_t_mm)?;
    println!("{}", sim::report::summary_line(&rec));
    Ok(())
}
