use super::*;
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const METHODS: [P3pMethod; 2] = [P3pMethod::Grunert, P3pMethod::LambdaTwist];

mod problems {
    include!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/support/p3p_problems.rs"
    ));
}
use problems::{GEAR, Problem, conditioning, random_problem, random_rotation};

fn random_model(rng: &mut ChaCha8Rng) -> [DVec3; 3] {
    problems::random_model(rng, 200.0)
}

fn well_posed(rng: &mut ChaCha8Rng, gear: bool) -> Problem {
    loop {
        let model = if gear { GEAR } else { random_model(rng) };
        let p = random_problem(rng, model);
        if conditioning(&p) > 1e-4 {
            return p;
        }
    }
}

fn mat_max_abs(m: DMat3) -> f64 {
    m.to_cols_array().iter().fold(0.0, |a, e| a.max(e.abs()))
}

fn max_point_error(a: &[DVec3; 3], b: &[DVec3; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).length()).fold(0.0, f64::max)
}

/// Every candidate: positive depths, points on the bearings (< 1e-9 rad), model sides
/// reproduced (1e-9 relative), proper rotation, and the pose maps the model onto the points.
fn check_candidates(p: &Problem, sols: &P3pSolutions) {
    for s in sols {
        for i in 0..3 {
            assert!(s.depths[i] > 0.0);
            assert!((s.points[i] - p.bearings[i].normalize() * s.depths[i]).length() < 1e-9);
            let q = s.cam_from_model.point(p.model[i]);
            assert!(
                (q - s.points[i]).length() < 1e-9,
                "pose off by {:e}",
                (q - s.points[i]).length()
            );
            let angle = q.cross(p.bearings[i]).length().atan2(q.dot(p.bearings[i]));
            assert!(angle < 1e-9, "reprojection angle {angle:e}");
            let j = (i + 1) % 3;
            let lm = (p.model[i] - p.model[j]).length();
            let lc = (s.points[i] - s.points[j]).length();
            assert!(((lc - lm) / lm).abs() < 1e-9, "side {lc} vs {lm}");
        }
        let r = s.cam_from_model.rotation;
        assert!(mat_max_abs(r.transpose() * r - DMat3::IDENTITY) < 1e-9);
        assert!((r.determinant() - 1.0).abs() < 1e-9);
    }
}

#[test]
fn random_problems_contain_the_truth() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for n in 0..20_000 {
        let p = well_posed(&mut rng, n % 2 == 0);
        for m in METHODS {
            let sols = m.solve(&p.bearings, &p.model).unwrap();
            check_candidates(&p, &sols);
            let err = sols
                .iter()
                .map(|s| max_point_error(&s.points, &p.points))
                .fold(f64::INFINITY, f64::min);
            assert!(
                err < 1e-6,
                "{}: problem {n}: truth missed by {err:e} mm ({} candidates)",
                m.name(),
                sols.len()
            );
        }
    }
}

#[test]
fn solvers_agree() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for n in 0..20_000 {
        let p = well_posed(&mut rng, n % 3 == 0);
        let g = grunert(&p.bearings, &p.model).unwrap();
        let l = lambda_twist(&p.bearings, &p.model).unwrap();
        assert_eq!(
            g.len(),
            l.len(),
            "problem {n}: grunert {g:?}\nlambda twist {l:?}"
        );
        for s in &g {
            assert!(
                l.iter()
                    .any(|o| max_point_error(&o.points, &s.points) < 1e-6),
                "problem {n}: grunert candidate {s:?} not in lambda twist's {l:?}"
            );
        }
    }
}

#[test]
fn gear_in_front_of_the_camera() {
    // Gear 400 mm ahead, facing the camera, and tilted 20° about its y axis.
    for (r, t) in [
        (DMat3::IDENTITY, DVec3::new(0.0, 0.0, 400.0)),
        (DMat3::from_rotation_y(0.35), DVec3::new(30.0, -50.0, 300.0)),
    ] {
        let points = GEAR.map(|m| r * m + t);
        let p = Problem {
            model: GEAR,
            bearings: points.map(|q| q * 3.0),
            points,
        };
        for m in METHODS {
            let sols = m.solve(&p.bearings, &p.model).unwrap();
            check_candidates(&p, &sols);
            let best = sols
                .iter()
                .min_by(|a, b| {
                    max_point_error(&a.points, &points)
                        .total_cmp(&max_point_error(&b.points, &points))
                })
                .unwrap();
            assert!(max_point_error(&best.points, &points) < 1e-9);
            assert!(mat_max_abs(best.cam_from_model.rotation - r) < 1e-12);
            assert!((best.cam_from_model.translation_mm - t).length() < 1e-9);
        }
    }
}

#[test]
fn degenerate_inputs_are_errors() {
    let b = [
        DVec3::new(0.1, 0.0, 1.0),
        DVec3::new(0.0, 0.2, 1.0),
        DVec3::new(-0.1, -0.1, 1.0),
    ];
    let collinear = [
        DVec3::ZERO,
        DVec3::new(100.0, 0.0, 0.0),
        DVec3::new(250.0, 0.0, 0.0),
    ];
    let coincident = [DVec3::ONE, DVec3::ONE, DVec3::new(0.0, 50.0, 0.0)];
    let parallel = [b[0], b[0] * 7.0, b[2]];
    let anti = [b[0], b[1], -b[1]];
    let nan = [b[0], DVec3::new(f64::NAN, 0.0, 1.0), b[2]];
    let inf = [b[0], b[1], DVec3::new(0.0, f64::INFINITY, 1.0)];
    let zero = [DVec3::ZERO, b[1], b[2]];
    for m in METHODS {
        for model in [collinear, coincident] {
            match m.solve(&b, &model) {
                Err(P3pError::DegenerateModel { area_mm2 }) => assert!(area_mm2 < 1e-6),
                other => panic!("{other:?}"),
            }
        }
        let nan_model = [GEAR[0], DVec3::NAN, GEAR[2]];
        assert!(matches!(
            m.solve(&b, &nan_model),
            Err(P3pError::DegenerateModel { .. })
        ));
        for bearings in [parallel, anti, nan, inf, zero] {
            assert_eq!(m.solve(&bearings, &GEAR), Err(P3pError::DegenerateBearings));
        }
    }
    let e = P3pError::DegenerateModel { area_mm2: 0.0 };
    assert!(e.to_string().contains("collinear"));
}

#[test]
fn bearing_scale_is_irrelevant() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let p = well_posed(&mut rng, true);
    for m in METHODS {
        let a = m.solve(&p.bearings, &p.model).unwrap();
        for k in [1e-150, 1e-3, 1e3, 1e150] {
            let b = m.solve(&p.bearings.map(|v| v * k), &p.model).unwrap();
            assert_eq!(a.len(), b.len());
            for x in &a {
                assert!(
                    b.iter()
                        .any(|y| max_point_error(&x.points, &y.points) < 1e-9)
                );
            }
        }
    }
}

#[test]
fn align_triangle_is_exact() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..100 {
        let model = random_model(&mut rng);
        let r = random_rotation(&mut rng);
        let t = DVec3::new(rng.random_range(-1e3..1e3), 0.0, rng.random_range(0.0..1e3));
        let cam = model.map(|m| r * m + t);
        let a = align_triangle(&model, &cam).unwrap();
        assert!(mat_max_abs(a.rotation - r) < 1e-12);
        assert!((a.translation_mm - t).length() < 1e-9);
    }
    assert!(align_triangle(&[DVec3::ZERO; 3], &GEAR).is_none());
}

#[test]
fn cubic_root_picks_the_best_separated_root() {
    for a in [1.0, -2.5, 1e-6, 3e5] {
        // (x - 1)(x - 2)(x - 10): largest |h'| at 10.
        assert!((cubic_root(a, -13.0 * a, 32.0 * a, -20.0 * a) - 10.0).abs() < 1e-12);
        // (x + 7)(x - 1)(x - 1.5): at -7.
        assert!((cubic_root(a, 4.5 * a, -16.0 * a, 10.5 * a) + 7.0).abs() < 1e-12);
        // One real root: (x - 3)(x² + 1).
        assert!((cubic_root(a, -3.0 * a, a, -3.0 * a) - 3.0).abs() < 1e-12);
        assert_eq!(cubic_root(a, 0.0, 0.0, 0.0), 0.0);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..100_000 {
        let x = rng.random_range(-1.0..1.0) * 10f64.powf(rng.random_range(-300.0..300.0));
        let rel = ((cbrt(x) - x.cbrt()) / x.cbrt()).abs();
        assert!(rel < 1e-14 || x == 0.0, "cbrt({x:e}) off by {rel:e}");
    }
}

#[test]
fn method_names_and_serde() {
    assert_eq!(P3pMethod::default(), P3pMethod::LambdaTwist);
    for m in METHODS {
        let json = serde_json::to_string(&m).unwrap();
        assert_eq!(json, format!("\"{}\"", m.name()));
        assert_eq!(serde_json::from_str::<P3pMethod>(&json).unwrap(), m);
    }
}

fn finite_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -1e3..1e3f64,
        1 => proptest::num::f64::NORMAL | proptest::num::f64::ZERO | proptest::num::f64::SUBNORMAL,
        1 => Just(0.0),
    ]
}

fn vec3() -> impl Strategy<Value = DVec3> {
    (finite_f64(), finite_f64(), finite_f64()).prop_map(|(x, y, z)| DVec3::new(x, y, z))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2048))]
    #[test]
    fn finite_inputs_never_panic_or_nan(
        b in proptest::array::uniform3(vec3()),
        m in proptest::array::uniform3(vec3()),
    ) {
        for method in METHODS {
            match method.solve(&b, &m) {
                Ok(sols) => {
                    prop_assert!(sols.len() <= 4);
                    for s in &sols {
                        prop_assert!(s.points.iter().all(|p| p.is_finite()));
                        prop_assert!(s.depths.iter().all(|d| d.is_finite() && *d > 0.0));
                        prop_assert!(s.cam_from_model.is_finite());
                    }
                }
                Err(P3pError::DegenerateBearings | P3pError::DegenerateModel { .. }) => {}
            }
        }
    }
}
