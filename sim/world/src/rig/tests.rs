use super::*;

fn world(timing: PhysicsTiming, gravity_m_s2: DVec3) -> PhysicsWorld {
    PhysicsWorld {
        gravity: gravity_m_s2.as_vec3(),
        integration_parameters: timing.integration_parameters(),
        ..PhysicsWorld::default()
    }
}

fn rig_in(world: &mut PhysicsWorld, config: &RigConfig, mount: &RigMount) -> StewartRig {
    StewartRig::new(
        &StewartGeometry::default(),
        config,
        mount,
        &mut world.bodies,
        &mut world.colliders,
        &mut world.impulse_joints,
    )
    .unwrap()
}

/// Position error (mm) and rotation error (degrees) between two poses.
fn pose_error(a: &PlatformPose, b: &PlatformPose) -> (f64, f64) {
    let dt = (a.translation_mm - b.translation_mm).length();
    let dq = a.rotation * b.rotation.inverse();
    (dt, dq.angle_between(DQuat::IDENTITY).to_degrees())
}

/// The first tuned timing and its gains for `leg_model`.
fn tuned_for(leg_model: LegModel) -> (PhysicsTiming, MotorGains) {
    let t = TUNED.iter().find(|t| t.0 == leg_model).unwrap();
    let timing = PhysicsTiming {
        dt_s: t.1 as f64 * 1e-6,
        substeps: t.2,
        pgs_iterations: t.3,
    };
    (timing, MotorGains::tuned(leg_model, timing).unwrap())
}

fn assert_paper_step(r: &StepResponse, what: &str) {
    let (os, ts) = (r.overshoot_pct, r.settling_s);
    let verdict = r.verdict();
    assert!(verdict.overshoot_within, "{what}: overshoot {os:.2} %");
    assert!(verdict.settling_within, "{what}: settling {ts:.4} s");
    assert!(verdict.all_within());
    assert!(
        (r.final_mm - 1.0).abs() < 0.005,
        "{what}: final {} mm",
        r.final_mm
    );
}

/// A response with the given overshoot and settling time (the rest unused).
fn response(overshoot_pct: f64, settling_s: f64) -> StepResponse {
    StepResponse {
        overshoot_pct,
        settling_s,
        rise_s: 0.004,
        final_mm: 1.0,
        samples: vec![(0.0, 0.0)],
    }
}

#[test]
fn step_verdict_holds_each_figure_within_twenty_per_cent_of_the_paper() {
    assert_eq!(
        PAPER_TOLERANCE_TEXT,
        format!("±{:.0} %", PAPER_TOLERANCE * 100.0)
    );
    let both = StepVerdict {
        overshoot_within: true,
        settling_within: true,
    };
    assert_eq!(response(9.6, 0.014).verdict(), both);
    // Just inside the band on either side (9.6 ± 1.92 %, 0.014 ± 0.0028 s).
    assert_eq!(response(7.7, 0.0113).verdict(), both);
    assert_eq!(response(11.5, 0.0167).verdict(), both);
    // Just outside, each figure on its own.
    let v = response(11.6, 0.014).verdict();
    assert!(!v.overshoot_within && v.settling_within && !v.all_within());
    let v = response(7.6, 0.014).verdict();
    assert!(!v.overshoot_within && v.settling_within);
    let v = response(9.6, 0.0169).verdict();
    assert!(v.overshoot_within && !v.settling_within && !v.all_within());
    let v = response(9.6, 0.0111).verdict();
    assert!(v.overshoot_within && !v.settling_within);
    // A response that never settles, or a NaN, is never within.
    let v = response(f64::NAN, f64::INFINITY).verdict();
    assert_eq!(
        v,
        StepVerdict {
            overshoot_within: false,
            settling_within: false,
        }
    );
    assert_eq!(StepVerdict::of(&response(9.6, 0.014)), both);
    // The bounds themselves are inside (the binary's old `within`: `<=`).
    assert!(within_paper_tolerance(12.0, 10.0));
    assert!(within_paper_tolerance(8.0, 10.0));
    assert!(!within_paper_tolerance(12.000001, 10.0));
}

#[test]
fn step_response_matches_the_paper() {
    let g = StewartGeometry::default();
    let t = PhysicsTiming::default();
    let r = step_response(&g, MotorGains::default(), t.dt_s, t.substeps, Axis::Z, 1.0).unwrap();
    assert_paper_step(&r, "one-body, default timing");
    // Tight around the tuned values, so a drifting model shows up here first.
    assert!((r.overshoot_pct - 9.6).abs() < 0.5, "{}", r.overshoot_pct);
    assert!((r.settling_s - 0.014).abs() < 0.001, "{}", r.settling_s);
    assert!(r.rise_s > 0.002 && r.rise_s < 0.008, "{}", r.rise_s);
    assert_eq!(r.samples.len(), (RECORD_S / t.dt_s).round() as usize + 1);
    assert_eq!(r.samples[0], (0.0, 0.0));
    // Every tuned entry.
    for &(leg_model, ..) in &TUNED {
        let (timing, gains) = tuned_for(leg_model);
        let config = RigConfig {
            leg_model,
            gains,
            ..RigConfig::default()
        };
        let r = step_response_with(&g, &config, timing, Axis::Z, 1.0).unwrap();
        assert_paper_step(&r, &format!("{leg_model:?} at {timing:?}"));
    }
    // A lateral step rings more (the legs lean only 25° from vertical, so sideways the
    // same leg gains give ζ ≈ 0.6·√(Σu_x² / Σu_z²) ≈ 0.2) but settles on the command.
    let r = step_response(&g, MotorGains::default(), t.dt_s, t.substeps, Axis::X, 1.0).unwrap();
    assert!((r.final_mm - 1.0).abs() < 0.01, "{}", r.final_mm);
    assert!(
        (30.0..70.0).contains(&r.overshoot_pct),
        "{}",
        r.overshoot_pct
    );
    assert!(r.settling_s < 0.75 * RECORD_S, "{}", r.settling_s);
    // A negative step mirrors it.
    let r = step_response(&g, MotorGains::default(), t.dt_s, t.substeps, Axis::Z, -1.0).unwrap();
    assert!((r.final_mm + 1.0).abs() < 0.005, "{}", r.final_mm);
    assert!((r.overshoot_pct - 9.6).abs() < 1.0, "{}", r.overshoot_pct);
    assert!(step_response(&g, MotorGains::default(), 0.0, 2, Axis::Z, 1.0).is_err());
    assert!(step_response(&g, MotorGains::default(), 1e-3, 2, Axis::Z, f64::NAN).is_err());
}

#[test]
fn gain_formulas_follow_the_second_order_model() {
    let zeta = MotorGains::damping_ratio_for_overshoot(9.6);
    assert!((zeta - 0.598).abs() < 5e-4, "{zeta}");
    // The prototype's numbers (DESIGN.md): ~3 kg, u_z of the default geometry.
    let g = StewartGeometry::default();
    let u_z = g.leg_vectors(&PlatformPose::HOME)[0].z;
    let gains = MotorGains::for_step_response(3.0, u_z, 9.6, 0.014);
    let wn = 4.0 / (zeta * 0.014);
    let m_eff = gains.stiffness_n_per_m * 6.0 * u_z * u_z / (wn * wn);
    assert!((m_eff - 3.0).abs() < 1e-9);
    let zeta_back = gains.damping_n_s_per_m * 6.0 * u_z * u_z / (2.0 * wn * 3.0);
    assert!((zeta_back - zeta).abs() < 1e-12);
    // Same order as the measured tuning (coarse solving only softens it).
    let tuned = MotorGains::default();
    let ratio = tuned.stiffness_n_per_m / gains.stiffness_n_per_m;
    assert!((0.7..2.0).contains(&ratio), "{ratio}");
    assert_eq!(
        MotorGains::tuned(LegModel::OneBody, PhysicsTiming::default()),
        Some(MotorGains::default())
    );
    assert_eq!(
        MotorGains::tuned(
            LegModel::OneBody,
            PhysicsTiming {
                dt_s: 3e-3,
                ..PhysicsTiming::default()
            }
        ),
        None
    );
}

/// Commands `target` as a step, runs `steps`, and returns the worst joint gap seen.
fn run_to(
    world: &mut PhysicsWorld,
    rig: &mut StewartRig,
    target: &PlatformPose,
    steps: usize,
) -> f64 {
    let cmd = rig
        .set_pose_target(&mut world.impulse_joints, target, None)
        .unwrap();
    assert!(!cmd.is_clamped(), "{cmd:?}");
    let mut worst_gap = 0.0_f64;
    for _ in 0..steps {
        world.step();
        let gaps = rig.joint_gaps_mm(&world.bodies);
        worst_gap = gaps.iter().copied().fold(worst_gap, f64::max);
    }
    worst_gap
}

#[test]
fn commanded_pose_is_reached_with_closed_joints_and_fk_agrees() {
    let g = StewartGeometry::default();
    let target = PlatformPose::from_rpy_deg(DVec3::new(6.0, -4.0, 6.93), 2.0, -2.0, 1.0);
    let (t_mm, r_deg) = pose_error(&target, &PlatformPose::HOME);
    assert!(
        (t_mm - 10.0).abs() < 0.01 && (r_deg - 3.0).abs() < 0.05,
        "{t_mm} {r_deg}"
    );
    let cases = [
        (LegModel::OneBody, RigMount::upright(DVec3::ZERO), true),
        (
            LegModel::OneBody,
            RigMount::hanging(DVec3::new(400.0, 0.0, 1200.0)),
            false,
        ),
        (
            LegModel::TwoBody,
            RigMount::upright(DVec3::new(0.0, 0.0, 50.0)),
            false,
        ),
    ];
    for (leg_model, mount, colliders) in cases {
        let what = format!("{leg_model:?} at {mount:?}");
        let (timing, gains) = tuned_for(leg_model);
        let config = RigConfig {
            leg_model,
            colliders,
            gains,
            ..RigConfig::default()
        };
        let mut w = world(timing, config.gravity_m_s2);
        let mut rig = rig_in(&mut w, &config, &mount);
        assert_eq!(
            rig.colliders().len(),
            if colliders { 8 } else { 0 },
            "{what}"
        );
        // Built at home, it holds home against gravity: to a few micrometres with one
        // body per leg (4.1 µm at 2 ms / 1 / 6, 1.1 µm at 1 ms); the two-body legs' one
        // sweep per substep leaves ~0.02 mm.
        let gap_home = run_to(&mut w, &mut rig, &PlatformPose::HOME, 200);
        let (sag, tilt) = pose_error(&rig.top_pose(&w.bodies), &PlatformPose::HOME);
        let sag_limit = match leg_model {
            LegModel::OneBody => 0.005,
            LegModel::TwoBody => 0.03,
        };
        assert!(
            sag < sag_limit && tilt < 0.001,
            "{what}: sag {sag} mm, tilt {tilt}°"
        );
        // 10 mm / 3° as a step: reached within 0.05 mm / 0.05° after 0.5 s. The step
        // saturates the motors (250 N) and opens the joints for a few steps: 0.11 mm at
        // 2 ms / 1 / 6 (0.018 mm at 1 ms / 1 / 6, 0.05 mm at 2 ms / 1 / 8); the
        // commands of an episode are smooth and open them by 5 µm (module docs).
        let steps = (0.5 / timing.dt_s).round() as usize;
        let gap = run_to(&mut w, &mut rig, &target, steps).max(gap_home);
        let actual = rig.top_pose(&w.bodies);
        let (e_mm, e_deg) = pose_error(&actual, &target);
        assert!(e_mm < 0.05 && e_deg < 0.05, "{what}: {e_mm} mm, {e_deg}°");
        assert!(gap < 0.15, "{what}: joint gap {gap} mm");
        // The leg encoders and forward kinematics give the same pose back.
        let lengths = rig.measured_lengths(&w.bodies);
        let ik = g.leg_lengths(&actual);
        for leg in 0..6 {
            assert!((lengths[leg] - ik[leg]).abs() < 0.01, "{what}: leg {leg}");
        }
        let fk = g.forward(&lengths, &target).unwrap();
        let (f_mm, f_deg) = pose_error(&fk, &actual);
        assert!(f_mm < 0.05 && f_deg < 0.05, "{what}: FK {f_mm} mm {f_deg}°");
        // The top body really is where the mount says: its world position.
        let top_world = to_mm(w.bodies[rig.top()].translation());
        let expected = mount.to_world(DVec3::Z * g.home_height_mm + actual.translation_mm);
        assert!((top_world - expected).length() < 1e-6, "{what}");
    }
}

#[test]
fn gravity_offset_removes_the_sag() {
    let timing = PhysicsTiming::default();
    let sag = |offset: bool, mount: RigMount| {
        let config = RigConfig {
            gravity_m_s2: if offset {
                DVec3::new(0.0, 0.0, -9.81)
            } else {
                DVec3::ZERO
            },
            colliders: false,
            ..RigConfig::default()
        };
        let mut w = world(timing, DVec3::new(0.0, 0.0, -9.81));
        let mut rig = rig_in(&mut w, &config, &mount);
        run_to(&mut w, &mut rig, &PlatformPose::HOME, 300);
        rig.top_pose(&w.bodies).translation_mm
    };
    let upright = sag(false, RigMount::default());
    // Standing, it sinks along its own −z; hanging, it stretches along its +z (down).
    assert!(
        upright.z < -0.03 && upright.truncate().length() < 0.005,
        "{upright}"
    );
    let hanging = sag(false, RigMount::hanging(DVec3::ZERO));
    assert!(hanging.z > 0.03, "{hanging}");
    let (a, b) = (
        sag(true, RigMount::default()),
        sag(true, RigMount::hanging(DVec3::ZERO)),
    );
    // What is left is the 12-joint loop's unconverged solve (4 µm at 2 ms / 1 / 6: the
    // module docs), not sag: without the offset it is 0.03 mm or more.
    assert!(a.length() < 0.005 && a.z.abs() < 0.003, "{a}");
    assert!(b.length() < 0.005 && b.z.abs() < 0.003, "{b}");
}

#[test]
fn feed_forward_reduces_the_tracking_lag() {
    // The target's heave, paper IV-B: 19 mm at 0.15 Hz, commanded every step, speeded
    // up 4× so the lag is clear.
    let g = StewartGeometry::default();
    let timing = PhysicsTiming::default();
    let (amp, w_rad) = (19.0, 2.0 * std::f64::consts::PI * 0.6);
    let pose_at = |t: f64| PlatformPose::new(DVec3::Z * amp * (w_rad * t).sin(), DQuat::IDENTITY);
    let lag = |feed_forward: bool| {
        let config = RigConfig {
            colliders: false,
            ..RigConfig::default()
        };
        let mut w = world(timing, config.gravity_m_s2);
        let mut rig = rig_in(&mut w, &config, &RigMount::default());
        let mut worst = 0.0_f64;
        for k in 0..1000 {
            // Commanded as the testbed does (`Testbed::command_target_moving`): the pose
            // at the step's start with its leg speeds. Rapier's motor is implicit Euler
            // of k·(x_t + dt·v_t − x') + c·(v_t − v'), so the command at the step's end
            // with feed-forward would lead by dt·v (0.14 mm at 2 ms).
            let t = k as f64 * timing.dt_s;
            let h = 1e-4;
            let (a, b) = (
                g.leg_lengths(&pose_at(t + h)),
                g.leg_lengths(&pose_at(t - h)),
            );
            let v: [f64; 6] = std::array::from_fn(|i| (a[i] - b[i]) / (2.0 * h));
            rig.set_pose_target(
                &mut w.impulse_joints,
                &pose_at(t),
                feed_forward.then_some(v),
            )
            .unwrap();
            w.step();
            if k > 200 {
                let t_end = t + timing.dt_s;
                let e = (rig.top_pose(&w.bodies).translation_mm - pose_at(t_end).translation_mm)
                    .length();
                worst = worst.max(e);
            }
        }
        worst
    };
    let (without, with) = (lag(false), lag(true));
    // Measured at 2 ms: 0.0048 mm with, 0.23 mm without.
    assert!(with < 0.1 * without, "with {with} mm, without {without} mm");
    assert!(with < 0.01, "{with}");
}

#[test]
fn stepping_is_deterministic() {
    let run = || {
        let config = RigConfig::default();
        let mut w = world(PhysicsTiming::default(), config.gravity_m_s2);
        let mut rig = rig_in(
            &mut w,
            &config,
            &RigMount::hanging(DVec3::new(0.0, 0.0, 900.0)),
        );
        let mut trace = Vec::new();
        for k in 0..500 {
            if k % 40 == 0 {
                let s = k as f64 / 500.0;
                let pose = PlatformPose::from_rpy_deg(
                    DVec3::new(5.0 * s, -3.0, 8.0 * s),
                    s,
                    -2.0 * s,
                    3.0,
                );
                rig.set_pose_target(&mut w.impulse_joints, &pose, None)
                    .unwrap();
            }
            w.step();
        }
        for h in [rig.top()].into_iter().chain(rig.cylinders()) {
            let p = w.bodies[h].position();
            trace.extend(p.translation.to_array().map(f32::to_bits));
            trace.extend(p.rotation.to_array().map(f32::to_bits));
        }
        trace
    };
    let (a, b) = (run(), run());
    assert_eq!(a.len(), 7 * 7);
    assert_eq!(a, b);
}

#[test]
fn commands_beyond_the_limits_are_clamped_and_reported() {
    let g = StewartGeometry::default();
    let config = RigConfig {
        colliders: false,
        ..RigConfig::default()
    };
    let mut w = world(PhysicsTiming::default(), config.gravity_m_s2);
    let mut rig = rig_in(&mut w, &config, &RigMount::default());
    // 200 mm up: every leg past the maximum; the motors get the stroke end.
    let up = PlatformPose::new(DVec3::Z * 200.0, DQuat::IDENTITY);
    let cmd = rig
        .set_pose_target(&mut w.impulse_joints, &up, Some([50.0; 6]))
        .unwrap();
    assert_eq!(cmd.events.len(), 6, "{cmd:?}");
    assert!(
        cmd.events
            .iter()
            .all(|e| matches!(e.kind, LimitKind::Stroke { limit_mm, .. } if limit_mm == 500.0))
    );
    assert_eq!(cmd.lengths_mm, [500.0; 6]);
    assert_eq!(rig.commanded_lengths(), [500.0; 6]);
    for h in rig.leg_joints() {
        let motor = w
            .impulse_joints
            .get(h)
            .unwrap()
            .data
            .motor(JointAxis::LinX)
            .unwrap();
        // The target is the stroke end plus a gravity offset of well under a mm, and a
        // clamped leg gets no feed-forward.
        assert!(
            (motor.target_pos - 0.5).abs() < 1e-3,
            "{}",
            motor.target_pos
        );
        assert_eq!(motor.target_vel, 0.0);
        assert_eq!(motor.model, MotorModel::ForceBased);
    }
    for _ in 0..600 {
        w.step();
    }
    // It goes to the stroke end and stops there.
    for (leg, l) in rig.measured_lengths(&w.bodies).iter().enumerate() {
        assert!((l - 500.0).abs() < 0.05, "leg {leg}: {l}");
    }
    // Too-fast feed-forward is clamped to the leg speed and reported.
    let cmd = rig
        .set_pose_target(
            &mut w.impulse_joints,
            &PlatformPose::HOME,
            Some([0.0, 0.0, 150.0, 0.0, -120.0, 0.0]),
        )
        .unwrap();
    assert_eq!(cmd.events.len(), 2, "{cmd:?}");
    assert_eq!(cmd.events[0].leg, 2);
    assert!(
        matches!(cmd.events[1].kind, LimitKind::Speed { requested_mm_s, limit_mm_s } if requested_mm_s == -120.0 && limit_mm_s == 100.0)
    );
    let v = |leg: usize, w: &PhysicsWorld| {
        w.impulse_joints
            .get(rig.leg_joints()[leg])
            .unwrap()
            .data
            .motor(JointAxis::LinX)
            .unwrap()
            .target_vel
    };
    assert!((v(2, &w) - 0.1).abs() < 1e-7 && (v(4, &w) + 0.1).abs() < 1e-7);
    // With a command period, the speed clamp applies from the last command.
    let mut rig2 = {
        let config = RigConfig {
            command_period_s: Some(0.04),
            colliders: false,
            ..RigConfig::default()
        };
        let mut w2 = world(PhysicsTiming::default(), config.gravity_m_s2);
        let rig = rig_in(&mut w2, &config, &RigMount::default());
        (rig, w2)
    };
    let cmd = rig2
        .0
        .set_pose_target(
            &mut rig2.1.impulse_joints,
            &PlatformPose::new(DVec3::Z * 10.0, DQuat::IDENTITY),
            None,
        )
        .unwrap();
    let home = g.leg_lengths(&PlatformPose::HOME);
    assert_eq!(cmd.events.len(), 6);
    for (l, h) in cmd.lengths_mm.iter().zip(home) {
        assert!((l - (h + 4.0)).abs() < 1e-9);
    }
    // Bad input is an error and touches no motor.
    let before = rig.commanded_lengths();
    let motor_before = *w
        .impulse_joints
        .get(rig.leg_joints()[0])
        .unwrap()
        .data
        .motor(JointAxis::LinX)
        .unwrap();
    let nan = PlatformPose::new(DVec3::new(f64::NAN, 0.0, 0.0), DQuat::IDENTITY);
    assert!(
        rig.set_pose_target(&mut w.impulse_joints, &nan, None)
            .is_err()
    );
    let mut bad_v = [0.0; 6];
    bad_v[3] = f64::INFINITY;
    assert!(matches!(
        rig.set_pose_target(&mut w.impulse_joints, &PlatformPose::HOME, Some(bad_v)),
        Err(StewartError::NonFinite { input }) if input == "leg_velocity_mm_s[3]"
    ));
    assert_eq!(rig.commanded_lengths(), before);
    assert_eq!(
        *w.impulse_joints
            .get(rig.leg_joints()[0])
            .unwrap()
            .data
            .motor(JointAxis::LinX)
            .unwrap(),
        motor_before
    );
    // A geometry or start pose that cannot be built is refused.
    let mut w3 = world(PhysicsTiming::default(), config.gravity_m_s2);
    let bad = StewartGeometry {
        min_length_mm: 600.0,
        ..g
    };
    assert!(
        StewartRig::new(
            &bad,
            &config,
            &RigMount::default(),
            &mut w3.bodies,
            &mut w3.colliders,
            &mut w3.impulse_joints
        )
        .is_err()
    );
    assert!(
        StewartRig::new_at(
            &g,
            &config,
            &RigMount::default(),
            &up,
            &mut w3.bodies,
            &mut w3.colliders,
            &mut w3.impulse_joints
        )
        .is_err()
    );
    let bad_config = RigConfig {
        max_force_n: 0.0,
        ..config
    };
    let err = StewartRig::new(
        &g,
        &bad_config,
        &RigMount::default(),
        &mut w3.bodies,
        &mut w3.colliders,
        &mut w3.impulse_joints,
    )
    .unwrap_err();
    assert!(err.to_string().contains("rig.max_force_n"), "{err}");
    let bad_mount = RigMount {
        rotation: DQuat::from_xyzw(0.0, 0.0, 0.0, 2.0),
        ..RigMount::default()
    };
    assert!(
        StewartRig::new(
            &g,
            &config,
            &bad_mount,
            &mut w3.bodies,
            &mut w3.colliders,
            &mut w3.impulse_joints,
        )
        .is_err()
    );
    assert!(w3.bodies.is_empty() && w3.impulse_joints.is_empty() && w3.colliders.is_empty());
}

#[test]
fn built_at_a_pose_it_starts_there() {
    let g = StewartGeometry::default();
    let pose = PlatformPose::from_rpy_deg(DVec3::new(-20.0, 15.0, -30.0), -4.0, 3.0, 10.0);
    for leg_model in [LegModel::OneBody, LegModel::TwoBody] {
        let config = RigConfig {
            leg_model,
            ..RigConfig::default()
        };
        let mut w = world(PhysicsTiming::default(), config.gravity_m_s2);
        let mount = RigMount::hanging(DVec3::new(10.0, 20.0, 800.0));
        let rig = StewartRig::new_at(
            &g,
            &config,
            &mount,
            &pose,
            &mut w.bodies,
            &mut w.colliders,
            &mut w.impulse_joints,
        )
        .unwrap();
        let (e_mm, e_deg) = pose_error(&rig.top_pose(&w.bodies), &pose);
        assert!(e_mm < 1e-3 && e_deg < 1e-3, "{leg_model:?}: {e_mm} {e_deg}");
        assert!(rig.joint_gaps_mm(&w.bodies).iter().all(|&d| d < 1e-3));
        let ik = g.leg_lengths(&pose);
        for (m, l) in rig.measured_lengths(&w.bodies).iter().zip(ik) {
            assert!((m - l).abs() < 1e-3);
        }
        assert_eq!(rig.commanded_lengths(), ik);
        let (bodies, joints) = match leg_model {
            LegModel::OneBody => (8, 12),
            LegModel::TwoBody => (14, 18),
        };
        assert_eq!((w.bodies.len(), w.impulse_joints.len()), (bodies, joints));
        assert_eq!(rig.pistons().is_some(), leg_model == LegModel::TwoBody);
        assert!(w.bodies.iter().all(|(_, b)| !b.is_sleeping()));
        assert!(w.bodies[rig.base()].is_fixed());
        assert_eq!(rig.mount(), &mount);
        assert_eq!(rig.geometry(), &g);
        assert_eq!(rig.config(), &config);
        let _ = (rig.base_joints(), rig.top_joints());
    }
}

fn env_timings(default: &str) -> Vec<PhysicsTiming> {
    std::env::var("RIG_TIMINGS")
        .unwrap_or(default.to_owned())
        .split(',')
        .map(|p| {
            let v: Vec<&str> = p.split('/').collect();
            PhysicsTiming {
                dt_s: v[0].parse().unwrap(),
                substeps: v[1].parse().unwrap(),
                pgs_iterations: v[2].parse().unwrap(),
            }
        })
        .collect()
}

fn env_leg_model() -> LegModel {
    match std::env::var("RIG_LEGS").as_deref() {
        Ok("two") => LegModel::TwoBody,
        _ => LegModel::OneBody,
    }
}

/// Fixed-point tuning of the gains toward 9.6 % / 14 ms: `RIG_TIMINGS=dt/substeps/pgs,…
/// RIG_LEGS=one|two cargo test -p sim --lib world::rig::tests::tune -- --ignored
/// --nocapture`. Each round maps the measured overshoot and settling to (ζ, ωn) of a
/// second-order model and scales k by (ωn target / ωn)² and c by ζωn target / ζωn.
#[test]
#[ignore]
fn tune() {
    let g = StewartGeometry::default();
    let zeta_t = MotorGains::damping_ratio_for_overshoot(PAPER_OVERSHOOT_PCT);
    let wn_t = 4.0 / (zeta_t * PAPER_SETTLING_S);
    let leg_model = env_leg_model();
    for timing in env_timings("1e-3/2/2") {
        let mut gains = MotorGains::tuned(leg_model, timing).unwrap_or_default();
        for it in 0..10 {
            let config = RigConfig {
                gains,
                leg_model,
                ..RigConfig::default()
            };
            let r = step_response_with(&g, &config, timing, Axis::Z, 1.0).unwrap();
            println!(
                "{leg_model:?} {timing:?} it {it} k {:.0} c {:.1}: os {:.2}% ts {:.4}s \
                     rise {:.4}s final {:.5}mm",
                gains.stiffness_n_per_m,
                gains.damping_n_s_per_m,
                r.overshoot_pct,
                r.settling_s,
                r.rise_s,
                r.final_mm,
            );
            let zeta_m = MotorGains::damping_ratio_for_overshoot(r.overshoot_pct.max(0.5));
            let wn_m = 4.0 / (zeta_m * r.settling_s);
            gains.stiffness_n_per_m *= (wn_t / wn_m).powi(2);
            gains.damping_n_s_per_m *= (zeta_t * wn_t) / (zeta_m * wn_m);
        }
    }
}

/// µs per physics step of one platform holding home (best of 3 × 2000 steps), by leg
/// model, timing and colliders: `cargo test --release -p sim --lib
/// world::rig::tests::cost -- --ignored --nocapture` (`RIG_TIMINGS` as for `tune`).
#[test]
#[ignore]
fn cost() {
    let g = StewartGeometry::default();
    for leg_model in [LegModel::OneBody, LegModel::TwoBody] {
        for (colliders, commanding) in [(false, false), (true, false), (true, true)] {
            for timing in env_timings("1e-3/1/6,1e-3/1/4,1e-3/2/2,1e-3/4/1") {
                let config = RigConfig {
                    colliders,
                    leg_model,
                    ..RigConfig::default()
                };
                let mut best = f64::MAX;
                for _ in 0..3 {
                    let mut w = world(timing, config.gravity_m_s2);
                    let mut rig = rig_in(&mut w, &config, &RigMount::default());
                    for _ in 0..100 {
                        w.step();
                    }
                    let n = 2000;
                    let t0 = std::time::Instant::now();
                    for k in 0..n {
                        if commanding {
                            // A new pose and feed-forward every step (the target's
                            // heave), which also costs the IK and the offsets.
                            let t = k as f64 * timing.dt_s;
                            let pose = PlatformPose::new(
                                DVec3::Z * 19.0 * (0.94 * t).sin(),
                                DQuat::IDENTITY,
                            );
                            let v = g.leg_vectors(&pose).map(|u| u.z * 17.9 * (0.94 * t).cos());
                            rig.set_pose_target(&mut w.impulse_joints, &pose, Some(v))
                                .unwrap();
                        }
                        w.step();
                    }
                    best = best.min(t0.elapsed().as_secs_f64() / n as f64 * 1e6);
                }
                println!(
                    "{leg_model:?} colliders {colliders} commanded every step {commanding} \
                         {timing:?}: {best:.1} µs/step, {:.1} µs per simulated ms",
                    best / (timing.dt_s * 1e3)
                );
            }
        }
    }
}

#[test]
fn the_rig_kept_joint_circles_give_the_geometry_numbers_exactly() {
    // The rig's own inverse kinematics and its command path use the joint circles it
    // kept at construction: both must give the geometry's numbers, bit for bit.
    let g = StewartGeometry::default();
    let config = RigConfig {
        colliders: false,
        ..RigConfig::default()
    };
    let mut w = world(PhysicsTiming::default(), config.gravity_m_s2);
    let mut rig = rig_in(&mut w, &config, &RigMount::default());
    for (k, pose) in [
        PlatformPose::HOME,
        PlatformPose::from_rpy_deg(DVec3::new(6.0, -4.0, 6.93), 2.0, -2.0, 1.0),
        PlatformPose::from_rpy_deg(DVec3::new(-11.0, 3.5, -19.0), -4.0, 3.0, -7.5),
    ]
    .iter()
    .enumerate()
    {
        assert_eq!(rig.leg_lengths(pose), g.leg_lengths(pose), "pose {k}");
        let cmd = rig
            .set_pose_target(&mut w.impulse_joints, pose, None)
            .unwrap();
        assert_eq!(cmd, g.check(pose, None, 0.0).unwrap(), "pose {k}");
    }
}
