//! Frame to pose at 1280×1024 on one core: vision (grey, closing, binarization, edges,
//! outlines, sub-pixel centroids, labels), P3P, selection and model-based refinement,
//! then the outline fit (`locate`, from scratch); the outline fit alone from a prior 3 mm
//! and 1° off (`track`, as the closed loop calls it); and a frame whose front and rear
//! tires overlap (roll 28°), from scratch (cold-start hypotheses) and tracking. The
//! frames are drawn once by the CPU ray caster (`controller::synthetic`), which is timed
//! too (`synthetic_frame_1280x1024`, at the scene check's 2 × 2 rays a pixel).
//!
//! `cargo bench -p controller --bench frame_to_pose`

use controller::Locator;
use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::locate::{Hints, Method};
use controller::pose::PoseConfig;
use controller::synthetic::SyntheticFrame;
use controller::vision::{Frame, TireDetector, VisionConfig};
use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec3;
use std::hint::black_box;

/// The benches' gear poses: at rest, a compound pose, and front and rear tires
/// overlapping (roll 28°).
fn poses() -> [(&'static str, GearPose); 3] {
    [
        (
            "rest",
            GearPose {
                position_mm: DVec3::new(400.0, 0.0, -111.2),
                ..GearPose::default()
            },
        ),
        (
            "compound",
            GearPose {
                position_mm: DVec3::new(415.0, -12.0, -98.0),
                roll_deg: 4.0,
                pitch_deg: -6.0,
                yaw_deg: 8.0,
            },
        ),
        (
            "overlap",
            GearPose {
                position_mm: DVec3::new(400.0, 0.0, -111.2),
                roll_deg: 28.0,
                ..GearPose::default()
            },
        ),
    ]
}

fn bench(c: &mut Criterion) {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let poses = poses();
    let mut group = c.benchmark_group("frame_to_pose_1280x1024");
    for (name, pose) in poses {
        let img = SyntheticFrame::default()
            .draw(&cam, &gear, &pose)
            .expect("draws");
        let frame = Frame::from_rgba(&img);
        let mut loc =
            Locator::new(cam, gear, VisionConfig::default(), PoseConfig::default()).expect("valid");
        let cold = loc
            .locate(&frame, None)
            .expect("the bench frame holds the gear");
        assert_eq!(
            cold.method == Method::Hypotheses,
            name == "overlap",
            "{name}: {:?}",
            cold.method
        );
        group.bench_function(format!("locate/{name}"), |b| {
            b.iter(|| black_box(loc.locate(black_box(&frame), None)).is_ok())
        });
        let prior = GearPose {
            position_mm: pose.position_mm + DVec3::new(3.0, -2.0, 2.0),
            roll_deg: pose.roll_deg + 1.0,
            pitch_deg: pose.pitch_deg - 1.0,
            yaw_deg: pose.yaw_deg + 1.0,
        };
        let hints = Hints {
            prior: Some(&prior),
            ..Hints::default()
        };
        let tracked = loc.locate_with(&frame, &hints).expect("tracked");
        assert_eq!(tracked.method, Method::Tracked, "{name}");
        group.bench_function(format!("track/{name}"), |b| {
            b.iter(|| black_box(loc.locate_with(black_box(&frame), &hints)).is_ok())
        });
        let mut det = TireDetector::new(VisionConfig::default(), cam, gear).expect("valid");
        group.bench_function(format!("vision_only/{name}"), |b| {
            b.iter(|| black_box(det.detect(black_box(&frame))).is_ok())
        });
    }
    // The shipped wgpu frame of the testbed at rest with its scene's camera, beside which
    // `benches/opencv/frame_to_pose_opencv.py` times OpenCV's equivalent chain.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scene: serde_json::Value = serde_json::from_slice(
        &std::fs::read(root.join("scenes/z-motion.json")).expect("the shipped scene"),
    )
    .expect("json");
    let cam: Camera = serde_json::from_value(scene["camera"].clone()).expect("camera");
    let gear: GearGeometry = serde_json::from_value(scene["gear"].clone()).expect("gear");
    let img = image::open(root.join("scenes/frames/rest.png"))
        .expect("the shipped frame")
        .into_rgba8();
    let frame = Frame::from_rgba(&img);
    let mut loc =
        Locator::new(cam, gear, VisionConfig::default(), PoseConfig::default()).expect("valid");
    loc.locate(&frame, None)
        .expect("the shipped frame holds the gear");
    group.bench_function("locate/shipped_rest_png", |b| {
        b.iter(|| black_box(loc.locate(black_box(&frame), None)).is_ok())
    });
    group.finish();
}

/// The CPU ray caster itself at the scene check's 2 × 2 rays a pixel (`docksim check` and
/// every batch run's draw draw the start frame with it).
fn synthetic(c: &mut Criterion) {
    let (cam, gear) = (Camera::default(), GearGeometry::default());
    let mut group = c.benchmark_group("synthetic_frame_1280x1024");
    let f = SyntheticFrame {
        supersample: 2,
        ..SyntheticFrame::default()
    };
    for (name, pose) in poses().into_iter().take(2) {
        group.bench_function(format!("draw_2x2/{name}"), |b| {
            b.iter(|| black_box(f.draw(&cam, &gear, black_box(&pose))).is_ok())
        });
    }
    group.finish();
}

criterion_group!(benches, bench, synthetic);
criterion_main!(benches);
