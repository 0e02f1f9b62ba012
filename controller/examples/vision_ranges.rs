//! Where the whole chain (frame → vision → P3P → pose) works, on synthetic frames drawn by
//! the CPU ray caster: single-axis sweeps of X, Y, Z and each angle from the rest pose, and
//! the success rate over random poses of the motion range.
//!
//! `cargo run --release -p controller --example vision_ranges -- [--rest-x MM] [--elevation DEG]
//! [--tire-radius MM] [--tire-width MM] [--rear-track MM] [--random N] [--random-only] [--out FILE]`
//!
//! A frame counts as right when `locate` succeeds and the pose is within the paper's
//! experimental errors (1.5 mm per axis, 0.5°; Fig. 15).

use controller::Locator;
use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::locate::Hints;
use controller::pose::PoseConfig;
use controller::synthetic::SyntheticFrame;
use controller::vision::{Frame, VisionConfig};
use glam::DVec3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// Outcomes over random poses.
#[derive(Default)]
struct RandomStats {
    right: usize,
    wrong: usize,
    refused: usize,
    worst_mm: f64,
    worst_deg: f64,
    methods: std::collections::BTreeMap<String, usize>,
    failures: std::collections::BTreeMap<String, usize>,
}

impl RandomStats {
    fn add(&mut self, truth: &GearPose, r: Result<controller::Location, controller::Error>) {
        match r {
            Ok(l) => {
                let (dp, da) = l.pose().error_to(truth);
                self.worst_mm = self.worst_mm.max(dp);
                self.worst_deg = self.worst_deg.max(da);
                *self.methods.entry(format!("{:?}", l.method)).or_default() += 1;
                if dp < 1.5 && da < 0.5 {
                    self.right += 1;
                } else {
                    self.wrong += 1;
                    *self
                        .failures
                        .entry(format!("returned {dp:.2} mm {da:.2} deg off"))
                        .or_default() += 1;
                }
            }
            Err(e) => {
                self.refused += 1;
                let text = e.to_string();
                let key = text.split(" (").next().unwrap_or("").to_string();
                *self.failures.entry(key).or_default() += 1;
            }
        }
    }
}

/// (yaw, raw roll error, refined roll error, outline-fit roll error), degrees.
type Row = (f64, Option<f64>, Option<f64>, Option<f64>);

fn arg(args: &[String], name: &str) -> Option<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rest_x: f64 = arg(&args, "--rest-x").map_or(400.0, |v| v.parse().expect("mm"));
    let elevation: f64 = arg(&args, "--elevation").map_or(20.0, |v| v.parse().expect("deg"));
    let random_n: usize = arg(&args, "--random").map_or(200, |v| v.parse().expect("count"));
    let cam = Camera {
        elevation_deg: elevation,
        ..Camera::default()
    };
    // Other gear geometry within the scene format's ranges (`--tire-radius MM`,
    // `--tire-width MM`, `--rear-track MM`), to check what was not tuned on.
    let mut gear = GearGeometry::default();
    if let Some(v) = arg(&args, "--tire-radius") {
        gear.tire_radius_mm = v.parse().expect("mm");
    }
    if let Some(v) = arg(&args, "--tire-width") {
        gear.tire_width_mm = v.parse().expect("mm");
    }
    if let Some(v) = arg(&args, "--rear-track") {
        gear.rear_track_mm = v.parse().expect("mm");
    }
    gear.validate("gear").expect("a valid gear");
    let rest = DVec3::new(rest_x, 0.0, -111.2);
    let mut loc =
        Locator::new(cam, gear, VisionConfig::default(), PoseConfig::default()).expect("valid");
    let draw = SyntheticFrame::default();
    // Locates `truth`'s frame (tracking from `prior` when given); the pose when right.
    let mut ok = |truth: &GearPose, prior: Option<&GearPose>| -> Result<GearPose, String> {
        let img = draw.draw(&cam, &gear, truth).map_err(|e| e.to_string())?;
        let l = loc
            .locate_with(
                &Frame::from_rgba(&img),
                &Hints {
                    prior,
                    ..Hints::default()
                },
            )
            .map_err(|e| e.to_string())?;
        let (dp, da) = l.pose().error_to(truth);
        if dp < 1.5 && da < 0.5 {
            Ok(*l.pose())
        } else {
            Err(format!("error {dp:.2} mm {da:.2} deg"))
        }
    };
    let random_only = args.iter().any(|a| a == "--random-only");
    let mut sweeps = serde_json::Map::new();
    let mut tracked_sweeps = serde_json::Map::new();
    for (name, unit, step, max) in if random_only {
        vec![]
    } else {
        vec![
            ("x", "mm", 2.0, 200.0),
            ("y", "mm", 1.0, 150.0),
            ("z", "mm", 1.0, 100.0),
            ("roll", "deg", 0.5, 89.5),
            ("pitch", "deg", 0.5, 89.5),
            ("yaw", "deg", 0.5, 89.5),
        ]
    } {
        let pose = |v: f64| {
            let mut p = GearPose {
                position_mm: rest,
                ..GearPose::default()
            };
            match name {
                "x" => p.position_mm.x += v,
                "y" => p.position_mm.y += v,
                "z" => p.position_mm.z += v,
                "roll" => p.roll_deg = v,
                "pitch" => p.pitch_deg = v,
                _ => p.yaw_deg = v,
            }
            p
        };
        // From scratch at every step, and tracking (the pose of the step before as the
        // prior, as the closed loop does).
        for tracking in [false, true] {
            let mut ends = [0.0f64; 2];
            let mut why = [String::new(), String::new()];
            for (k, dir) in [-1.0f64, 1.0].into_iter().enumerate() {
                let mut v = 0.0;
                let mut last: Option<GearPose> = None;
                loop {
                    let next = v + dir * step;
                    if next.abs() > max {
                        why[k] = "end of sweep".into();
                        break;
                    }
                    let prior = if tracking { last.as_ref() } else { None };
                    match ok(&pose(next), prior) {
                        Ok(found) => {
                            v = next;
                            last = Some(found);
                        }
                        Err(e) => {
                            why[k] = e;
                            break;
                        }
                    }
                }
                ends[k] = v;
            }
            let into = if tracking {
                &mut tracked_sweeps
            } else {
                &mut sweeps
            };
            into.insert(
                name.into(),
                json!({ "unit": unit, "range": ends, "fails_beyond": why }),
            );
            eprintln!(
                "{name} ({}): {ends:?} ({why:?})",
                if tracking { "tracking" } else { "from scratch" }
            );
        }
    }
    // The paper's Fig. 12: roll error against yaw, with the raw blob centroids (the paper's
    // midpoints: refinement off) and with the model-based refinement; the paper's linear
    // correction fitted to the raw errors, and what it leaves.
    let mut raw_loc = Locator::new(
        cam,
        gear,
        VisionConfig::default(),
        PoseConfig {
            refine_iterations: 0,
            ..PoseConfig::default()
        },
    )
    .expect("valid");
    let mut ref_loc =
        Locator::new(cam, gear, VisionConfig::default(), PoseConfig::default()).expect("valid");
    let mut rows = Vec::new();
    let (mut sx, mut sy, mut sxx, mut sxy, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut yaw = -40.0;
    while yaw <= 40.0 + 1e-9 {
        let truth = GearPose {
            position_mm: rest,
            yaw_deg: yaw,
            ..GearPose::default()
        };
        let img = draw.draw(&cam, &gear, &truth).expect("draws");
        let frame = Frame::from_rgba(&img);
        // The P3P pose of the blob path (before the outline fit), and the final pose.
        let p3p = |l: &controller::Location| l.solution.as_ref().map(|s| s.pose.roll_deg);
        let raw = raw_loc
            .locate(&frame, None)
            .ok()
            .and_then(|l| p3p(&l))
            .map(|r| r - truth.roll_deg);
        let located = ref_loc.locate(&frame, None).ok();
        let refined = located.as_ref().and_then(p3p).map(|r| r - truth.roll_deg);
        let fitted = located.map(|l| l.pose().roll_deg - truth.roll_deg);
        if let Some(e) = raw {
            (sx, sy, sxx, sxy, n) = (sx + yaw, sy + e, sxx + yaw * yaw, sxy + yaw * e, n + 1.0);
        }
        rows.push((yaw, raw, refined, fitted));
        yaw += 2.0;
    }
    let slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    let offset = (sy - slope * sx) / n;
    let max_abs = |f: &dyn Fn(&Row) -> Option<f64>| {
        rows.iter()
            .filter_map(f)
            .fold(0.0f64, |m, e| m.max(e.abs()))
    };
    let raw_max = max_abs(&|r| r.1);
    let corrected_max = max_abs(&|r| r.1.map(|e| e - (slope * r.0 + offset)));
    let refined_max = max_abs(&|r| r.2);
    let fitted_max = max_abs(&|r| r.3);
    eprintln!(
        "roll vs yaw: raw max {raw_max:.3} deg, paper's linear fix (slope {slope:.5}, offset {offset:.4}) leaves {corrected_max:.3}, refined {refined_max:.4}, outline fit {fitted_max:.4}"
    );
    let roll_vs_yaw = json!({
        "yaw_deg": rows.iter().map(|r| r.0).collect::<Vec<_>>(),
        "roll_error_raw_deg": rows.iter().map(|r| r.1).collect::<Vec<_>>(),
        "roll_error_refined_deg": rows.iter().map(|r| r.2).collect::<Vec<_>>(),
        "roll_error_outline_fit_deg": rows.iter().map(|r| r.3).collect::<Vec<_>>(),
        "paper_linear_fit": { "slope_deg_per_deg": slope, "offset_deg": offset },
        "max_abs_error_deg": { "raw": raw_max, "raw_with_linear_fix": corrected_max, "refined": refined_max, "outline_fit": fitted_max },
    });
    // Random poses over the motion range: from scratch, and tracking (a prior off by what
    // a predictor may be off: uniform ±5 mm per axis and ±2° per angle).
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut random = serde_json::Map::new();
    let mut stats: [RandomStats; 2] = Default::default();
    let mut times: [Vec<f64>; 2] = Default::default();
    for _ in 0..random_n {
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
        let prior = GearPose {
            position_mm: truth.position_mm
                + DVec3::new(
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                    rng.random_range(-5.0..5.0),
                ),
            roll_deg: truth.roll_deg + rng.random_range(-2.0..2.0),
            pitch_deg: truth.pitch_deg + rng.random_range(-2.0..2.0),
            yaw_deg: truth.yaw_deg + rng.random_range(-2.0..2.0),
        };
        let img = draw.draw(&cam, &gear, &truth).expect("draws");
        let frame = Frame::from_rgba(&img);
        for (k, p) in [None, Some(&prior)].into_iter().enumerate() {
            let t0 = std::time::Instant::now();
            let r = loc.locate_with(
                &frame,
                &Hints {
                    prior: p,
                    ..Hints::default()
                },
            );
            times[k].push(t0.elapsed().as_secs_f64() * 1e3);
            stats[k].add(&truth, r);
        }
    }
    for (k, name) in ["from_scratch", "tracking"].into_iter().enumerate() {
        times[k].sort_by(f64::total_cmp);
        let st = &stats[k];
        eprintln!(
            "random {name}: {}/{random_n} right, {} wrong, {} refused; worst returned {:.2} mm {:.2} deg; methods {:?}; failures {:?}",
            st.right, st.wrong, st.refused, st.worst_mm, st.worst_deg, st.methods, st.failures
        );
        random.insert(
            name.into(),
            json!({
                "right": st.right,
                "wrong": st.wrong,
                "refused": st.refused,
                "worst_returned_error": { "mm": st.worst_mm, "deg": st.worst_deg },
                "methods": st.methods,
                "failures": st.failures,
                "median_locate_ms_unoptimised_note": "wall time of this example's build; see the criterion bench for speed",
            }),
        );
    }
    let good = stats[0].right;
    let failures = stats[0].failures.clone();
    let doc = json!({
        "command": format!("cargo run --release -p controller --example vision_ranges -- --rest-x {rest_x} --elevation {elevation}"),
        "rest_position_mm": [rest.x, rest.y, rest.z],
        "camera_elevation_deg": elevation,
        "criterion_right": "locate succeeds and the pose is within 1.5 mm per axis and 0.5 deg (paper Fig. 15)",
        "single_axis_sweeps": sweeps,
        "single_axis_sweeps_tracking": tracked_sweeps,
        "roll_error_vs_yaw_fig12": roll_vs_yaw,
        "random_motion_range": {
            "poses": random_n,
            "range": "rest +/- 30 mm in X and Y, +/- 19 mm in Z, roll/pitch/yaw uniform in +/- 10 deg",
            "right": good,
            "failures": failures,
            "prior_for_tracking": "truth + uniform +/- 5 mm per axis, +/- 2 deg per angle",
            "outcomes": random,
        }
    });
    let text = serde_json::to_string_pretty(&doc).expect("json");
    if let Some(path) = arg(&args, "--out") {
        std::fs::write(&path, text + "\n").expect("write");
        eprintln!("wrote {path}");
    } else {
        println!("{text}");
    }
}
