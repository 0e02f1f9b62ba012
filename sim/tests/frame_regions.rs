//! Camera frames drawn only inside the region the controller will read (a scissor
//! rectangle, cleared there alone): the same pixels there as the whole frame's, through
//! the renderer and through the camera effects.

use controller::vision::PixelRect;
use sim::frames::{FrameSource, ViewKind};
use sim::render::{Renderer, TestbedStyle, View};

// The end-to-end tests' helpers (`docksim_tests`), one file for both packages.
#[allow(dead_code)]
#[path = "../../tests/src/lib.rs"]
mod support;
use support::scene;

/// Rectangles of the 1280 × 1024 frame: over the front tires, over a rear tire, one
/// reaching the frame's right and bottom edges, and one of a single pixel.
fn regions() -> Vec<Vec<PixelRect>> {
    let r = |x0, y0, x1, y1| PixelRect { x0, y0, x1, y1 };
    vec![
        vec![r(430, 280, 840, 600)],
        vec![r(330, 560, 450, 760), r(830, 560, 960, 760)],
        vec![r(1000, 700, 1280, 1024)],
        vec![r(640, 512, 641, 513)],
    ]
}

/// `Renderer::render_in` with a region draws, inside it, the whole frame's pixels, and
/// leaves the background colour outside (nothing else is drawn or read there), for a
/// shaded camera frame on its grey background, single- and multisampled, with other
/// frames drawn in between (the target is loaded, not cleared, outside the region).
#[test]
fn a_camera_frame_drawn_in_a_region_is_the_whole_frame_there() {
    for samples in [1, 4] {
        let mut s = scene("z-motion.json");
        s.render.samples = samples;
        let tb = s.testbed().expect("testbed");
        let view = View::camera(&s.camera);
        let mut r = Renderer::with_max_samples(s.camera.width_px, s.camera.height_px, samples)
            .expect("renderer");
        assert_eq!(r.samples(), samples, "the adapter draws {samples} samples");
        let style = TestbedStyle::default();
        let draw = r
            .testbed_draw_list(&tb, &view, &style, 0.0, &[])
            .expect("draw list");
        let whole = r.render(&view.intrinsics, &draw).expect("whole");
        // The background as the 8-bit target stores it.
        let b = draw.background.map(|c| (c * 255.0).round() as u8);
        let bg = [b[0], b[1], b[2], 255];
        let shaded = whole.pixels().filter(|p| p.0 != bg).count();
        assert!(
            shaded > 100_000,
            "{shaded} pixels drawn over the background"
        );
        // Another picture (the overview: other colours, other depths) drawn before each
        // region, so that what the region's clear leaves out would show.
        let overview = View::overview(&s.camera, glam::DVec3::new(400.0, 0.0, 0.0));
        let other = r
            .testbed_draw_list(&tb, &overview, &style, 0.0, &[])
            .expect("overview");
        for rects in regions() {
            for rect in rects {
                r.render(&overview.intrinsics, &other).expect("overview");
                let part = r
                    .render_in(&view.intrinsics, &draw, Some(rect))
                    .expect("in a region");
                for (x, y, p) in part.enumerate_pixels() {
                    let inside = (rect.x0..rect.x1).contains(&x) && (rect.y0..rect.y1).contains(&y);
                    let want = if inside { whole.get_pixel(x, y).0 } else { bg };
                    assert_eq!(
                        p.0, want,
                        "{samples} samples, {rect:?}: pixel ({x}, {y}) inside: {inside}"
                    );
                }
            }
        }
    }
}

/// A frame developed from its draw lists inside a region (`FrameSource::develop_draws`:
/// drawn in the region's bounding rectangle, then the noise and gain there alone) is the
/// whole developed frame in the region, and a frame the effects cannot develop in part
/// (a lens distortion) is drawn and developed whole.
#[test]
fn a_frame_developed_in_a_region_from_its_draw_lists_is_the_whole_frame_there() {
    let mut s = scene("z-motion.json");
    s.noise.pixel_sigma = 1.5;
    s.noise.gain = 1.1;
    let tb = s.testbed().expect("testbed");
    let mut source = FrameSource::new(&s, ViewKind::Camera).expect("frame source");
    let draws = source.capture_draws(&tb).expect("draw lists");
    let seed = 77;
    let whole = source.develop_draws(&draws, seed, None).expect("whole");
    assert!(whole.coverage.is_none());
    assert_eq!(whole.image, source.frame(&tb, seed).expect("frame"));
    for rects in regions() {
        let part = source
            .develop_draws(&draws, seed, Some(rects.clone()))
            .expect("in part");
        assert_eq!(part.coverage.as_ref(), Some(&rects), "developed in part");
        for (x, y, p) in part.image.enumerate_pixels() {
            let inside = rects
                .iter()
                .any(|r| (r.x0..r.x1).contains(&x) && (r.y0..r.y1).contains(&y));
            if inside {
                assert_eq!(p, whole.image.get_pixel(x, y), "{rects:?}: ({x}, {y})");
            } else {
                assert_eq!(p.0, [0; 4], "{rects:?}: ({x}, {y}) is left undeveloped");
            }
        }
    }
    // With a lens the effects need every source pixel: the frame is whole.
    let mut lens = s.clone();
    lens.camera.distortion.k1 = -0.1;
    let mut source = FrameSource::new(&lens, ViewKind::Camera).expect("frame source");
    let draws = source.capture_draws(&tb).expect("draw lists");
    let full = source.develop_draws(&draws, seed, None).expect("whole");
    let dev = source
        .develop_draws(&draws, seed, Some(regions()[0].clone()))
        .expect("asked in part");
    assert!(
        dev.coverage.is_none(),
        "a distorted frame is developed whole"
    );
    assert_eq!(dev.image, full.image);
}

/// Frames developed in part into the buffers of the frames before them
/// (`FrameSource::recycle`: the image and the sub-frame reset inside the last region
/// alone) are the frames a fresh source makes, byte for byte, image and sub-frame, through
/// regions that do and do not overlap the last one and a whole frame between them.
#[test]
fn frames_made_into_recycled_buffers_are_fresh_frames() {
    let mut s = scene("z-motion.json");
    s.noise.pixel_sigma = 1.5;
    let tb = s.testbed().expect("testbed");
    let mut recycling = FrameSource::new(&s, ViewKind::Camera).expect("frame source");
    let mut fresh = FrameSource::new(&s, ViewKind::Camera).expect("frame source");
    let draws = recycling.capture_draws(&tb).expect("draw lists");
    let fresh_draws = fresh.capture_draws(&tb).expect("draw lists");
    let mut order: Vec<Option<Vec<PixelRect>>> = regions().into_iter().map(Some).collect();
    order.insert(2, None);
    order.extend(regions().into_iter().rev().map(Some));
    let mut recycled = 0;
    for (k, region) in order.into_iter().enumerate() {
        let seed = 5 + k as u64;
        let want = fresh
            .develop_draws(&fresh_draws, seed, region.clone())
            .expect("fresh");
        let got = recycling
            .develop_draws(&draws, seed, region.clone())
            .expect("recycled");
        assert_eq!(got.coverage, want.coverage, "frame {k}");
        assert!(got.image == want.image, "frame {k} ({region:?}): the image");
        assert!(
            got.subframes == want.subframes,
            "frame {k} ({region:?}): the sub-frame"
        );
        recycled += usize::from(got.coverage.is_some());
        recycling.recycle(got, &draws);
    }
    assert!(recycled >= 8, "{recycled} partial frames");
}
