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
    g.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
