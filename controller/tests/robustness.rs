//! Bad frames never panic and never yield a NaN: random pixels, random blobs, degenerate
//! sizes, flat frames.

use controller::camera::Camera;
use controller::gear::GearGeometry;
use controller::pose::PoseConfig;
use controller::vision::{Frame, PixelFormat, VisionConfig};
use controller::{Error, Locator};
use proptest::prelude::*;

fn locator(w: u32, h: u32) -> Locator {
    let camera = Camera {
        width_px: w,
        height_px: h,
        fx_px: 1.0 * w as f64,
        fy_px: 1.0 * w as f64,
        cx_px: w as f64 / 2.0,
        cy_px: h as f64 / 2.0,
        ..Camera::default()
    };
    let vision = VisionConfig {
        min_tire_size_px: 8.0,
        ..VisionConfig::default()
    };
    Locator::new(
        camera,
        GearGeometry::default(),
        vision,
        PoseConfig::default(),
    )
    .expect("valid")
}

fn check(w: u32, h: u32, data: &[u8], format: PixelFormat) -> Result<(), TestCaseError> {
    let frame = Frame::new(w, h, format, data).expect("sized");
    match locator(w, h).locate(&frame, None) {
        Ok(loc) => {
            prop_assert!(loc.pose().is_finite());
            prop_assert!(loc.keypoints_px.iter().all(|k| k.is_finite()));
        }
        Err(e) => prop_assert!(!e.to_string().is_empty()),
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn random_noise_frames(w in 16u32..200, h in 16u32..200, seed in any::<u64>()) {
        let mut s = seed | 1;
        let data: Vec<u8> = (0..w * h).map(|_| { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s as u8 }).collect();
        check(w, h, &data, PixelFormat::Gray8)?;
    }

    #[test]
    fn random_dark_rectangles(w in 64u32..320, h in 64u32..320,
        rects in prop::collection::vec((0u32..320, 0u32..320, 4u32..120, 4u32..120, 0u8..80), 0..9)) {
        let mut data = vec![220u8; (w * h * 3) as usize];
        for (x, y, rw, rh, v) in rects {
            for yy in y.min(h)..(y + rh).min(h) {
                for xx in x.min(w)..(x + rw).min(w) {
                    let i = ((yy * w + xx) * 3) as usize;
                    data[i..i + 3].copy_from_slice(&[v, v, v]);
                }
            }
        }
        check(w, h, &data, PixelFormat::Rgb8)?;
    }
}

#[test]
fn flat_frames_are_no_target() {
    let (w, h) = (1280u32, 1024u32);
    let mut loc = Locator::new(
        Camera::default(),
        GearGeometry::default(),
        VisionConfig::default(),
        PoseConfig::default(),
    )
    .expect("valid");
    for v in [0u8, 255, 128] {
        let data = vec![v; (w * h) as usize];
        let e = loc.locate(
            &Frame::new(w, h, PixelFormat::Gray8, &data).expect("sized"),
            None,
        );
        assert!(matches!(e, Err(Error::NoContrast { .. })), "{v}: {e:?}");
    }
}

#[test]
fn tiny_and_mismatched_frames_are_errors() {
    let mut loc = locator(1280, 1024);
    let px = [0u8; 4];
    let e = loc.locate(
        &Frame::new(1, 1, PixelFormat::Rgba8, &px).expect("sized"),
        None,
    );
    assert!(matches!(e, Err(Error::BadFrame(_))), "{e:?}");
    let camera = Camera {
        width_px: 8,
        height_px: 8,
        cx_px: 4.0,
        cy_px: 4.0,
        ..Camera::default()
    };
    let e = Locator::new(
        camera,
        GearGeometry::default(),
        VisionConfig::default(),
        PoseConfig::default(),
    )
    .expect_err("an 8×8 camera is refused");
    assert!(e.to_string().contains("camera.width_px"), "{e}");
    // A 16×16 camera is valid but its frames are too small for the vision grid.
    let mut small = locator(16, 16);
    let data = [0u8; 256];
    let e = small.locate(
        &Frame::new(16, 16, PixelFormat::Gray8, &data).expect("sized"),
        None,
    );
    assert!(matches!(e, Err(Error::BadFrame(_))), "{e:?}");
}
