use super::*;
use glam::DMat3;

/// The angle of the rotation between two unit quaternions, degrees.
fn rotation_angle_deg(a: DQuat, b: DQuat) -> f64 {
    let d = a * b.conjugate();
    // atan2 of the vector part against |w|: accurate near zero, unlike acos(w).
    2.0 * d.xyz().length().atan2(d.w.abs()).to_degrees()
}

/// xorshift64*: a small deterministic generator for the property tests.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [-1, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
    fn sym(&mut self, half: f64) -> f64 {
        half * self.unit()
    }
    /// A direction uniform on the sphere (rejection from the cube).
    fn direction(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(self.unit(), self.unit(), self.unit());
            let n = v.length();
            if n > 1e-3 && n <= 1.0 {
                return v / n;
            }
        }
    }
    fn pose(&mut self, mm: f64, deg: f64) -> PlatformPose {
        let t = DVec3::new(self.sym(mm), self.sym(mm), self.sym(mm));
        PlatformPose::from_rpy_deg(t, self.sym(deg), self.sym(deg), self.sym(deg))
    }
}

fn g() -> StewartGeometry {
    StewartGeometry::default()
}

fn assert_close_pose(a: &PlatformPose, b: &PlatformPose, what: &str) {
    let dt = (a.translation_mm - b.translation_mm).length();
    let da = rotation_angle_deg(a.rotation, b.rotation);
    assert!(
        dt < 1e-6 && da < 1e-6,
        "{what}: {dt:e} mm, {da:e}°: {a:?} vs {b:?}"
    );
}

#[test]
fn default_geometry_is_valid() {
    g().validate("chaser.platform").unwrap();
    assert!((g().home_leg_length_mm() - 385.2998833626763).abs() < 1e-9);
}

#[test]
fn joint_layout_is_the_classic_6_6() {
    let g = g();
    let (b, t) = (g.base_joints(), g.top_joints());
    for i in 0..6 {
        assert!((b[i].length() - 250.0).abs() < 1e-12 && b[i].z == 0.0);
        assert!((t[i].length() - 180.0).abs() < 1e-12 && t[i].z == 0.0);
    }
    let az = |v: DVec3| v.y.atan2(v.x).to_degrees().rem_euclid(360.0);
    // Base pairs centred on 0°, 120°, 240°; top pairs on 60°, 180°, 300°.
    for k in 0..3 {
        let base_mid = az(b[2 * k] + b[2 * k + 1]);
        let top_mid = az(t[2 * k + 1] + t[(2 * k + 2) % 6]);
        assert!((base_mid - 120.0 * k as f64).abs() < 1e-9, "{base_mid}");
        assert!(
            (top_mid - (120.0 * k as f64 + 60.0)).abs() < 1e-9,
            "{top_mid}"
        );
        let sep = (az(b[2 * k + 1]) - az(b[2 * k])).rem_euclid(360.0);
        assert!((sep - 20.0).abs() < 1e-9, "{sep}");
    }
}

#[test]
fn home_pose_gives_equal_leg_lengths() {
    let g = g();
    let l = g.leg_lengths(&PlatformPose::HOME);
    for &x in &l {
        assert!((x - l[0]).abs() < 1e-12, "{l:?}");
        assert!((x - g.home_leg_length_mm()).abs() < 1e-12);
    }
    let odd = StewartGeometry {
        base_pair_half_angle_deg: 7.0,
        top_pair_half_angle_deg: 23.0,
        ..g
    };
    let lo = odd.leg_lengths(&PlatformPose::HOME);
    assert!(lo.iter().all(|x| (x - lo[0]).abs() < 1e-12), "{lo:?}");
    // Leg vectors are unit, point up, and join the joints.
    let base = g.base_joints();
    let top = g.top_joints_in_base(&PlatformPose::HOME);
    for (i, u) in g.leg_vectors(&PlatformPose::HOME).iter().enumerate() {
        assert!((u.length() - 1.0).abs() < 1e-12 && u.z > 0.0);
        assert!((base[i] + *u * l[0] - top[i]).length() < 1e-9);
    }
}

#[test]
fn rpy_is_zyx_and_round_trips() {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    for _ in 0..500 {
        let (r, p, y) = (rng.sym(170.0), rng.sym(85.0), rng.sym(170.0));
        let pose = PlatformPose::from_rpy_deg(DVec3::ZERO, r, p, y);
        let m = DMat3::from_rotation_z(y.to_radians())
            * DMat3::from_rotation_y(p.to_radians())
            * DMat3::from_rotation_x(r.to_radians());
        let q = DMat3::from_quat(pose.rotation);
        for c in 0..3 {
            assert!((q.col(c) - m.col(c)).length() < 1e-12);
        }
        let (r2, p2, y2) = pose.rpy_deg();
        assert!(
            (r - r2).abs() < 1e-9 && (p - p2).abs() < 1e-9 && (y - y2).abs() < 1e-9,
            "{r} {p} {y} vs {r2} {p2} {y2}"
        );
    }
}

#[test]
fn inverse_kinematics_matches_the_pose_definition() {
    // A pure rise by dz: every leg is the hypotenuse of the home horizontal offset
    // and the new height.
    let g = g();
    let b = g.base_joints()[0];
    let t = g.top_joints()[0];
    let horizontal = (t - b).length();
    let l = g.leg_lengths(&PlatformPose::new(DVec3::Z * 25.0, DQuat::IDENTITY));
    let expect = (horizontal * horizontal + 375.0f64 * 375.0).sqrt();
    assert!(
        l.iter().all(|x| (x - expect).abs() < 1e-9),
        "{l:?} vs {expect}"
    );
    // A yaw is a rotation of the top joints about z.
    let pose = PlatformPose::from_rpy_deg(DVec3::ZERO, 0.0, 0.0, 30.0);
    let top = g.top_joints_in_base(&pose);
    let rot = DMat3::from_rotation_z(30f64.to_radians());
    for (got, p) in top.iter().zip(g.top_joints()) {
        let want = rot * p + DVec3::Z * 350.0;
        assert!((*got - want).length() < 1e-9);
    }
}

#[test]
fn ik_fk_round_trip_within_40_mm_and_10_deg_from_home() {
    let g = g();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut poses: Vec<PlatformPose> = (0..2000).map(|_| rng.pose(40.0, 10.0)).collect();
    // The 64 corners of the box.
    for bits in 0..64u32 {
        let s = |k: u32| if bits & (1 << k) != 0 { 1.0 } else { -1.0 };
        poses.push(PlatformPose::from_rpy_deg(
            DVec3::new(40.0 * s(0), 40.0 * s(1), 40.0 * s(2)),
            10.0 * s(3),
            10.0 * s(4),
            10.0 * s(5),
        ));
    }
    for pose in &poses {
        let lengths = g.leg_lengths(pose);
        let back = g.forward(&lengths, &PlatformPose::HOME).unwrap();
        assert_close_pose(&back, pose, "from home");
        let again = g.leg_lengths(&back);
        for i in 0..6 {
            assert!((again[i] - lengths[i]).abs() < FK_TOLERANCE_MM);
        }
    }
}

#[test]
fn fk_tracks_from_the_previous_pose_over_the_design_envelope() {
    // The envelope the default stroke is sized for: 60 mm any way, 15° about any axis.
    let g = g();
    let mut rng = Rng(42);
    for _ in 0..1000 {
        let t = rng.direction() * 60.0 * rng.unit().abs();
        let q = DQuat::from_axis_angle(rng.direction(), rng.sym(15f64.to_radians()));
        let pose = PlatformPose::new(t, q);
        g.reachable(&pose).unwrap();
        let lengths = g.leg_lengths(&pose);
        let back = g.forward(&lengths, &PlatformPose::HOME).unwrap();
        assert_close_pose(&back, &pose, "envelope from home");
        // A guess 2 mm / 0.5° off, as when tracking at 0.04 s.
        let near = PlatformPose::new(
            t + rng.direction() * 2.0,
            DQuat::from_axis_angle(rng.direction(), 0.5f64.to_radians()) * q,
        );
        let back = g.forward(&lengths, &near).unwrap();
        assert_close_pose(&back, &pose, "envelope from near");
    }
}

#[test]
fn default_workspace_covers_60_mm_and_15_deg() {
    let g = g();
    let mut rng = Rng(7);
    // Corner cases: 60 mm along each axis with 15° about each axis, both signs.
    for a in 0..3 {
        for b in 0..3 {
            for s in [-1.0, 1.0] {
                for s2 in [-1.0, 1.0] {
                    let t = DVec3::AXES[a] * 60.0 * s;
                    let q = DQuat::from_axis_angle(DVec3::AXES[b], s2 * 15f64.to_radians());
                    g.reachable(&PlatformPose::new(t, q)).unwrap();
                }
            }
        }
    }
    // Full sphere of 60 mm, full 15° rotations about random axes.
    for _ in 0..20_000 {
        let t = rng.direction() * 60.0;
        let q = DQuat::from_axis_angle(rng.direction(), 15f64.to_radians());
        g.reachable(&PlatformPose::new(t, q)).unwrap();
    }
    // Single-axis reach, found by bisection (printed with --nocapture).
    let reach = |f: &dyn Fn(f64) -> PlatformPose, hi: f64| {
        let (mut lo, mut hi) = (0.0, hi);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if g.reachable(&f(mid)).is_ok() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    for (a, name) in ["x", "y", "z"].iter().enumerate() {
        for (s, sign) in [(1.0, '+'), (-1.0, '-')] {
            let mm = reach(
                &|v| PlatformPose::new(DVec3::AXES[a] * v * s, DQuat::IDENTITY),
                400.0,
            );
            let deg = reach(
                &|v| {
                    PlatformPose::new(
                        DVec3::ZERO,
                        DQuat::from_axis_angle(DVec3::AXES[a], (v * s).to_radians()),
                    )
                },
                120.0,
            );
            eprintln!("reach along {sign}{name}: {mm:.1} mm, about it: {deg:.1}°");
            assert!(mm >= 60.0 && deg >= 15.0);
        }
    }
}

#[test]
fn check_reports_stroke_clamps() {
    let g = g();
    // 200 mm up: every leg past the maximum.
    let pose = PlatformPose::new(DVec3::Z * 200.0, DQuat::IDENTITY);
    let cmd = g.check(&pose, None, 0.0).unwrap();
    assert_eq!(cmd.events.len(), 6);
    for (leg, e) in cmd.events.iter().enumerate() {
        assert_eq!(e.leg, leg);
        match e.kind {
            LimitKind::Stroke {
                requested_mm,
                limit_mm,
            } => {
                assert_eq!(limit_mm, 500.0);
                assert_eq!(requested_mm, cmd.requested_mm[leg]);
                assert!(requested_mm > 500.0);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(cmd.lengths_mm[leg], 500.0);
    }
    // 200 mm down: every leg below the minimum.
    let pose = PlatformPose::new(DVec3::Z * -200.0, DQuat::IDENTITY);
    let cmd = g.check(&pose, None, 0.0).unwrap();
    assert!(cmd.lengths_mm.iter().all(|&l| l == 270.0));
    assert!(cmd.events.iter().all(|e| matches!(
        e.kind,
        LimitKind::Stroke { limit_mm, requested_mm } if limit_mm == 270.0 && requested_mm < 270.0
    )));
    // A big yaw: some legs long, some short; each clamped leg reported once.
    let pose = PlatformPose::from_rpy_deg(DVec3::ZERO, 0.0, 0.0, 80.0);
    let cmd = g.check(&pose, None, 0.0).unwrap();
    assert!(cmd.is_clamped());
    for leg in 0..6 {
        let r = cmd.requested_mm[leg];
        let clamped = r.clamp(270.0, 500.0);
        assert_eq!(cmd.lengths_mm[leg], clamped);
        assert_eq!(cmd.events.iter().any(|e| e.leg == leg), r != clamped);
    }
    // Inside the stroke: no events, the command is the request.
    let pose = PlatformPose::from_rpy_deg(DVec3::new(30.0, -20.0, 40.0), 5.0, -5.0, 10.0);
    let cmd = g.check(&pose, None, 0.0).unwrap();
    assert!(!cmd.is_clamped());
    assert_eq!(cmd.lengths_mm, cmd.requested_mm);
    assert_eq!(cmd.requested_mm, g.leg_lengths(&pose));
}

#[test]
fn check_reports_speed_clamps() {
    let g = g();
    let home = g.leg_lengths(&PlatformPose::HOME);
    // 10 mm up in 10 ms needs ~900 mm/s per leg; the limit allows 1 mm per step.
    let pose = PlatformPose::new(DVec3::Z * 10.0, DQuat::IDENTITY);
    let cmd = g.check(&pose, Some(&home), 0.01).unwrap();
    assert_eq!(cmd.events.len(), 6);
    for (leg, e) in cmd.events.iter().enumerate() {
        assert_eq!(e.leg, leg);
        let want = (cmd.requested_mm[leg] - home[leg]) / 0.01;
        match e.kind {
            LimitKind::Speed {
                requested_mm_s,
                limit_mm_s,
            } => {
                assert!((requested_mm_s - want).abs() < 1e-9 && requested_mm_s > 100.0);
                assert_eq!(limit_mm_s, 100.0);
            }
            other => panic!("{other:?}"),
        }
        assert!((cmd.lengths_mm[leg] - (home[leg] + 1.0)).abs() < 1e-12);
    }
    // Retracting is clamped the same way, with a negative requested speed.
    let pose = PlatformPose::new(DVec3::Z * -10.0, DQuat::IDENTITY);
    let cmd = g.check(&pose, Some(&home), 0.01).unwrap();
    assert!(
        cmd.lengths_mm
            .iter()
            .zip(&home)
            .all(|(l, h)| (l - (h - 1.0)).abs() < 1e-12)
    );
    assert!(cmd.events.iter().all(
        |e| matches!(e.kind, LimitKind::Speed { requested_mm_s, .. } if requested_mm_s < -100.0)
    ));
    // Slow enough: no events.
    let pose = PlatformPose::new(DVec3::Z * 0.5, DQuat::IDENTITY);
    let cmd = g.check(&pose, Some(&home), 0.01).unwrap();
    assert!(!cmd.is_clamped());
    // Out of stroke and too fast: both reported, stroke first, and the command stays
    // inside the stroke.
    let near_max = [499.5; 6];
    let pose = PlatformPose::new(DVec3::Z * 200.0, DQuat::IDENTITY);
    let cmd = g.check(&pose, Some(&near_max), 0.01).unwrap();
    assert_eq!(cmd.events.len(), 6);
    assert!(
        cmd.events
            .iter()
            .all(|e| matches!(e.kind, LimitKind::Stroke { .. }))
    );
    assert!(cmd.lengths_mm.iter().all(|&l| l == 500.0));
    let far = [300.0; 6];
    let cmd = g.check(&pose, Some(&far), 0.001).unwrap();
    assert_eq!(cmd.events.len(), 12);
    for leg in 0..6 {
        assert!(matches!(cmd.events[2 * leg].kind, LimitKind::Stroke { .. }));
        assert!(matches!(
            cmd.events[2 * leg + 1].kind,
            LimitKind::Speed { requested_mm_s, .. } if (requested_mm_s - 200_000.0).abs() < 1e-6
        ));
        assert!((cmd.lengths_mm[leg] - 300.1).abs() < 1e-9);
    }
}

#[test]
fn reachable_names_the_worst_leg_and_the_excess() {
    let g = g();
    g.reachable(&PlatformPose::HOME).unwrap();
    let pose = PlatformPose::from_rpy_deg(DVec3::new(250.0, 0.0, 0.0), 0.0, 0.0, 20.0);
    let lengths = g.leg_lengths(&pose);
    let err = g.reachable(&pose).unwrap_err();
    let StewartError::OutOfStroke {
        leg,
        length_mm,
        limit_mm,
        end,
        excess_mm,
        legs_out,
    } = err.clone()
    else {
        panic!("{err}");
    };
    let expected_out = lengths
        .iter()
        .filter(|&&l| !(270.0..=500.0).contains(&l))
        .count();
    assert_eq!(legs_out, expected_out);
    assert_eq!(length_mm, lengths[leg]);
    let max_excess = lengths
        .iter()
        .map(|&l| (270.0 - l).max(l - 500.0))
        .fold(f64::MIN, f64::max);
    assert!((excess_mm - max_excess).abs() < 1e-12 && excess_mm > 0.0);
    match end {
        StrokeEnd::Min => assert!(limit_mm == 270.0 && length_mm < 270.0),
        StrokeEnd::Max => assert!(limit_mm == 500.0 && length_mm > 500.0),
    }
    let msg = err.to_string();
    assert!(
        msg.contains(&format!("leg {leg}")) && msg.contains("mm"),
        "{msg}"
    );
}

#[test]
fn validate_names_fields_and_reasons() {
    let base = g();
    let cases: Vec<(StewartGeometry, &str, &str)> = vec![
        (
            StewartGeometry {
                base_radius_mm: f64::NAN,
                ..base
            },
            "base_radius_mm",
            "finite",
        ),
        (
            StewartGeometry {
                top_radius_mm: -1.0,
                ..base
            },
            "top_radius_mm",
            "positive",
        ),
        (
            StewartGeometry {
                home_height_mm: 0.0,
                ..base
            },
            "home_height_mm",
            "positive",
        ),
        (
            StewartGeometry {
                min_length_mm: 0.0,
                ..base
            },
            "min_length_mm",
            "positive",
        ),
        (
            StewartGeometry {
                max_length_mm: f64::INFINITY,
                ..base
            },
            "max_length_mm",
            "finite",
        ),
        (
            StewartGeometry {
                max_leg_speed_mm_s: -5.0,
                ..base
            },
            "max_leg_speed_mm_s",
            "positive",
        ),
        (
            StewartGeometry {
                base_pair_half_angle_deg: 0.0,
                ..base
            },
            "base_pair_half_angle_deg",
            "60°",
        ),
        (
            StewartGeometry {
                top_pair_half_angle_deg: 60.0,
                ..base
            },
            "top_pair_half_angle_deg",
            "60°",
        ),
        (
            StewartGeometry {
                top_pair_half_angle_deg: f64::NAN,
                ..base
            },
            "top_pair_half_angle_deg",
            "finite",
        ),
        (
            StewartGeometry {
                min_length_mm: 500.0,
                ..base
            },
            "min_length_mm",
            "less than",
        ),
        (
            StewartGeometry {
                min_length_mm: 600.0,
                ..base
            },
            "min_length_mm",
            "less than",
        ),
        (
            StewartGeometry {
                home_height_mm: 600.0,
                ..base
            },
            "home_height_mm",
            "stroke",
        ),
        (
            StewartGeometry {
                home_height_mm: 100.0,
                ..base
            },
            "home_height_mm",
            "stroke",
        ),
    ];
    for (geom, field, reason) in cases {
        let err = geom.validate("chaser.platform").unwrap_err();
        let msg = err.to_string();
        match &err {
            StewartError::InvalidGeometry { field: f, .. } => {
                assert_eq!(f, &format!("chaser.platform.{field}"), "{msg}");
            }
            other => panic!("{other:?}"),
        }
        assert!(msg.contains(reason), "{msg}");
    }
    let err = StewartGeometry {
        base_radius_mm: -3.0,
        ..base
    }
    .validate("")
    .unwrap_err();
    assert!(err.to_string().starts_with("`base_radius_mm`"), "{err}");
}

#[test]
fn serde_uses_unit_keys_and_rejects_unknown_fields() {
    let json = serde_json::to_string(&g()).unwrap();
    for key in [
        "base_radius_mm",
        "top_radius_mm",
        "base_pair_half_angle_deg",
        "top_pair_half_angle_deg",
        "home_height_mm",
        "min_length_mm",
        "max_length_mm",
        "max_leg_speed_mm_s",
    ] {
        assert!(json.contains(key), "{json}");
    }
    let back: StewartGeometry = serde_json::from_str(&json).unwrap();
    assert_eq!(back, g());
    let extra = json.replace('}', ",\"stroke_mm\":3}");
    let err = serde_json::from_str::<StewartGeometry>(&extra).unwrap_err();
    assert!(err.to_string().contains("stroke_mm"), "{err}");
}

#[test]
fn nan_inputs_give_errors_not_panics() {
    let g = g();
    let home = g.leg_lengths(&PlatformPose::HOME);
    let mut bad = home;
    bad[3] = f64::NAN;
    assert_eq!(
        g.forward(&bad, &PlatformPose::HOME),
        Err(StewartError::NonFinite {
            input: "lengths[3]".into()
        })
    );
    bad[3] = -1.0;
    assert!(matches!(
        g.forward(&bad, &PlatformPose::HOME),
        Err(StewartError::InvalidInput { input, .. }) if input == "lengths[3]"
    ));
    let nan_t = PlatformPose::new(DVec3::new(0.0, f64::NAN, 0.0), DQuat::IDENTITY);
    let nan_q = PlatformPose::new(DVec3::ZERO, DQuat::from_xyzw(0.0, f64::NAN, 0.0, 1.0));
    let zero_q = PlatformPose::new(DVec3::ZERO, DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0));
    assert!(matches!(
        g.forward(&home, &nan_t),
        Err(StewartError::NonFinite { .. })
    ));
    assert!(matches!(
        g.forward(&home, &nan_q),
        Err(StewartError::NonFinite { .. })
    ));
    assert!(matches!(
        g.forward(&home, &zero_q),
        Err(StewartError::InvalidInput { .. })
    ));
    for pose in [nan_t, nan_q] {
        assert!(matches!(
            g.check(&pose, None, 0.04),
            Err(StewartError::NonFinite { .. })
        ));
        assert!(matches!(
            g.reachable(&pose),
            Err(StewartError::NonFinite { .. })
        ));
    }
    assert!(matches!(
        g.check(&zero_q, None, 0.04),
        Err(StewartError::InvalidInput { .. })
    ));
    let p = PlatformPose::HOME;
    let mut prev = home;
    prev[5] = f64::INFINITY;
    assert_eq!(
        g.check(&p, Some(&prev), 0.04),
        Err(StewartError::NonFinite {
            input: "previous_lengths[5]".into()
        })
    );
    assert!(matches!(
        g.check(&p, Some(&home), f64::NAN),
        Err(StewartError::NonFinite { .. })
    ));
    assert!(matches!(
        g.check(&p, Some(&home), 0.0),
        Err(StewartError::InvalidInput { .. })
    ));
    // With no previous lengths the time step is unused.
    assert!(g.check(&p, None, f64::NAN).is_ok());
    // A NaN geometry is caught by validate and does not panic anywhere.
    let nan_g = StewartGeometry {
        top_radius_mm: f64::NAN,
        ..g
    };
    assert!(nan_g.validate("p").is_err());
    assert!(nan_g.forward(&home, &PlatformPose::HOME).is_err());
    assert!(matches!(
        nan_g.reachable(&p),
        Err(StewartError::NonFinite { .. })
    ));
    assert!(matches!(
        nan_g.check(&p, None, 0.04),
        Err(StewartError::NonFinite { .. })
    ));
}

#[test]
fn singular_and_unreachable_inputs_fail_cleanly() {
    let g = g();
    let home = g.leg_lengths(&PlatformPose::HOME);
    // Top plate in the base plane: every leg horizontal, the Jacobian has no z column.
    let flat = PlatformPose::new(DVec3::Z * -350.0, DQuat::IDENTITY);
    assert!(matches!(
        g.forward(&home, &flat),
        Err(StewartError::SingularJacobian { iteration: 0, .. })
    ));
    // Legs of 10 mm cannot join circles of 250 mm and 180 mm.
    let err = g.forward(&[10.0; 6], &PlatformPose::HOME).unwrap_err();
    assert!(
        matches!(
            err,
            StewartError::NoConvergence {
                iterations: FK_MAX_ITERATIONS,
                ..
            }
        ),
        "{err}"
    );
    assert!(solve6([[0.0; 6]; 6], [1.0; 6]).is_err());
}

#[test]
fn solver_matches_a_known_system() {
    let mut rng = Rng(99);
    for _ in 0..200 {
        let a: [[f64; 6]; 6] = std::array::from_fn(|_| std::array::from_fn(|_| rng.unit()));
        let x: [f64; 6] = std::array::from_fn(|_| rng.sym(10.0));
        let b: [f64; 6] = std::array::from_fn(|i| (0..6).map(|k| a[i][k] * x[k]).sum());
        if let Ok(y) = solve6(a, b) {
            let r: [f64; 6] =
                std::array::from_fn(|i| (0..6).map(|k| a[i][k] * y[k]).sum::<f64>() - b[i]);
            assert!(sum_squares(&r).sqrt() < 1e-9, "{r:?}");
        }
    }
    // A permutation needs pivoting: a zero on the diagonal.
    let mut p = [[0.0; 6]; 6];
    for i in 0..6 {
        p[i][(i + 1) % 6] = 1.0;
    }
    let y = solve6(p, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
    assert_eq!(y, [6.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
}
