//! The testbed's physics cost (paper II's two platforms, gear and gripper in one Rapier
//! world, `world::testbed`): one `Testbed::step` at the scene's dt, and one simulated
//! second (1/dt steps) with the target commanded every step from the z-motion profile
//! (paper V-A), and one simulated second as an episode steps it (both platforms commanded
//! every step, the target with feed-forward). Real-time factor = 1 s / the second's median.
//! `cargo bench -p sim --bench physics`.
use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use sim::Scene;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/z-motion.json");

fn physics(c: &mut Criterion) {
    let scene = match Scene::load(Path::new(SCENE)) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let new = || match scene.testbed() {
        Ok(t) => t,
        Err(e) => panic!("{e}"),
    };
    let Some(target) = scene.target.as_ref() else {
        panic!("the scene has no target");
    };
    let motion = target.motion.realize(scene.episode.map_or(0, |e| e.seed));
    let rest = target.rest_pose();

    let mut tb = new();
    c.bench_function("testbed_step", |b| b.iter(|| black_box(tb.step())));

    let mut tb = new();
    let steps = (1.0 / tb.timing().dt_s).round() as usize;
    let mut group = c.benchmark_group("testbed");
    group.sample_size(10);
    group.bench_function("simulated_second_z_motion", |b| {
        b.iter(|| {
            for _ in 0..steps {
                let t = tb.time_s();
                let _ = black_box(tb.command_target(&motion.pose_at(&rest, t)));
                black_box(tb.step());
            }
        })
    });
    // As an episode steps (`episode::run`): the target with its motion's leg speeds as
    // feed-forward and the chaser's set point every step, here climbing 40 mm at 20 mm/s
    // toward the gear and back (without feed-forward: the same solve, one IK less).
    let mut tb = new();
    let home = tb.home_o3();
    let o3_at = |t: f64| {
        let s = t % 4.0;
        let up = if s < 2.0 { s } else { 4.0 - s };
        home - glam::DVec3::Z * (20.0 * up)
    };
    group.bench_function("simulated_second_both_platforms_commanded", |b| {
        b.iter(|| {
            for _ in 0..steps {
                let t = tb.time_s();
                let _ =
                    black_box(tb.command_target_moving(&motion.pose_at(&rest, t), motion.rates(t)));
                let _ = black_box(tb.command_chaser(o3_at(t), glam::DMat3::IDENTITY));
                black_box(tb.step());
            }
        })
    });
    group.finish();
}

criterion_group!(benches, physics);
criterion_main!(benches);
