//! Pose accuracy of P3P + the paper's attitude formulas, on projected keypoints (no image).
//!
//! `cargo run --release -p controller --example pose_accuracy -- [--out results/pose_accuracy.json]`
//!
//! 1. Sweeps of each attitude angle (others zero, O2 at rest): the range around zero over
//!    which the selected solution (paper's positive-branch rule) is right (0.02 mm, 0.02°),
//!    to set beside the paper's pitch [-70°, 37°], roll [-89°, 89°], yaw [-48°, 48°].
//! 2. 0.5 px Gaussian keypoint noise over the motion range: median and 95th percentile of
//!    the position and angle errors.

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::pose::P3pMethod;
use controller::pose::{PoseConfig, Selection, refine, solve_pose};
use glam::{DVec2, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde_json::json;

const REST: DVec3 = DVec3::new(400.0, 0.0, -111.2);

fn right(cam: &Camera, gear: &GearGeometry, cfg: &PoseConfig, truth: &GearPose) -> (bool, bool) {
    let Ok(kp) = refine::projected_keypoints(cam, gear, truth) else {
        return (false, false);
    };
    let visible = gear.tire_centres().iter().all(|c| {
        cam.project_nav(truth.to_nav(*c))
            .is_ok_and(|p| cam.in_image(p))
    });
    match solve_pose(cam, gear, cfg, &kp, None) {
        Ok(s) => {
            let (dp, da) = s.pose.error_to(truth);
            (dp < 0.02 && da < 0.02, visible)
        }
        Err(_) => (false, visible),
    }
}

/// The rest pose with one angle (0 roll, 1 pitch, 2 yaw) set to `deg`.
fn swept(axis: usize, deg: f64) -> GearPose {
    let mut p = GearPose {
        position_mm: REST,
        ..GearPose::default()
    };
    match axis {
        0 => p.roll_deg = deg,
        1 => p.pitch_deg = deg,
        _ => p.yaw_deg = deg,
    }
    p
}

fn sweep(cam: &Camera, gear: &GearGeometry, cfg: &PoseConfig, axis: usize) -> serde_json::Value {
    let at = |deg: f64| {
        let p = swept(axis, deg);
        right(cam, gear, cfg, &p)
    };
    let step = 0.1;
    let mut hi = 0.0;
    while hi + step <= 90.0 && at(hi + step).0 {
        hi += step;
    }
    let mut lo = 0.0;
    while lo - step >= -90.0 && at(lo - step).0 {
        lo -= step;
    }
    // Where all four tire centres stay inside the image.
    let mut vhi = 0.0;
    while vhi + step <= 90.0 && at(vhi + step).1 {
        vhi += step;
    }
    let mut vlo = 0.0;
    while vlo - step >= -90.0 && at(vlo - step).1 {
        vlo -= step;
    }
    // With 0.5 px keypoint noise: the 95th percentiles of the position error (largest axis)
    // and the angle error (largest angle) of 400 noisy solves, every 5° of the sweep. The
    // noise-free sweep passes straight through attitudes where the camera lies in the
    // gear's plane (P3P degenerates there); this curve shows them.
    let mut curve = Vec::new();
    let mut deg = -85.0;
    while deg <= 85.0 + 1e-9 {
        let p = swept(axis, deg);
        if let Ok(kp) = refine::projected_keypoints(cam, gear, &p) {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + axis as u64);
            let noise = Normal::new(0.0, 0.5).expect("sigma");
            let (mut ep, mut ea) = (Vec::new(), Vec::new());
            for _ in 0..400 {
                let noisy =
                    kp.map(|q| q + DVec2::new(noise.sample(&mut rng), noise.sample(&mut rng)));
                let (dp, da) = solve_pose(cam, gear, cfg, &noisy, None)
                    .map_or((f64::INFINITY, f64::INFINITY), |s| s.pose.error_to(&p));
                ep.push(dp);
                ea.push(da);
            }
            let (qp, qa) = (quantile(&mut ep, 0.95), quantile(&mut ea, 0.95));
            let finite = |v: f64| {
                if v.is_finite() {
                    json!((v * 1000.0).round() / 1000.0)
                } else {
                    json!(null)
                }
            };
            curve.push(json!([deg, finite(qp), finite(qa)]));
        }
        deg += 5.0;
    }
    json!({
        "right_deg": [round1(lo), round1(hi)],
        "tires_in_image_deg": [round1(vlo), round1(vhi)],
        "noisy_0p5px_p95_by_angle": { "columns": ["angle_deg", "p95_position_mm", "p95_angle_deg"], "rows": curve },
    })
}

fn round1(v: f64) -> f64 {
    (v * 10.0).round() / 10.0
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let out = args
        .iter()
        .position(|a| a == "--out")
        .and_then(|i| args.get(i + 1))
        .cloned();
    let cam = Camera::default();
    let gear = GearGeometry::default();
    let mut report = serde_json::Map::new();
    for solver in [P3pMethod::LambdaTwist, P3pMethod::Grunert] {
        let cfg = PoseConfig {
            solver,
            selection: Selection::PaperPositive,
            ..PoseConfig::default()
        };
        let ranges = json!({
            "roll": sweep(&cam, &gear, &cfg, 0),
            "pitch": sweep(&cam, &gear, &cfg, 1),
            "yaw": sweep(&cam, &gear, &cfg, 2),
        });
        // Noise study over the motion range.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.5).expect("sigma");
        let n = 20000;
        let (mut ep, mut ex, mut ey, mut ez) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut er, mut et, mut eyaw) = (Vec::new(), Vec::new(), Vec::new());
        let mut failed = 0;
        for _ in 0..n {
            let truth = GearPose {
                position_mm: REST
                    + DVec3::new(
                        rng.random_range(-30.0..30.0),
                        rng.random_range(-30.0..30.0),
                        rng.random_range(-30.0..30.0),
                    ),
                roll_deg: rng.random_range(-10.0..10.0),
                pitch_deg: rng.random_range(-10.0..10.0),
                yaw_deg: rng.random_range(-10.0..10.0),
            };
            let kp = refine::projected_keypoints(&cam, &gear, &truth).expect("projects");
            let noisy: [DVec2; 3] =
                kp.map(|p| p + DVec2::new(noise.sample(&mut rng), noise.sample(&mut rng)));
            match solve_pose(&cam, &gear, &cfg, &noisy, None) {
                Ok(s) => {
                    let d = s.pose.position_mm - truth.position_mm;
                    ep.push(d.length());
                    ex.push(d.x.abs());
                    ey.push(d.y.abs());
                    ez.push(d.z.abs());
                    er.push((s.pose.roll_deg - truth.roll_deg).abs());
                    et.push((s.pose.pitch_deg - truth.pitch_deg).abs());
                    eyaw.push((s.pose.yaw_deg - truth.yaw_deg).abs());
                }
                Err(_) => failed += 1,
            }
        }
        let stat =
            |v: &mut Vec<f64>| json!({ "median": quantile(v, 0.5), "p95": quantile(v, 0.95) });
        report.insert(solver.name().to_string(), json!({
            "attitude_sweeps": ranges,
            "noise_0p5px": {
                "samples": n,
                "failed": failed,
                "position_norm_mm": stat(&mut ep),
                "x_mm": stat(&mut ex), "y_mm": stat(&mut ey), "z_mm": stat(&mut ez),
                "roll_deg": stat(&mut er), "pitch_deg": stat(&mut et), "yaw_deg": stat(&mut eyaw),
            }
        }));
    }
    let doc = json!({
        "command": "cargo run --release -p controller --example pose_accuracy -- --out results/pose_accuracy.json",
        "camera": cam,
        "gear": gear,
        "rest_position_mm": [REST.x, REST.y, REST.z],
        "selection": "paper_positive",
        "criterion_right": "position within 0.02 mm and angles within 0.02 deg of the truth (paper III-C)",
        "paper_ranges_deg": { "pitch": [-70, 37], "roll": [-89, 89], "yaw": [-48, 48] },
        "noise_motion_range": "O2 = rest +/- 30 mm per axis, roll/pitch/yaw uniform in +/- 10 deg; keypoints = exact projections + N(0, 0.5 px) per coordinate",
        "solvers": report,
    });
    let text = serde_json::to_string_pretty(&doc).expect("json");
    println!("{text}");
    if let Some(path) = out {
        std::fs::write(&path, text + "\n").expect("write the report");
        eprintln!("wrote {path}");
    }
}
