//! One default closed-loop episode (scenes/z-motion.json, about 8 s simulated: physics at
//! 1 ms, a rendered 1280×1024 frame and its vision every 0.26 s, commands every 0.04 s),
//! wall time on the adapter the environment gives. Goal: at most 3 s on one core.
//! `cargo bench -p sim --bench episode`.
use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use sim::episode::{EpisodeOptions, run_episode_with};
use sim::frames::{FrameSource, ViewKind};

fn episode(c: &mut Criterion) {
    let scene = match sim::Scene::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/z-motion.json"
    ))) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut source = match FrameSource::new(&scene, ViewKind::Camera) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut g = c.benchmark_group("episode");
    g.sample_size(10);
    g.bench_function("z_motion_default", |b| {
        b.iter(|| {
            let r = run_episode_with(black_box(&scene), &EpisodeOptions::default(), &mut source);
            black_box(r.map(|r| r.end_s)).is_ok()
        })
    });
    g.finish();
}

criterion_group!(benches, episode);
criterion_main!(benches);
