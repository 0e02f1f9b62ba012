//! The shipped scenes' target motions stay where the vision works: frames of the gear
//! along each scene's whole profile (drawn by the CPU ray caster) are located within the
//! paper's experimental errors (1.5 mm, 0.5°).

use std::path::Path;

use controller::Locator;
use controller::synthetic::SyntheticFrame;
use controller::vision::Frame;
use sim::Scene;

#[test]
fn every_scene_motion_is_located() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for name in ["z-motion", "compound", "sim-study"] {
        let scene = Scene::load(&root.join(format!("scenes/{name}.json"))).expect("scene");
        let target = scene.target.as_ref().expect("target");
        let episode = scene.episode.as_ref().expect("episode");
        let motion = target.motion.realize(episode.seed);
        let rest = target.rest_pose();
        let mut loc =
            Locator::new(scene.camera, scene.gear, scene.vision, scene.pose).expect("valid");
        let samples = 16;
        for i in 0..samples {
            let t = episode.duration_s * i as f64 / samples as f64;
            let truth = motion.pose_at(&rest, t);
            let img = SyntheticFrame::default()
                .draw(&scene.camera, &scene.gear, &truth)
                .expect("draws");
            let got = loc
                .locate(&Frame::from_rgba(&img), None)
                .unwrap_or_else(|e| panic!("{name} at t = {t:.2} s: {e}"));
            let (dp, da) = got.pose().error_to(&truth);
            assert!(
                dp < 1.5 && da < 0.5,
                "{name} at t = {t:.2} s: {dp:.3} mm, {da:.3} deg"
            );
        }
    }
}
