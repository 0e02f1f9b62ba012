//! Frames to pose, end to end on synthetic frames drawn by the controller's CPU ray caster
//! (the wgpu renderer comes later): keypoints within 0.5 px of the true projected tire
//! midpoints over yawed, rolled and pitched gear, and the pose they give.

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::locate::{Hints, Method};
use controller::pose::fit::Occluder;
use controller::pose::{PoseConfig, refine};
use controller::synthetic::SyntheticFrame;
use controller::vision::{Frame, VisionConfig};
use controller::{Error, Locator};
use glam::{DVec2, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn locator() -> Locator {
    Locator::new(
        Camera::default(),
        GearGeometry::default(),
        VisionConfig::default(),
        PoseConfig::default(),
    )
    .expect("valid")
}

fn check(loc: &mut Locator, truth: &GearPose) -> (f64, f64, f64) {
    let (cam, gear) = (*loc.camera(), *loc.gear());
    let img = SyntheticFrame::default()
        .draw(&cam, &gear, truth)
        .expect("draws");
    let got = loc
        .locate(&Frame::from_rgba(&img), None)
        .unwrap_or_else(|e| panic!("{truth:?}: {e}"));
    let want = refine::projected_keypoints(&cam, &gear, truth).expect("projects");
    let kp_err = got
        .keypoints_px
        .iter()
        .zip(&want)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    let (dp, da) = got.pose().error_to(truth);
    (kp_err, dp, da)
}

#[test]
fn keypoints_within_half_a_pixel_over_attitudes() {
    let mut loc = locator();
    let rest = DVec3::new(400.0, 0.0, -111.2);
    let mut cases = vec![GearPose {
        position_mm: rest,
        ..GearPose::default()
    }];
    for a in [-12.0, -6.0, 6.0, 12.0] {
        cases.push(GearPose {
            position_mm: rest,
            yaw_deg: a,
            ..GearPose::default()
        });
        cases.push(GearPose {
            position_mm: rest,
            roll_deg: a,
            ..GearPose::default()
        });
        cases.push(GearPose {
            position_mm: rest,
            pitch_deg: a,
            ..GearPose::default()
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // In this camera's view a front tire's image touches a rear one's once offsets and
    // angles add up (results/vision_ranges.json); the vision then refuses the frame
    // (tested below). Random combined poses are drawn over the motion range and kept
    // where the four silhouettes stand apart by a few pixels.
    let fixed = cases.len();
    while cases.len() < fixed + 10 {
        let truth = GearPose {
            position_mm: rest
                + DVec3::new(
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-30.0..30.0),
                    rng.random_range(-19.0..19.0),
                ),
            roll_deg: rng.random_range(-10.0..10.0),
            pitch_deg: rng.random_range(-10.0..10.0),
            yaw_deg: rng.random_range(-10.0..10.0),
        };
        if refine::tires_apart(loc.camera(), loc.gear(), &truth, 8.0).expect("projects") {
            cases.push(truth);
        }
    }
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    for truth in &cases {
        let (kp, dp, da) = check(&mut loc, truth);
        assert!(kp < 0.5, "{truth:?}: keypoint error {kp:.3} px");
        worst = (worst.0.max(kp), worst.1.max(dp), worst.2.max(da));
    }
    eprintln!(
        "worst over {} frames: keypoints {:.3} px, position {:.3} mm, angles {:.3} deg",
        cases.len(),
        worst.0,
        worst.1,
        worst.2
    );
    // Clean frames: the pose is far inside the paper's experimental errors (1.5 mm, 0.5°).
    assert!(worst.1 < 1.5 && worst.2 < 0.5, "{worst:?}");
}

#[test]
fn front_pair_seen_as_one_blob_still_gives_the_pose() {
    // Yawed beyond about 18°, one front tire hides behind the other: A is then the
    // centroid of their union, corrected by the model.
    let mut loc = locator();
    for yaw in [-40.0, -25.0, 25.0, 40.0] {
        let truth = GearPose {
            position_mm: DVec3::new(400.0, 0.0, -111.2),
            yaw_deg: yaw,
            ..GearPose::default()
        };
        let (kp, dp, da) = check(&mut loc, &truth);
        assert!(
            kp < 0.5 && dp < 1.5 && da < 0.5,
            "yaw {yaw}: {kp:.3} px, {dp:.3} mm, {da:.3} deg"
        );
    }
}

#[test]
fn overlapping_front_and_rear_tires_are_located() {
    // Rolled 28°, a front tire's image overlaps a rear one's: three blobs, one of them two
    // tires. Refused before the outline fit; now located from scratch (a cold-start
    // hypothesis) and, from a prior 4 mm and 1.5° off, by tracking.
    let mut loc = locator();
    let truth = GearPose {
        position_mm: DVec3::new(400.0, 0.0, -111.2),
        roll_deg: 28.0,
        ..GearPose::default()
    };
    let img = SyntheticFrame::default()
        .draw(loc.camera(), loc.gear(), &truth)
        .expect("draws");
    let frame = Frame::from_rgba(&img);
    let cold = loc.locate(&frame, None).expect("located from scratch");
    assert_eq!(cold.method, Method::Hypotheses);
    let (dp, da) = cold.pose().error_to(&truth);
    assert!(dp < 1.5 && da < 0.5, "{dp} mm {da} deg");
    let prior = GearPose {
        position_mm: truth.position_mm + DVec3::new(4.0, -3.0, 2.0),
        roll_deg: 26.5,
        ..truth
    };
    let tracked = loc
        .locate_with(
            &frame,
            &Hints {
                prior: Some(&prior),
                ..Hints::default()
            },
        )
        .expect("tracked");
    assert_eq!(tracked.method, Method::Tracked);
    let (dp, da) = tracked.pose().error_to(&truth);
    assert!(dp < 1.5 && da < 0.5, "{dp} mm {da} deg");
    let fit = tracked.fit.expect("fitted");
    assert!(fit.rms_px < 0.5 && fit.inlier_fraction() > 0.9, "{fit:?}");
}

#[test]
fn missing_tires_are_no_target() {
    // Shrink the tires until they fall under the size threshold: a gear too far away.
    let mut loc = locator();
    let far = GearPose {
        position_mm: DVec3::new(4000.0, 0.0, -1400.0),
        ..GearPose::default()
    };
    let img = SyntheticFrame::default()
        .draw(loc.camera(), loc.gear(), &far)
        .expect("draws");
    let e = loc
        .locate(&Frame::from_rgba(&img), None)
        .expect_err("too small to see");
    assert!(e.is_no_target(), "{e}");
    // Paint over 1 to 4 tires of a good frame.
    let rest = GearPose {
        position_mm: DVec3::new(400.0, 0.0, -111.2),
        ..GearPose::default()
    };
    let clean = SyntheticFrame::default()
        .draw(loc.camera(), loc.gear(), &rest)
        .expect("draws");
    let found = loc
        .locate(&Frame::from_rgba(&clean), None)
        .expect("clean frame");
    for hidden in 1..=4 {
        let mut img = clean.clone();
        for t in &found.detection.as_ref().expect("found by its blobs").tires[..hidden] {
            let [x0, y0, x1, y1] = t.bbox_px;
            for y in y0.saturating_sub(3)..(y1 + 3).min(img.height()) {
                for x in x0.saturating_sub(3)..(x1 + 3).min(img.width()) {
                    img.put_pixel(x, y, image::Rgba([225, 225, 225, 255]));
                }
            }
        }
        let e = loc
            .locate(&Frame::from_rgba(&img), None)
            .expect_err("tires hidden");
        match (hidden, &e) {
            (4, Error::NoContrast { .. }) => {}
            (_, Error::TooFewTires { found }) => assert_eq!(*found, 4 - hidden),
            _ => panic!("{hidden} hidden: {e}"),
        }
    }
}

#[test]
fn distorted_lens_is_undone() {
    // The ray caster draws through the lens model; the locator undistorts the keypoints.
    let camera = Camera {
        distortion: controller::camera::Distortion {
            k1: -0.12,
            k2: 0.03,
            p1: 0.0006,
            p2: -0.0004,
            k3: 0.0,
        },
        ..Camera::default()
    };
    let mut loc = Locator::new(
        camera,
        GearGeometry::default(),
        VisionConfig::default(),
        PoseConfig::default(),
    )
    .expect("valid");
    let truth = GearPose {
        position_mm: DVec3::new(410.0, 8.0, -104.0),
        roll_deg: 3.0,
        pitch_deg: -4.0,
        yaw_deg: 6.0,
    };
    let (kp, dp, da) = check(&mut loc, &truth);
    assert!(
        kp < 0.5 && dp < 0.5 && da < 0.2,
        "{kp:.3} px, {dp:.3} mm, {da:.3} deg"
    );
}

/// A uniform draw in ±`half`.
fn within(rng: &mut ChaCha8Rng, half: f64) -> f64 {
    rng.random_range(-half..half)
}

#[test]
fn random_motion_range_poses_are_located_from_scratch_and_tracking() {
    // The acceptance: 200 random poses over the motion range (rest ± 30 mm in X
    // and Y, ± 19 mm in Z, ± 10° per angle; another seed than `vision_ranges`'s 11): at
    // least 198 within the paper's 1.5 mm and 0.5° (Fig. 15), none returned further off
    // than 3 mm or 1°; tracking from a prior off by up to 5 mm and 2° per component.
    let mut loc = locator();
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let rest = DVec3::new(400.0, 0.0, -111.2);
    let (mut right, mut worst_mm, mut worst_deg) = ([0usize; 2], 0.0f64, 0.0f64);
    for _ in 0..200 {
        let truth = GearPose {
            position_mm: rest
                + DVec3::new(
                    within(&mut rng, 30.0),
                    within(&mut rng, 30.0),
                    within(&mut rng, 19.0),
                ),
            roll_deg: within(&mut rng, 10.0),
            pitch_deg: within(&mut rng, 10.0),
            yaw_deg: within(&mut rng, 10.0),
        };
        let prior = GearPose {
            position_mm: truth.position_mm
                + DVec3::new(
                    within(&mut rng, 5.0),
                    within(&mut rng, 5.0),
                    within(&mut rng, 5.0),
                ),
            roll_deg: truth.roll_deg + within(&mut rng, 2.0),
            pitch_deg: truth.pitch_deg + within(&mut rng, 2.0),
            yaw_deg: truth.yaw_deg + within(&mut rng, 2.0),
        };
        let img = SyntheticFrame::default()
            .draw(loc.camera(), loc.gear(), &truth)
            .expect("draws");
        let frame = Frame::from_rgba(&img);
        for (k, p) in [None, Some(&prior)].into_iter().enumerate() {
            let hints = Hints {
                prior: p,
                ..Hints::default()
            };
            if let Ok(l) = loc.locate_with(&frame, &hints) {
                let (dp, da) = l.pose().error_to(&truth);
                worst_mm = worst_mm.max(dp);
                worst_deg = worst_deg.max(da);
                right[k] += usize::from(dp < 1.5 && da < 0.5);
            }
        }
    }
    eprintln!("right {right:?} of 200; worst returned {worst_mm:.3} mm {worst_deg:.3}°");
    assert!(right[0] >= 198, "from scratch: {} of 200", right[0]);
    assert!(right[1] >= 198, "tracking: {} of 200", right[1]);
    assert!(
        worst_mm < 3.0 && worst_deg < 1.0,
        "{worst_mm} mm {worst_deg}°"
    );
}

#[test]
fn a_wall_over_half_the_rear_tires_is_masked_or_refused_never_misread() {
    // The chaser's front wall (mid grey) rising over the lower half of both rear tires.
    let mut loc = locator();
    let truth = GearPose {
        position_mm: DVec3::new(405.0, 6.0, -108.0),
        roll_deg: 3.0,
        pitch_deg: -2.0,
        yaw_deg: 4.0,
    };
    let mut img = SyntheticFrame::default()
        .draw(loc.camera(), loc.gear(), &truth)
        .expect("draws");
    let cents = refine::silhouette_centroids(loc.camera(), loc.gear(), &truth).expect("projects");
    let cut = 0.5 * (cents[2].y + cents[3].y);
    for (_, y, p) in img.enumerate_pixels_mut() {
        if f64::from(y) + 0.5 > cut {
            *p = image::Rgba([120, 120, 120, 255]);
        }
    }
    let frame = Frame::from_rgba(&img);
    // Told where its body is: fitted from the visible outline.
    let wall = Occluder {
        polygon_px: vec![
            DVec2::new(-10.0, cut),
            DVec2::new(1290.0, cut),
            DVec2::new(1290.0, 1100.0),
            DVec2::new(-10.0, 1100.0),
        ],
    };
    for prior in [None, Some(&truth)] {
        let hints = Hints {
            prior,
            occluders: std::slice::from_ref(&wall),
            ..Hints::default()
        };
        let l = loc
            .locate_with(&frame, &hints)
            .expect("located with the mask");
        let (dp, da) = l.pose().error_to(&truth);
        assert!(dp < 1.5 && da < 0.5, "{:?}: {dp} mm {da}°", l.method);
        let fit = l.fit.expect("fitted");
        assert!(
            fit.tire_samples[2] > 0 && fit.tire_samples[3] > 0,
            "{fit:?}"
        );
    }
    // Not told: right, or refused with a reason; never a wrong pose.
    match loc.locate(&frame, None) {
        Ok(l) => {
            let (dp, da) = l.pose().error_to(&truth);
            assert!(dp < 1.5 && da < 0.5, "a wrong pose: {dp} mm {da}°");
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

#[test]
fn a_gear_seen_from_above_keeps_its_labels_when_tracked() {
    // Pitched 20°, the gear's plane is seen from above (at rest the camera sees it from
    // 15.5° below). The tire-only outline cannot tell the pose from its half-turn twin:
    // tracking keeps the one nearer its prior; from scratch the one seen from below.
    let mut loc = locator();
    let truth = GearPose {
        position_mm: DVec3::new(400.0, 0.0, -111.2),
        pitch_deg: 20.0,
        ..GearPose::default()
    };
    assert!(controller::pose::fit::view_elevation_deg(&truth) < 0.0);
    let img = SyntheticFrame::default()
        .draw(loc.camera(), loc.gear(), &truth)
        .expect("draws");
    let frame = Frame::from_rgba(&img);
    let prior = GearPose {
        position_mm: truth.position_mm + DVec3::new(2.0, 1.0, -1.0),
        pitch_deg: 19.0,
        ..truth
    };
    let tracked = loc
        .locate_with(
            &frame,
            &Hints {
                prior: Some(&prior),
                ..Hints::default()
            },
        )
        .expect("tracked");
    let (dp, da) = tracked.pose().error_to(&truth);
    assert!(dp < 1.5 && da < 0.5, "tracked: {dp} mm {da}°");
    if let Ok(cold) = loc.locate(&frame, None) {
        let twin = controller::pose::fit::twin(&truth);
        let (dp, da) = cold.pose().error_to(&twin);
        assert!(
            dp < 1.5 && da < 0.5,
            "from scratch, not the twin: {dp} mm {da}°"
        );
    }
}
