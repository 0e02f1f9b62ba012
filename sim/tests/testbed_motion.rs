//! The testbed world driven by a scene's motion: determinism and the target's tracking
//! (these need the scene format's motion, so they live beside it).

use glam::{DMat3, DVec3};
use sim::scene::Scene;
use sim::world::testbed::{Testbed, TestbedError};

// The end-to-end tests' helpers (`docksim_tests`), one file for both packages.
#[allow(dead_code)]
#[path = "../../tests/src/lib.rs"]
mod support;

fn scene() -> Scene {
    support::scene("z-motion.json")
}

fn testbed(s: &Scene) -> Result<Testbed, TestbedError> {
    Testbed::new(&s.world()?)
}

#[test]
fn missing_sections_are_named() {
    let mut s = scene();
    s.physics = None;
    let e = testbed(&s).unwrap_err().to_string();
    assert!(e.contains("`physics`"), "{e}");
    s.chaser = None;
    let e = testbed(&s).unwrap_err().to_string();
    assert!(e.contains("`chaser`"), "{e}");
}

#[test]
fn same_commands_give_the_same_bits() {
    let s = scene();
    let target = s.target.as_ref().unwrap();
    let motion = target.motion.realize(s.episode.map_or(0, |e| e.seed));
    let rest = target.rest_pose();
    let go = || {
        let mut tb = testbed(&s).unwrap();
        let home = tb.home_o3();
        for i in 0..300 {
            let t = tb.time_s();
            tb.command_target(&motion.pose_at(&rest, t)).unwrap();
            tb.command_chaser(home - DVec3::Z * (0.1 * i as f64), DMat3::IDENTITY)
                .unwrap();
            tb.step();
        }
        tb.state_bits()
    };
    let (a, b) = (go(), go());
    assert!(!a.is_empty());
    assert_eq!(a, b);
}

#[test]
fn target_follows_the_z_motion() {
    let s = scene();
    let target = s.target.as_ref().unwrap();
    let motion = target.motion.realize(s.episode.map_or(0, |e| e.seed));
    let rest = target.rest_pose();
    let mut tb = testbed(&s).unwrap();
    let mut worst = 0.0f64;
    // 2 s: through the first quarter period's steepest stretch (17.9 mm/s at t = 0).
    let n = (2.0 / tb.timing().dt_s).round() as usize;
    for _ in 0..n {
        let t = tb.time_s();
        let cmd = tb.command_target(&motion.pose_at(&rest, t)).unwrap();
        assert!(!cmd.is_clamped());
        tb.step();
        let (dp, _) = tb.gear_pose().error_to(&motion.pose_at(&rest, tb.time_s()));
        worst = worst.max(dp);
    }
    eprintln!("z-motion tracking: worst {worst:.4} mm");
    assert!(worst < 1.0, "worst {worst} mm");
    // With the legs' speeds as feed-forward the lag shrinks.
    let mut tb = testbed(&s).unwrap();
    let mut worst_ff = 0.0f64;
    for _ in 0..n {
        let t = tb.time_s();
        let cmd = tb
            .command_target_moving(&motion.pose_at(&rest, t), motion.rates(t))
            .unwrap();
        assert!(!cmd.is_clamped());
        tb.step();
        let (dp, _) = tb.gear_pose().error_to(&motion.pose_at(&rest, tb.time_s()));
        worst_ff = worst_ff.max(dp);
    }
    eprintln!("z-motion tracking with feed-forward: worst {worst_ff:.4} mm");
    assert!(worst_ff < worst, "{worst_ff} vs {worst} mm");
}
