//! A partial frame (only the region the tracker says it reads) never changes a result:
//! tracking on it gives exactly what tracking on the whole frame gives, or it says
//! `FrameIncomplete`; from scratch it always says `FrameIncomplete`.

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::locate::Hints;
use controller::pose::PoseConfig;
use controller::synthetic::SyntheticFrame;
use controller::vision::{Frame, PixelRect, VisionConfig};
use controller::{Error, Locator};
use glam::DVec3;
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

fn random_pose(rng: &mut ChaCha8Rng) -> GearPose {
    GearPose {
        position_mm: DVec3::new(400.0, 0.0, -111.2)
            + DVec3::new(
                rng.random_range(-20.0..20.0),
                rng.random_range(-20.0..20.0),
                rng.random_range(-20.0..20.0),
            ),
        roll_deg: rng.random_range(-10.0..10.0),
        pitch_deg: rng.random_range(-10.0..10.0),
        yaw_deg: rng.random_range(-10.0..10.0),
    }
}

/// `pose` moved by up to `mm` per axis and `deg` per angle.
fn nudged(rng: &mut ChaCha8Rng, pose: &GearPose, mm: f64, deg: f64) -> GearPose {
    GearPose {
        position_mm: pose.position_mm
            + DVec3::new(
                rng.random_range(-mm..mm),
                rng.random_range(-mm..mm),
                rng.random_range(-mm..mm),
            ),
        roll_deg: pose.roll_deg + rng.random_range(-deg..deg),
        pitch_deg: pose.pitch_deg + rng.random_range(-deg..deg),
        yaw_deg: pose.yaw_deg + rng.random_range(-deg..deg),
    }
}

#[test]
fn tracking_in_its_region_is_tracking_on_the_whole_frame() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let mut loc = locator();
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let draw = SyntheticFrame {
        supersample: 2,
        ..SyntheticFrame::default()
    };
    let (mut same, mut refused, mut covered) = (0, 0, 0.0);
    for _ in 0..24 {
        let truth = random_pose(&mut rng);
        let img = draw.draw(&cam, &gear, &truth).expect("drawn");
        let whole = Frame::from_rgba(&img);
        // A prior as far off as a prediction over one frame period.
        let prior = nudged(&mut rng, &truth, 4.0, 1.5);
        let hints = Hints {
            prior: Some(&prior),
            ..Hints::default()
        };
        let region = loc.tracking_region(&prior).expect("a region");
        assert!(!region.is_empty() && region.len() <= 4);
        covered += region.iter().map(PixelRect::area).sum::<u64>() as f64
            / (f64::from(cam.width_px) * f64::from(cam.height_px));
        let full = loc.locate_with(&whole, &hints);
        match loc.locate_with(&whole.with_coverage(&region), &hints) {
            Ok(part) => {
                assert_eq!(Ok(&part), full.as_ref(), "{truth:?} from {prior:?}");
                same += 1;
            }
            Err(Error::FrameIncomplete) => refused += 1,
            Err(e) => panic!("a partial frame gave another error: {e}"),
        }
        // A region too small for the fit: never another answer.
        let small = [region[0]];
        match loc.locate_with(&whole.with_coverage(&small), &hints) {
            Ok(part) => assert_eq!(Ok(&part), full.as_ref()),
            Err(e) => assert_eq!(e, Error::FrameIncomplete),
        }
    }
    eprintln!(
        "{same} tracked alike on the region, {refused} asked for the whole frame; the region \
         is {:.1} % of the frame on average",
        100.0 * covered / 24.0
    );
    // The region is what tracking reads: nearly every frame tracks inside it.
    assert!(same >= 22, "{same} of 24");
    assert!(covered / 24.0 < 0.5, "{covered}");
}

#[test]
fn from_scratch_a_partial_frame_is_refused_as_incomplete() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let mut loc = locator();
    let truth = GearPose {
        position_mm: DVec3::new(400.0, 0.0, -111.2),
        ..GearPose::default()
    };
    let img = SyntheticFrame::default()
        .draw(&cam, &gear, &truth)
        .expect("drawn");
    let all = [PixelRect {
        x0: 0,
        y0: 0,
        x1: cam.width_px,
        y1: cam.height_px,
    }];
    let frame = Frame::from_rgba(&img).with_coverage(&all);
    assert_eq!(loc.locate(&frame, None), Err(Error::FrameIncomplete));
    // A prior far off (a lost track) falls back to the search from scratch: refused too.
    let lost = GearPose {
        position_mm: truth.position_mm + DVec3::new(0.0, 80.0, 0.0),
        ..truth
    };
    let region = loc.tracking_region(&lost).expect("a region");
    let hints = Hints {
        prior: Some(&lost),
        ..Hints::default()
    };
    assert_eq!(
        loc.locate_with(&Frame::from_rgba(&img).with_coverage(&region), &hints),
        Err(Error::FrameIncomplete)
    );
    // The whole frame still locates it.
    assert!(loc.locate(&Frame::from_rgba(&img), None).is_ok());
}
