//! Noise-free round trip over the paper's motion range (III-C, Fig. 13): random target
//! poses, exactly projected keypoints, the recovered pose within 0.02 mm and 0.02°, for
//! both P3P solvers and the paper's positive-branch selection.

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::pose::{P3pMethod, PoseConfig, Selection, refine, solve_pose};
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn random_poses_round_trip_within_the_papers_figures() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let rest = DVec3::new(400.0, 0.0, -111.2);
    for solver in [P3pMethod::LambdaTwist, P3pMethod::Grunert] {
        let cfg = PoseConfig {
            solver,
            selection: Selection::PaperPositive,
            ..PoseConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut worst_mm, mut worst_deg) = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            // The motion range: ±30 mm per axis around rest, ±15° of each angle (the paper:
            // "will not exceed 15° in actual flight"), pitch within the range where the
            // positive-branch rule is unique for this camera (results/pose_accuracy.json).
            let truth = GearPose {
                position_mm: rest
                    + DVec3::new(
                        rng.random_range(-30.0..30.0),
                        rng.random_range(-30.0..30.0),
                        rng.random_range(-30.0..30.0),
                    ),
                roll_deg: rng.random_range(-15.0..15.0),
                pitch_deg: rng.random_range(-15.0..15.0),
                yaw_deg: rng.random_range(-15.0..15.0),
            };
            let kp = refine::projected_keypoints(&cam, &gear, &truth).expect("in front");
            let got = solve_pose(&cam, &gear, &cfg, &kp, None)
                .unwrap_or_else(|e| panic!("{}: {truth:?}: {e}", solver.name()));
            let (dp, da) = got.pose.error_to(&truth);
            worst_mm = worst_mm.max(dp);
            worst_deg = worst_deg.max(da);
        }
        assert!(
            worst_mm < 0.02 && worst_deg < 0.02,
            "{}: {worst_mm} mm, {worst_deg} deg",
            solver.name()
        );
    }
}

#[test]
fn continuity_picks_the_candidate_nearest_the_previous_pose() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let truth = GearPose {
        position_mm: DVec3::new(400.0, 5.0, -120.0),
        pitch_deg: -8.0,
        ..GearPose::default()
    };
    let kp = refine::projected_keypoints(&cam, &gear, &truth).expect("in front");
    let cfg = PoseConfig {
        selection: Selection::Continuity,
        ..PoseConfig::default()
    };
    let got = solve_pose(&cam, &gear, &cfg, &kp, Some(&truth)).expect("solves");
    assert_eq!(got.rule, "continuity");
    assert!(
        got.candidates.len() >= 2,
        "this pose has a second P3P candidate"
    );
    let (dp, da) = got.pose.error_to(&truth);
    assert!(dp < 1e-6 && da < 1e-6);
    // Without a previous pose the rule falls back, and says so.
    let got = solve_pose(&cam, &gear, &cfg, &kp, None).expect("solves");
    assert_eq!(got.rule, "paper_positive (no previous pose)");
}
