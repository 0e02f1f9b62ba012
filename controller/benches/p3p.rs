//! Time per P3P solve: our Lambda Twist and Grunert (`controller::pose::p3p`) against the
//! `lambda-twist` 0.7 crate (rust-cv, nalgebra), on the same 1024 pre-generated random
//! well-posed problems, one solve per iteration, cycling through the set (the result is kept
//! in place and passed to `black_box` by reference, so no solver pays for copying it).
//!
//! ```text
//! cargo bench -p controller --bench p3p --features baseline
//! ```
//!
//! Problems (seed 1): even ones use the gear triangle, odd ones a random triangle (300 mm cube,
//! sides >= 50 mm, angles >= 10°); uniform random rotation; centroid 260-520 mm away within 30°
//! of the optical axis; every point at z > 20 mm; bearings (x/z, y/z, 1), noise-free.

use std::hint::black_box;

use controller::pose::p3p::{grunert, lambda_twist};
use criterion::{Criterion, criterion_group, criterion_main};
use cv_core::nalgebra::{Unit, Vector3, Vector4};
use cv_core::sample_consensus::Estimator;
use cv_core::{FeatureWorldMatch, Pose, WorldPoint};
use glam::{DMat3, DQuat, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const GEAR: [DVec3; 3] = [
    DVec3::new(-140.83, 0.0, 0.0),
    DVec3::new(99.17, 100.0, 0.0),
    DVec3::new(99.17, -100.0, 0.0),
];
const PROBLEMS: usize = 1024;

struct Problem {
    model: [DVec3; 3],
    bearings: [DVec3; 3],
    points: [DVec3; 3],
}

fn random_model(rng: &mut ChaCha8Rng) -> [DVec3; 3] {
    loop {
        let mut p = || {
            DVec3::new(
                rng.random_range(-150.0..150.0),
                rng.random_range(-150.0..150.0),
                rng.random_range(-150.0..150.0),
            )
        };
        let m = [p(), p(), p()];
        if (0..3).all(|i| {
            let (a, b, c) = (m[i], m[(i + 1) % 3], m[(i + 2) % 3]);
            (b - a).length() >= 50.0 && (b - a).angle_between(c - a) >= 10f64.to_radians()
        }) {
            return m;
        }
    }
}

fn random_problem(rng: &mut ChaCha8Rng, model: [DVec3; 3]) -> Problem {
    let centroid = (model[0] + model[1] + model[2]) / 3.0;
    loop {
        let mut n = || rng.sample::<f64, _>(StandardNormal);
        let r = DMat3::from_quat(DQuat::from_xyzw(n(), n(), n(), n()).normalize());
        let d = rng.random_range(260.0..520.0);
        let cos_t = 1.0 - rng.random::<f64>() * (1.0 - 30f64.to_radians().cos());
        let phi = rng.random_range(0.0..std::f64::consts::TAU);
        let sin_t = (1.0 - cos_t * cos_t).sqrt();
        let t = d * DVec3::new(sin_t * phi.cos(), sin_t * phi.sin(), cos_t) - r * centroid;
        let points = model.map(|m| r * m + t);
        if points.iter().all(|p| p.z > 20.0) {
            return Problem {
                model,
                bearings: points.map(|p| p / p.z),
                points,
            };
        }
    }
}

type CrateInput = [FeatureWorldMatch<Unit<Vector3<f64>>>; 3];

fn crate_input(p: &Problem) -> CrateInput {
    std::array::from_fn(|i| {
        let (b, m) = (p.bearings[i], p.model[i]);
        FeatureWorldMatch(
            Unit::new_normalize(Vector3::new(b.x, b.y, b.z)),
            WorldPoint(Vector4::new(m.x, m.y, m.z, 1.0)),
        )
    })
}

/// Problems where the crate's candidates contain the true pose (max point error < 1e-6 mm).
fn crate_truth_found(problems: &[Problem], inputs: &[CrateInput]) -> usize {
    let solver = lambda_twist::LambdaTwist::new();
    problems
        .iter()
        .zip(inputs)
        .filter(|(p, input)| {
            solver.estimate(input.iter().copied()).iter().any(|pose| {
                let iso = pose.isometry();
                (0..3).all(|i| {
                    let m = p.model[i];
                    let q = iso * cv_core::nalgebra::Point3::new(m.x, m.y, m.z);
                    (DVec3::new(q.x, q.y, q.z) - p.points[i]).length() < 1e-6
                })
            })
        })
        .count()
}

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let problems: Vec<Problem> = (0..PROBLEMS)
        .map(|k| {
            let model = if k % 2 == 0 {
                GEAR
            } else {
                random_model(&mut rng)
            };
            random_problem(&mut rng, model)
        })
        .collect();
    let inputs: Vec<CrateInput> = problems.iter().map(crate_input).collect();
    eprintln!(
        "truth among the candidates (max point error < 1e-6 mm), of {PROBLEMS}: ours lambda_twist {}, \
         ours grunert {}, lambda-twist crate {}",
        problems
            .iter()
            .filter(|p| found(p, &lambda_twist(&p.bearings, &p.model)))
            .count(),
        problems
            .iter()
            .filter(|p| found(p, &grunert(&p.bearings, &p.model)))
            .count(),
        crate_truth_found(&problems, &inputs),
    );

    let mut group = c.benchmark_group("p3p");
    let mut k = 0;
    group.bench_function("lambda_twist (ours)", |b| {
        b.iter(|| {
            let p = &problems[k];
            k = (k + 1) % PROBLEMS;
            let r = lambda_twist(black_box(&p.bearings), black_box(&p.model));
            black_box(&r);
        });
    });
    group.bench_function("grunert (ours)", |b| {
        b.iter(|| {
            let p = &problems[k];
            k = (k + 1) % PROBLEMS;
            let r = grunert(black_box(&p.bearings), black_box(&p.model));
            black_box(&r);
        });
    });
    let solver = lambda_twist::LambdaTwist::new();
    group.bench_function("lambda-twist crate 0.7", |b| {
        b.iter(|| {
            let input = &inputs[k];
            k = (k + 1) % PROBLEMS;
            let r = solver.estimate(black_box(input).iter().copied());
            black_box(&r);
        });
    });
    group.finish();
}

fn found(
    p: &Problem,
    sols: &Result<controller::pose::p3p::P3pSolutions, controller::pose::p3p::P3pError>,
) -> bool {
    sols.as_ref().is_ok_and(|s| {
        s.iter()
            .any(|s| (0..3).all(|i| (s.points[i] - p.points[i]).length() < 1e-6))
    })
}

criterion_group!(benches, bench);
criterion_main!(benches);
