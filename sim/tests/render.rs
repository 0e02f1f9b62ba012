//! The wgpu renderer against the controller's camera model, its CPU ray caster and its
//! vision, on whatever adapter the environment gives (Mesa llvmpipe through EGL here and
//! in CI). One renderer is shared by every test: a device per test would only add
//! start-up time.

use std::sync::{Mutex, MutexGuard, OnceLock};

use controller::Locator;
use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::pose::{PoseConfig, refine};
use controller::synthetic::SyntheticFrame;
use controller::vision::{Frame, VisionConfig};
use glam::{DVec2, DVec3};
use image::RgbaImage;
use sim::render::Renderer;

const REST: DVec3 = DVec3::new(400.0, 0.0, -111.2);

fn renderer() -> MutexGuard<'static, Renderer> {
    static R: OnceLock<Mutex<Renderer>> = OnceLock::new();
    shared(&R, u32::MAX)
}

/// A renderer without anti-aliasing: each pixel's class is that of its centre.
fn aliased_renderer() -> MutexGuard<'static, Renderer> {
    static R: OnceLock<Mutex<Renderer>> = OnceLock::new();
    shared(&R, 1)
}

fn shared(
    cell: &'static OnceLock<Mutex<Renderer>>,
    max_samples: u32,
) -> MutexGuard<'static, Renderer> {
    cell.get_or_init(|| {
        let cam = Camera::default();
        let r = Renderer::with_max_samples(cam.width_px, cam.height_px, max_samples)
            .unwrap_or_else(|e| panic!("{e}"));
        let i = r.adapter_info();
        eprintln!(
            "adapter: {} ({:?}, {} {}), {} samples per pixel",
            i.name,
            i.backend,
            i.driver,
            i.driver_info,
            r.samples()
        );
        Mutex::new(r)
    })
    .lock()
    .unwrap_or_else(|e| e.into_inner())
}

fn render(pose: &GearPose) -> RgbaImage {
    renderer()
        .render_gear(&Camera::default(), &GearGeometry::default(), pose)
        .unwrap_or_else(|e| panic!("{pose:?}: {e}"))
}

fn at(offset: DVec3, roll: f64, pitch: f64, yaw: f64) -> GearPose {
    GearPose {
        position_mm: REST + offset,
        roll_deg: roll,
        pitch_deg: pitch,
        yaw_deg: yaw,
    }
}

fn poses() -> Vec<GearPose> {
    vec![
        at(DVec3::ZERO, 0.0, 0.0, 0.0),
        at(DVec3::ZERO, 0.0, 0.0, 10.0),
        at(DVec3::ZERO, 0.0, 0.0, -10.0),
        at(DVec3::ZERO, 8.0, 0.0, 0.0),
        at(DVec3::ZERO, -8.0, 0.0, 0.0),
        at(DVec3::ZERO, 0.0, 8.0, 0.0),
        at(DVec3::ZERO, 0.0, -8.0, 0.0),
        at(DVec3::new(12.0, -10.0, 6.0), 4.0, -3.0, 5.0),
    ]
}

fn dark(p: &image::Rgba<u8>) -> bool {
    p.0[0] < 128
}

/// Grey of the rendered ceiling: the brightest pixel.
fn background(img: &RgbaImage) -> u8 {
    img.pixels().map(|p| p.0[0]).max().unwrap_or(255)
}

/// The blobs of pixels darker than the ceiling (4-connected, any pixel at least 3 %
/// covered), largest first: (pixel count, coverage-weighted centroid). The coverage of a
/// pixel is its darkening over that of the brightest rubber (albedo 0.12, fully lit),
/// clamped to 1, so the anti-aliased edges count by how much of them the tire covers.
fn blobs(img: &RgbaImage) -> Vec<(usize, DVec2)> {
    let (w, h) = img.dimensions();
    let bg = f64::from(background(img));
    let rubber = 0.12 * 255.0;
    let weight = |v: u8| ((bg - f64::from(v)) / (bg - rubber)).clamp(0.0, 1.0);
    let member = |x: u32, y: u32| weight(img.get_pixel(x, y).0[0]) >= 0.03;
    let mut seen = vec![false; (w * h) as usize];
    let mut out = Vec::new();
    for y0 in 0..h {
        for x0 in 0..w {
            let k0 = (y0 * w + x0) as usize;
            if seen[k0] || !member(x0, y0) {
                continue;
            }
            seen[k0] = true;
            let mut stack = vec![(x0, y0)];
            let (mut n, mut mass, mut sum) = (0usize, 0.0, DVec2::ZERO);
            while let Some((x, y)) = stack.pop() {
                let wt = weight(img.get_pixel(x, y).0[0]);
                n += 1;
                mass += wt;
                sum += wt * DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
                let mut visit = |x: u32, y: u32| {
                    let k = (y * w + x) as usize;
                    if !seen[k] && member(x, y) {
                        seen[k] = true;
                        stack.push((x, y));
                    }
                };
                if x > 0 {
                    visit(x - 1, y);
                }
                if x + 1 < w {
                    visit(x + 1, y);
                }
                if y > 0 {
                    visit(x, y - 1);
                }
                if y + 1 < h {
                    visit(x, y + 1);
                }
            }
            out.push((n, sum / mass));
        }
    }
    out.sort_by_key(|b| std::cmp::Reverse(b.0));
    out
}

#[test]
fn silhouette_centroids_match_the_camera_model() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let (mut worst, mut checked) = (0.0f64, 0);
    for pose in poses() {
        // Where two silhouettes touch they are one blob; those poses measure nothing here.
        if !refine::tires_apart(&cam, &gear, &pose, 2.0).expect("projects") {
            continue;
        }
        checked += 1;
        let img = render(&pose);
        let want = refine::silhouette_centroids(&cam, &gear, &pose).expect("projects");
        let got = blobs(&img);
        assert!(got.len() >= 4, "{pose:?}: {} blobs", got.len());
        assert!(
            got[4..].iter().all(|b| b.0 < 5),
            "{pose:?}: stray blobs {got:?}"
        );
        for w in want {
            let d = got[..4]
                .iter()
                .map(|b| b.1.distance(w))
                .fold(f64::INFINITY, f64::min);
            assert!(
                d < 0.3,
                "{pose:?}: centroid {w} is {d} px from the rendered one"
            );
            worst = worst.max(d);
        }
    }
    eprintln!("worst centroid offset over {checked} poses: {worst:.4} px");
    assert!(
        checked >= 5,
        "only {checked} poses with four separate blobs"
    );
}

#[test]
fn agrees_with_the_cpu_ray_caster() {
    // Without anti-aliasing a pixel is dark when its centre is inside a tire; the ray
    // caster's pixel is dark when more than about half its 4×4 rays hit one. They can
    // differ only along the outlines. (With 4× MSAA a half-covered pixel's class is a coin
    // toss of the sample pattern, which would measure the pattern, not the geometry.)
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    for pose in [poses()[0], poses()[1], poses()[7]] {
        let gpu = aliased_renderer()
            .render_gear(&cam, &gear, &pose)
            .unwrap_or_else(|e| panic!("{pose:?}: {e}"));
        let cpu = SyntheticFrame::default()
            .draw(&cam, &gear, &pose)
            .expect("draws");
        let (mut area, mut differ) = (0usize, 0usize);
        for (a, b) in gpu.pixels().zip(cpu.pixels()) {
            let cpu_dark = b.0[0] < 130;
            area += usize::from(cpu_dark);
            differ += usize::from(dark(a) != cpu_dark);
        }
        let frac = differ as f64 / area as f64;
        eprintln!(
            "{pose:?}: {differ} of {area} tire pixels differ ({:.3} %)",
            100.0 * frac
        );
        assert!(area > 10_000, "{pose:?}: the tires cover only {area} px");
        assert!(frac < 0.005, "{pose:?}: {differ} of {area} px differ");
    }
}

#[test]
fn locator_recovers_the_pose_from_rendered_frames() {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let mut loc =
        Locator::new(cam, gear, VisionConfig::default(), PoseConfig::default()).expect("valid");
    for pose in poses() {
        let img = render(&pose);
        let got = loc
            .locate(&Frame::from_rgba(&img), None)
            .unwrap_or_else(|e| panic!("{pose:?}: {e}"));
        let (dp, da) = got.pose().error_to(&pose);
        eprintln!("{pose:?}: {dp:.3} mm, {da:.3}°");
        assert!(dp < 1.5 && da < 0.5, "{pose:?}: {dp} mm, {da}°");
    }
}

#[test]
fn renders_are_repeatable() {
    let [a, b] = [poses()[7], poses()[3]];
    let first = render(&a);
    let _ = render(&b);
    let again = render(&a);
    assert!(
        first.as_raw() == again.as_raw(),
        "two renders of {a:?} differ"
    );
}

#[test]
fn a_camera_of_another_size_is_refused() {
    let cam = Camera {
        width_px: 640,
        ..Camera::default()
    };
    let err = renderer()
        .render_gear(
            &cam,
            &GearGeometry::default(),
            &at(DVec3::ZERO, 0.0, 0.0, 0.0),
        )
        .expect_err("size mismatch");
    assert!(err.to_string().contains("640"), "{err}");
}

#[test]
fn overlapping_tires_in_rendered_frames_are_located() {
    // Poses where a front tire's image touches (within 3 px) or overlaps a rear one's
    // (refused before the outline fit): from scratch and tracking from a prior 3 mm and 1° off, on wgpu's frames.
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let mut loc =
        Locator::new(cam, gear, VisionConfig::default(), PoseConfig::default()).expect("valid");
    for pose in [
        at(DVec3::ZERO, 28.0, 0.0, 0.0),
        at(DVec3::ZERO, -28.0, 0.0, 0.0),
        at(DVec3::new(24.0, 24.4, -5.7), -1.8, 9.2, -1.5),
        at(DVec3::new(17.0, -4.8, -14.2), 10.0, 6.1, 8.0),
    ] {
        assert!(
            !refine::tires_apart(&cam, &gear, &pose, 3.0).expect("projects"),
            "{pose:?}: the tires' images stand apart, the case is not tested"
        );
        let img = render(&pose);
        let frame = Frame::from_rgba(&img);
        let prior = GearPose {
            position_mm: pose.position_mm + DVec3::new(3.0, -2.0, 2.0),
            roll_deg: pose.roll_deg + 1.0,
            ..pose
        };
        for p in [None, Some(&prior)] {
            let hints = controller::locate::Hints {
                prior: p,
                ..Default::default()
            };
            let got = loc
                .locate_with(&frame, &hints)
                .unwrap_or_else(|e| panic!("{pose:?} (prior {}): {e}", p.is_some()));
            let (dp, da) = got.pose().error_to(&pose);
            eprintln!("{pose:?} {:?}: {dp:.3} mm, {da:.3}°", got.method);
            assert!(dp < 1.5 && da < 0.5, "{pose:?}: {dp} mm, {da}°");
        }
    }
}
