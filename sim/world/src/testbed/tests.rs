use super::*;
use crate::contacts::ContactKind;
use std::path::Path;

const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/z-motion.json");

/// The world sections of a scene file, read as plain JSON (the scene format lives
/// in the `sim` crate).
fn scene() -> WorldConfig {
    let text = std::fs::read_to_string(Path::new(SCENE)).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    fn f<T: serde::de::DeserializeOwned>(v: &serde_json::Value, k: &str) -> T {
        serde_json::from_value(v[k].clone()).unwrap()
    }
    let t = &v["target"];
    let arr = |x: &serde_json::Value| serde_json::from_value(x.clone()).unwrap_or([0.0; 3]);
    WorldConfig {
        gear: f(&v, "gear"),
        target: TargetRig {
            rest_position_mm: arr(&t["rest_position_mm"]),
            rest_attitude_deg: arr(&t["rest_attitude_deg"]),
            gear_drop_mm: t["gear_drop_mm"].as_f64().unwrap(),
            platform: serde_json::from_value(t["platform"].clone()).unwrap(),
        },
        chaser: f(&v, "chaser"),
        physics: f(&v, "physics"),
        chaser_commanded: true,
    }
}

fn run(tb: &mut Testbed, seconds: f64, events: &mut Vec<ContactEvent>) {
    let n = (seconds / tb.timing().dt_s).round() as usize;
    for _ in 0..n {
        events.extend(tb.step());
    }
}

/// O3 where the chaser docks: `h_t_mm` below O2 (Z1 down), aligned with the gear.
fn docking_o3(s: &WorldConfig, gear: &GearPose) -> DVec3 {
    gear.position_mm + DVec3::Z * s.chaser.mechanism.h_t_mm
}

/// Moves O3 from where it is to `goal` in a straight line at `speed_mm_s`, then holds.
fn fly(
    tb: &mut Testbed,
    goal: DVec3,
    rotation: DMat3,
    speed_mm_s: f64,
    hold_s: f64,
    events: &mut Vec<ContactEvent>,
) {
    let start = tb.o3().translation_mm;
    let dt = tb.timing().dt_s;
    let travel = start.distance(goal) / speed_mm_s;
    let n = (travel / dt).ceil() as usize;
    for i in 1..=n {
        let f = (i as f64 / n as f64).min(1.0);
        tb.command_chaser(start.lerp(goal, f), rotation).unwrap();
        events.extend(tb.step());
    }
    tb.command_chaser(goal, rotation).unwrap();
    run(tb, hold_s, events);
}

#[test]
fn euler_convention_matches_gear_pose() {
    let g = GearPose {
        position_mm: DVec3::ZERO,
        roll_deg: 3.0,
        pitch_deg: -5.0,
        yaw_deg: 7.0,
    };
    let q = DQuat::from_mat3(&g.nav_from_gear());
    let (yaw, pitch, roll) = q.to_euler(EulerRot::ZYX);
    assert!((roll.to_degrees() - 3.0).abs() < 1e-9);
    assert!((pitch.to_degrees() + 5.0).abs() < 1e-9);
    assert!((yaw.to_degrees() - 7.0).abs() < 1e-9);
}

#[test]
fn rest_pose_and_home_hold() {
    let s = scene();
    let mut tb = Testbed::new(&s).unwrap();
    let mut events = Vec::new();
    run(&mut tb, 0.5, &mut events);
    assert!(events.is_empty(), "{events:?}");
    let rest = s.target.rest_pose();
    let (dp, da) = tb.gear_pose().error_to(&rest);
    assert!(dp < 0.1 && da < 0.01, "gear {dp} mm {da} deg");
    let NavFromGripper {
        translation_mm: o3,
        rotation: r,
        ..
    } = tb.o3();
    // Phase 1 of eq. 4: O3 h_CT + H_C below O2.
    let m = s.chaser.mechanism;
    let expected = rest.position_mm + DVec3::Z * (m.h_ct_mm + m.h_c_mm);
    assert!(o3.distance(expected) < 0.1, "O3 {o3} vs {expected}");
    assert!(o3.distance(tb.home_o3()) < 0.1);
    assert!(
        (r - DMat3::IDENTITY)
            .abs()
            .to_cols_array()
            .iter()
            .all(|x| *x < 1e-4)
    );
}

#[test]
fn docking_senses_three_zones_and_locks() {
    let s = scene();
    let mut tb = Testbed::new(&s).unwrap();
    let mut events = Vec::new();
    run(&mut tb, 0.05, &mut events);
    let rest = s.target.rest_pose();
    // Not docked yet: a lock misses all three.
    assert!(matches!(tb.try_lock(), LockResult::Missed { ref out, .. } if out.len() == 3));
    fly(
        &mut tb,
        docking_o3(&s, &rest),
        rest.nav_from_gear(),
        100.0,
        0.1,
        &mut events,
    );
    let zones: Vec<&str> = events
        .iter()
        .filter_map(|e| match e.kind {
            ContactKind::TireInCradleZone { tire } => Some(tire),
            _ => None,
        })
        .collect();
    assert_eq!(zones, ["front", "rear_b", "rear_c"], "{events:?}");
    assert!(
        events
            .iter()
            .all(|e| e.kind != ContactKind::UndesiredCollision),
        "{events:?}"
    );
    match tb.try_lock() {
        LockResult::Locked { errors_mm } => {
            assert!(errors_mm.iter().all(|e| *e < 0.5), "{errors_mm:?}")
        }
        other => panic!("{other:?}"),
    }
    assert!(tb.is_locked());
    // Locked, the two stay together.
    run(&mut tb, 0.1, &mut events);
    assert!(tb.keypoint_errors_mm().iter().all(|e| *e < 0.5));
}

#[test]
fn lock_ten_mm_off_misses_naming_the_tire() {
    let s = scene();
    let mut tb = Testbed::new(&s).unwrap();
    let mut events = Vec::new();
    let rest = s.target.rest_pose();
    // 10 mm along Y1: every keypoint is out by 10 mm (the cradles still clear the
    // tires: the cradles sit below them).
    let goal = docking_o3(&s, &rest) + DVec3::Y * 10.0;
    fly(&mut tb, goal, rest.nav_from_gear(), 100.0, 0.1, &mut events);
    match tb.try_lock() {
        LockResult::Missed { errors_mm, out } => {
            let names: Vec<&str> = out.iter().map(|o| o.0).collect();
            assert_eq!(names, ["front", "rear_b", "rear_c"]);
            assert!(
                errors_mm.iter().all(|e| (e - 10.0).abs() < 0.5),
                "{errors_mm:?}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(!tb.is_locked());
    // A yaw about A moves only the rear points out: the miss names them, not the front.
    let mut tb = Testbed::new(&s).unwrap();
    let a = s.gear.keypoints()[0];
    let yaw = DMat3::from_rotation_z(5f64.to_radians());
    let dock = docking_o3(&s, &rest);
    // O3 moved so that A stays put under the yawed gripper.
    let o3 = dock + a - yaw * a;
    fly(&mut tb, o3, yaw, 100.0, 0.1, &mut events);
    match tb.try_lock() {
        LockResult::Missed { out, .. } => {
            let names: Vec<&str> = out.iter().map(|o| o.0).collect();
            assert_eq!(names, ["rear_b", "rear_c"], "{out:?}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn pushing_into_the_tires_off_centre_collides() {
    let s = scene();
    let mut tb = Testbed::new(&s).unwrap();
    let mut events = Vec::new();
    let rest = s.target.rest_pose();
    // 15 mm forward and 10 mm above the docking height: the cradles press into the
    // tires off-centre, the keypoints outside their zones.
    let goal = docking_o3(&s, &rest) + DVec3::new(15.0, 0.0, -10.0);
    fly(&mut tb, goal, rest.nav_from_gear(), 100.0, 0.1, &mut events);
    let hits: Vec<&ContactEvent> = events
        .iter()
        .filter(|e| e.kind == ContactKind::UndesiredCollision)
        .collect();
    assert!(!hits.is_empty(), "{events:?}");
    // The cradles (and the mechanism's frame under them) hit the tires.
    assert!(hits.iter().all(
        |e| e.bodies.0.starts_with("target.tire.") && e.bodies.1.starts_with("chaser.gripper.")
    ));
    assert!(
        hits.iter()
            .any(|e| e.bodies.1.starts_with("chaser.gripper.cradle_"))
    );
    assert!(
        hits.iter()
            .any(|e| e.relative_speed_mm_s > 1.0 && e.force_n > 0.0),
        "{hits:?}"
    );
    assert!(matches!(tb.try_lock(), LockResult::Missed { .. }));
}

/// Overshoot (%) and 2 % settling time (s, interpolated) of a step record `(t, x)`
/// whose final value is the mean of its last 10 %.
fn overshoot_and_settling(samples: &[(f64, f64)]) -> (f64, f64) {
    let n = samples.len();
    let tail = &samples[n - n / 10..];
    let fin = tail.iter().map(|s| s.1).sum::<f64>() / tail.len() as f64;
    let y: Vec<(f64, f64)> = samples.iter().map(|&(t, x)| (t, x / fin)).collect();
    let peak = y.iter().map(|s| s.1).fold(f64::MIN, f64::max);
    let i = y.iter().rposition(|s| (s.1 - 1.0).abs() > 0.02).unwrap();
    let level = if y[i].1 > 1.0 { 1.02 } else { 0.98 };
    let ((t0, y0), (t1, y1)) = (y[i], y[i + 1]);
    let ts = t0 + (t1 - t0) * (level - y0) / (y1 - y0);
    ((peak - 1.0).max(0.0) * 100.0, ts)
}

/// The payloads are massless: both platforms keep the paper's 1 mm step (II-B: 9.6 %
/// overshoot, 0.014 s settling, each ± 20 %) inside the whole testbed.
#[test]
fn payloads_keep_the_paper_step() {
    use crate::rig::{PAPER_OVERSHOOT_PCT, PAPER_SETTLING_S, within_paper_tolerance};
    let s = scene();
    let rest = s.target.rest_pose();
    let mut tb = Testbed::new(&s).unwrap();
    let mut events = Vec::new();
    run(&mut tb, 0.1, &mut events);
    let (g0, o0) = (tb.gear_pose().position_mm, tb.o3().translation_mm);
    // 1 mm along −Z1 for both: the gear up into its platform, O3 up away from its base.
    let mut gear = rest;
    gear.position_mm.z -= 1.0;
    tb.command_target(&gear).unwrap();
    tb.command_chaser(o0 - DVec3::Z, DMat3::IDENTITY).unwrap();
    let (mut tr, mut ch) = (vec![(0.0, 0.0)], vec![(0.0, 0.0)]);
    let n = (0.2 / tb.timing().dt_s).round() as usize;
    for k in 1..=n {
        events.extend(tb.step());
        let t = k as f64 * tb.timing().dt_s;
        tr.push((t, g0.z - tb.gear_pose().position_mm.z));
        ch.push((t, o0.z - tb.o3().translation_mm.z));
    }
    assert!(events.is_empty(), "{events:?}");
    for (what, rec) in [("target", &tr), ("chaser", &ch)] {
        let (os, ts) = overshoot_and_settling(rec);
        eprintln!("{what}: 1 mm step overshoot {os:.2} %, settling {ts:.4} s");
        assert!(
            within_paper_tolerance(os, PAPER_OVERSHOOT_PCT),
            "{what}: overshoot {os:.2} %"
        );
        assert!(
            within_paper_tolerance(ts, PAPER_SETTLING_S),
            "{what}: settling {ts:.4} s"
        );
    }
}
