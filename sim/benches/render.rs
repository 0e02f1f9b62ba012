//! The renderer's cost on the adapter the environment gives (llvmpipe through EGL here):
//! one 1280×1024 frame of the gear scene (ceiling and four tires, anti-aliased) rendered
//! and read back, and the baseline of an empty frame (clear + readback only).
//! `cargo bench -p sim --bench render`.
use std::hint::black_box;

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use criterion::{Criterion, criterion_group, criterion_main};
use glam::{DVec3, dvec3};
use sim::render::{DrawList, Light, Renderer};

fn render(c: &mut Criterion) {
    let cam = Camera::default();
    let gear = GearGeometry::default();
    let pose = GearPose {
        position_mm: dvec3(400.0, 0.0, -111.2),
        ..GearPose::default()
    };
    let mut r = match Renderer::new(cam.width_px, cam.height_px) {
        Ok(r) => r,
        Err(e) => panic!("{e}"),
    };
    let info = r.adapter_info();
    eprintln!(
        "adapter: {} ({:?}), {} samples per pixel",
        info.name,
        info.backend,
        r.samples()
    );
    let empty = DrawList {
        instances: Vec::new(),
        light: Light {
            to_light_cam: DVec3::Z,
            ambient: 1.0,
            diffuse: 0.0,
            colour: [1.0; 3],
        },
        background: [0.87; 3],
    };
    let mut g = c.benchmark_group("render");
    g.sample_size(20);
    g.bench_function("clear_readback_1280x1024", |b| {
        b.iter(|| black_box(r.render(&cam, &empty)).is_ok())
    });
    g.bench_function("gear_readback_1280x1024", |b| {
        b.iter(|| black_box(r.render_gear(&cam, &gear, black_box(&pose))).is_ok())
    });
    // Without anti-aliasing: what MSAA costs.
    let mut r1 = match Renderer::with_max_samples(cam.width_px, cam.height_px, 1) {
        Ok(r) => r,
        Err(e) => panic!("{e}"),
    };
    g.bench_function("clear_readback_1280x1024_noaa", |b| {
        b.iter(|| black_box(r1.render(&cam, &empty)).is_ok())
    });
    g.bench_function("gear_readback_1280x1024_noaa", |b| {
        b.iter(|| black_box(r1.render_gear(&cam, &gear, black_box(&pose))).is_ok())
    });
    g.finish();
}

/// The testbed: one camera frame of the whole testbed (every collider, the rods) through
/// `FrameSource` (effects off), a label pass, a dataset frame's label stage, and placing
/// the testbed for a dataset frame.
fn testbed(c: &mut Criterion) {
    // The scene of the checkout the bench was built in, else `scenes/` of the folder it
    // runs in (a bench binary carried to another machine, `sim/benches/gpu-compare.sh`).
    let built = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenes/z-motion.json"
    ));
    let here = std::path::Path::new("scenes/z-motion.json");
    let scene = match sim::Scene::load(if built.exists() { built } else { here }) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let tb = match scene.testbed() {
        Ok(t) => t,
        Err(e) => panic!("{e}"),
    };
    let mut source = match sim::frames::FrameSource::new(&scene, sim::frames::ViewKind::Camera) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let view = sim::render::View::camera(&scene.camera);
    let mut g = c.benchmark_group("testbed");
    g.sample_size(20);
    g.bench_function("camera_frame_1280x1024", |b| {
        b.iter(|| black_box(source.frame(&tb, 1)).is_ok())
    });
    // As a tracking episode draws it (`FrameSource::develop_draws`): the draw list kept,
    // drawn and read back only inside the box of the region the controller reads at the
    // gear's pose (`Locator::tracking_region`), with the scene's noise on so that the
    // effects develop that region alone (the noise is part of the cost here).
    let mut noisy = scene.clone();
    noisy.noise.pixel_sigma = 1.5;
    let mut tracking = match sim::frames::FrameSource::new(&noisy, sim::frames::ViewKind::Camera) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let locator = match controller::Locator::new(scene.camera, scene.gear, scene.vision, scene.pose)
    {
        Ok(l) => l,
        Err(e) => panic!("{e}"),
    };
    let region = locator.tracking_region(&tb.gear_pose());
    if let Some(rects) = &region {
        let px: u64 = rects.iter().map(controller::vision::PixelRect::area).sum();
        eprintln!(
            "tracking region: {} rectangles, {:.1} % of the frame",
            rects.len(),
            100.0 * px as f64 / f64::from(scene.camera.width_px * scene.camera.height_px)
        );
    }
    let draws = match tracking.capture_draws(&tb) {
        Ok(d) => d,
        Err(e) => panic!("{e}"),
    };
    g.bench_function("camera_frame_developed_whole_1280x1024", |b| {
        b.iter(|| black_box(tracking.develop_draws(&draws, 1, None)).is_ok())
    });
    g.bench_function("camera_frame_in_tracking_region_1280x1024", |b| {
        b.iter(|| black_box(tracking.develop_draws(&draws, 1, region.clone())).is_ok())
    });
    g.bench_function("label_pass_1280x1024", |b| {
        b.iter(|| black_box(source.label_pass(&tb, &view, true)).is_ok())
    });
    // As `docksim dataset` draws it: only inside the tires' region.
    let solids = match source.solids(&tb, &view) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let region =
        sim::render::raycast::tire_region(&solids, &view.intrinsics, sim::render::device::NEAR_MM);
    g.bench_function("label_pass_in_tire_region_1280x1024", |b| {
        b.iter(|| black_box(source.label_pass_in(&tb, &view, true, region)).is_ok())
    });
    g.bench_function("label_pass_tires_alone_in_tire_region_1280x1024", |b| {
        b.iter(|| black_box(source.label_pass_in(&tb, &view, false, region)).is_ok())
    });
    // Both passes in one render pass, in the tires' region: what a dataset frame costs.
    g.bench_function("label_pass_pair_in_tire_region_1280x1024", |b| {
        b.iter(|| black_box(source.label_passes_in(&tb, &view, region)).is_ok())
    });
    g.bench_function("solids", |b| {
        b.iter(|| black_box(source.solids(&tb, &view)).is_ok())
    });
    // A dataset frame's label stage on a worker (`dataset::generate`), from the label
    // passes read back cropped to the tires' region: the tire ids of both, the labels,
    // the depth image (ray casting), and the label line's JSON with the RLE.
    let ([visible_pass, unoccluded_pass], at) =
        match source.label_passes_cropped(&tb, &view, region) {
            Ok(Some(c)) => c,
            Ok(None) => panic!("the scene's camera has a lens distortion"),
            Err(e) => panic!("{e}"),
        };
    let (w, h) = (scene.camera.width_px, scene.camera.height_px);
    let visible = sim::dataset::tire_ids_cropped(&visible_pass, at, w, h);
    let unoccluded = sim::dataset::tire_ids_cropped(&unoccluded_pass, at, w, h);
    let pose = tb.gear_pose();
    g.bench_function("dataset_tire_ids_of_both_crops", |b| {
        b.iter(|| {
            black_box(sim::dataset::tire_ids_cropped(&visible_pass, at, w, h));
            black_box(sim::dataset::tire_ids_cropped(&unoccluded_pass, at, w, h))
        })
    });
    g.bench_function("dataset_depth_image", |b| {
        b.iter(|| {
            black_box(sim::dataset::depth_image(
                &scene.camera,
                &solids,
                &visible,
                &unoccluded,
                region,
            ))
        })
    });
    g.bench_function("dataset_label_stage", |b| {
        b.iter(|| {
            let visible = sim::dataset::tire_ids_cropped(&visible_pass, at, w, h);
            let unoccluded = sim::dataset::tire_ids_cropped(&unoccluded_pass, at, w, h);
            let l = sim::dataset::label_frame(
                &scene.camera,
                &scene.gear,
                &pose,
                &visible,
                &unoccluded,
                region,
                &solids,
                false,
            );
            let depth =
                sim::dataset::depth_image(&scene.camera, &solids, &visible, &unoccluded, region);
            let json = sim::dataset::frame_labels_json(&scene.camera, "bench", 0, &l, &visible);
            black_box((depth, json))
        })
    });
    // A plain frame's rgb file as a worker encodes it: alpha dropped, PNG (fast, Sub).
    let frame = match source.frame(&tb, 1) {
        Ok(f) => f,
        Err(e) => panic!("{e}"),
    };
    g.bench_function("dataset_rgb_png", |b| {
        b.iter(|| black_box(sim::dataset::encode_png(&frame)).is_ok())
    });
    // A randomized frame's finish (exposure, σ = 1.5 noise, 8-bit rounding) as its file
    // holds it: RGBA with the alpha dropped after, against the RGB finish datasets use
    // (the same bytes; each iteration also copies the rendered sub-frame).
    let sub = match source.capture(&tb) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut processor = sim::render::EffectsProcessor::new();
    let mut noisy_fx = scene.noise;
    noisy_fx.pixel_sigma = 1.5;
    g.bench_function("dataset_noisy_finish_rgba_then_rgb", |b| {
        b.iter(|| {
            let img = processor.apply_owned(sub.clone(), &scene.camera, &noisy_fx, 7);
            black_box(img.map(|i| sim::render::effects::rgb_of(i.as_raw())))
        })
    });
    g.bench_function("dataset_noisy_finish_rgb", |b| {
        b.iter(|| {
            black_box(processor.apply_owned_rgb(sub.clone(), &scene.camera, &noisy_fx, 7)).is_ok()
        })
    });
    let rest = scene
        .target
        .as_ref()
        .map(|t| t.rest_pose())
        .unwrap_or_default();
    g.bench_function("place_testbed", |b| {
        b.iter(|| black_box(scene.testbed_posed(Some(black_box(&rest)), None)).is_ok())
    });
    g.finish();
}

/// The pixel noise of one 1280 × 1024 RGB frame, drawn in the camera effects' 512-pixel
/// chunks: each chunk with a fresh working memory (`fill`) or with one kept (`fill_with`).
fn noise(c: &mut Criterion) {
    use sim::render::effects::noise::{NoiseField, NoiseScratch};
    let field = NoiseField::new(7);
    let mut z = vec![0.0f32; 3 * 512];
    let chunks = 1280 * 1024 / 512;
    let mut g = c.benchmark_group("noise");
    g.bench_function("frame_1280x1024_fill", |b| {
        b.iter(|| {
            for k in 0..chunks {
                field.fill(black_box(3 * 512 * k as u32), &mut z);
            }
            black_box(z[0])
        })
    });
    let mut scratch = NoiseScratch::default();
    g.bench_function("frame_1280x1024_fill_with", |b| {
        b.iter(|| {
            for k in 0..chunks {
                field.fill_with(black_box(3 * 512 * k as u32), &mut z, &mut scratch);
            }
            black_box(z[0])
        })
    });
    g.finish();
}

criterion_group!(benches, render, testbed, noise);
criterion_main!(benches);
