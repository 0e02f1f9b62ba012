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
use glam::DVec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const PROBLEMS: usize = 1024;

#[allow(dead_code)] // The shared module holds what the tests and the example use too.
mod problems {
    include!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/support/p3p_problems.rs"
    ));
}
use problems::{GEAR, Problem, random_problem};

/// A random triangle about the origin (no offset: the bench's problems as before).
fn random_model(rng: &mut ChaCha8Rng) -> [DVec3; 3] {
    problems::random_model(rng, 0.0)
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
