//! The seam for other controllers (`controller::docking::DockingController`): a user's
//! own controller, written against the `controller` crate alone, flies the testbed through
//! `sim::episode::run_episode_controlled` without touching the episode loop.

use docksim_tests::scene;

use controller::Locator;
use controller::docking::{ControllerStatus, DockingController, FrameReport};
use controller::gear::GearPose;
use controller::guidance::{ChaserPose, Command};
use controller::vision::Frame;
use sim::episode::{EpisodeOptions, Outcome, run_episode_controlled};
use sim::frames::{FrameSource, ViewKind};

/// A cautious controller: it locates every frame with the paper's vision but never
/// moves, holding the chaser's first encoder reading, and never locks.
struct Watcher {
    locator: Locator,
    hold: Option<ChaserPose>,
    frames: Vec<(f64, f64, Option<GearPose>)>,
}

impl DockingController for Watcher {
    fn on_frame(&mut self, now_s: f64, taken_s: f64, frame: &Frame<'_>) -> FrameReport {
        let pose = self.locator.locate(frame, None).ok().map(|l| *l.pose());
        self.frames.push((now_s, taken_s, pose));
        FrameReport {
            pose,
            tires_found: if pose.is_some() { 4 } else { 0 },
            ..FrameReport::default()
        }
    }

    fn on_encoders(&mut self, _now_s: f64, own: Option<ChaserPose>) {
        if self.hold.is_none() {
            self.hold = own;
        }
    }

    fn command(&mut self, _now_s: f64) -> Command {
        Command {
            pose: self.hold.unwrap_or_default(),
            phase: 0,
            lock: false,
        }
    }

    fn status(&self) -> ControllerStatus {
        ControllerStatus::Active
    }
}

#[test]
fn a_users_controller_flies_the_testbed_through_the_trait() {
    let mut s = scene("z-motion.json");
    if let Some(e) = s.episode.as_mut() {
        e.duration_s = 2.0;
    }
    let ctl = s.controller.expect("controller");
    let mut w = Watcher {
        locator: Locator::new(s.camera, s.gear, s.vision, s.pose).expect("locator"),
        hold: None,
        frames: Vec::new(),
    };
    let mut source = FrameSource::new(&s, ViewKind::Camera).expect("renderer");
    let rec = run_episode_controlled(&s, &EpisodeOptions::default(), &mut source, &mut w)
        .expect("episode");
    // It never moves or locks: the episode runs out, with no contact.
    assert_eq!(rec.outcome, Outcome::Timeout, "{}", rec.reason);
    assert!(rec.metrics.collisions.is_empty());
    assert!(rec.metrics.blind_s.is_none());
    // Frames came every T_s, each a solve latency after it was taken, and it saw the gear
    // where it is (at rest height ± the motion's 19 mm).
    assert!(w.frames.len() >= 6, "{}", w.frames.len());
    for (k, (now, taken, pose)) in w.frames.iter().enumerate() {
        assert!(
            (taken - k as f64 * ctl.pose_period_s).abs() < 1e-6,
            "{taken}"
        );
        assert!(
            (now - taken - ctl.solve_latency_s).abs() < 2e-3,
            "{now} {taken}"
        );
        let z = pose.expect("located").position_mm.z;
        assert!((z + 111.2).abs() < 20.0, "{z}");
    }
    // The chaser held its start: the commanded O3 moved no more than its encoders' sag.
    let first = rec.samples.first().expect("samples").chaser_commanded;
    for smp in &rec.samples {
        for (a, b) in smp
            .chaser_commanded
            .components()
            .iter()
            .zip(first.components())
        {
            assert!((a - b).abs() < 0.05, "{a} {b}");
        }
    }
}
