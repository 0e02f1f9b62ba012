//! Statistics of the two P3P solvers (`controller::pose::p3p`) over random well-posed problems.
//!
//! ```text
//! cargo run --release -p controller --example p3p_stats -- [N=1000000] [--out results/p3p_stats.json] [--seed S]
//! ```
//!
//! Sampling (`ChaCha8Rng::seed_from_u64(S)`, S = 20240601 unless `--seed` is given; one problem
//! stream shared by both solvers):
//! - model: even problems use the gear triangle A = (−140.83, 0, 0), B = (99.17, 100, 0),
//!   C = (99.17, −100, 0) mm (frame O2 at its circumcentre); odd problems a random triangle
//!   with vertices uniform in a 300 mm cube, every side >= 50 mm and every angle >= 10°,
//!   shifted by a uniform offset in [−200, 200]³ mm;
//! - pose: a uniform random rotation (normalized Gaussian quaternion); the model centroid at a
//!   distance uniform in [260, 520] mm, in a direction uniform over the 30° cone around the
//!   optical axis (+z); resampled until every point has z > 20 mm;
//! - bearings: the image-plane points (x/z, y/z, 1) (not normalized), noise-free.
//!
//! Per solver it reports: how often the true solution is among the candidates (largest point
//! error below 1e-6 × the distance of the farthest keypoint), the histogram of the number of
//! candidates, the candidates that are wrong (a pose-mapped model point more than 1e-9 rad off
//! its bearing, or a side length off by more than 1e-6 relative), the median / p99 / max of the
//! true solution's error (mm, over the problems where it was found; also over those that are not
//! near-critical), and the mean time per solve (including the timer's overhead).
//! Problems whose depth equations are near-critical (|det J| / Π|rows of J| < 1e-4 at the true
//! depths, i.e. close to a double root) are counted separately, and so are misses among them.

use std::time::Instant;

use controller::pose::p3p::{P3pMethod, P3pSolutions};
use glam::DVec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SEED: u64 = 20240601;
const FOUND_REL: f64 = 1e-6;
const ANGLE_MAX: f64 = 1e-9;
const SIDE_REL_MAX: f64 = 1e-6;
const NEAR_CRITICAL: f64 = 1e-4;

mod problems {
    include!(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/support/p3p_problems.rs"
    ));
}
use problems::{GEAR, Problem, conditioning, random_problem};

fn random_model(rng: &mut ChaCha8Rng) -> [DVec3; 3] {
    problems::random_model(rng, 200.0)
}

#[derive(Default)]
struct Stats {
    found: u64,
    missed: u64,
    missed_near_critical: u64,
    errors: u64,
    histogram: [u64; 5],
    wrong: u64,
    true_errors: Vec<f64>,
    true_errors_well: Vec<f64>,
    nanos: u128,
}

impl Stats {
    fn record(
        &mut self,
        p: &Problem,
        near_critical: bool,
        sols: &Result<P3pSolutions, impl Sized>,
    ) {
        let Ok(sols) = sols else {
            self.errors += 1;
            self.missed += 1;
            self.missed_near_critical += u64::from(near_critical);
            return;
        };
        self.histogram[sols.len()] += 1;
        let scale = p.points.iter().map(|q| q.length()).fold(0.0, f64::max);
        let mut best = f64::INFINITY;
        for s in sols {
            let err = (0..3)
                .map(|i| (s.points[i] - p.points[i]).length())
                .fold(0.0, f64::max);
            best = best.min(err);
            let bad = (0..3).any(|i| {
                let q = s.cam_from_model.point(p.model[i]);
                let angle = q.cross(p.bearings[i]).length().atan2(q.dot(p.bearings[i]));
                let j = (i + 1) % 3;
                let lm = (p.model[i] - p.model[j]).length();
                let lc = (s.points[i] - s.points[j]).length();
                let side_ok = ((lc - lm) / lm).abs() <= SIDE_REL_MAX;
                // NaN counts as wrong.
                !(angle <= ANGLE_MAX && side_ok)
            });
            self.wrong += u64::from(bad);
        }
        if best < FOUND_REL * scale {
            self.found += 1;
            self.true_errors.push(best);
            if !near_critical {
                self.true_errors_well.push(best);
            }
        } else {
            self.missed += 1;
            self.missed_near_critical += u64::from(near_critical);
        }
    }

    fn json(&mut self, n: u64) -> serde_json::Value {
        let summary = |v: &mut Vec<f64>| {
            v.sort_unstable_by(f64::total_cmp);
            let q = |f: f64| -> f64 {
                if v.is_empty() {
                    f64::NAN
                } else {
                    v[((v.len() - 1) as f64 * f).round() as usize]
                }
            };
            serde_json::json!({ "median": q(0.5), "p99": q(0.99),
                "max": v.last().copied().unwrap_or(f64::NAN) })
        };
        let all = summary(&mut self.true_errors);
        let well = summary(&mut self.true_errors_well);
        let total: u64 = self.histogram.iter().sum();
        let candidates: u64 = self
            .histogram
            .iter()
            .enumerate()
            .map(|(k, c)| k as u64 * c)
            .sum();
        serde_json::json!({
            "truth_found": self.found,
            "truth_found_fraction": self.found as f64 / n as f64,
            "truth_missed": self.missed,
            "truth_missed_near_critical": self.missed_near_critical,
            "errors": self.errors,
            "solutions_histogram": { "0": self.histogram[0], "1": self.histogram[1],
                "2": self.histogram[2], "3": self.histogram[3], "4": self.histogram[4] },
            "mean_solutions": candidates as f64 / total.max(1) as f64,
            "candidates": candidates,
            "wrong_candidates": self.wrong,
            "true_error_mm": all,
            "true_error_mm_not_near_critical": well,
            "mean_ns_per_solve": self.nanos as f64 / n as f64,
        })
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut n: u64 = 1_000_000;
    let mut out: Option<String> = None;
    let mut seed = SEED;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--out" {
            out = Some(args.next().ok_or("--out needs a path")?);
        } else if a == "--seed" {
            seed = args
                .next()
                .ok_or("--seed needs a value")?
                .parse()
                .map_err(|e| format!("--seed: {e}"))?;
        } else if let Some(path) = a.strip_prefix("--out=") {
            out = Some(path.to_owned());
        } else {
            n = a.parse().map_err(|e| format!("N: {e}"))?;
        }
    }

    let methods = [P3pMethod::LambdaTwist, P3pMethod::Grunert];
    let mut stats: [Stats; 2] = Default::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut near_critical = 0u64;
    for k in 0..n {
        let model = if k % 2 == 0 {
            GEAR
        } else {
            random_model(&mut rng)
        };
        let p = random_problem(&mut rng, model);
        let critical = conditioning(&p) < NEAR_CRITICAL;
        near_critical += u64::from(critical);
        for (m, st) in methods.iter().zip(stats.iter_mut()) {
            let t0 = Instant::now();
            let sols = std::hint::black_box(m.solve(&p.bearings, &p.model));
            st.nanos += t0.elapsed().as_nanos();
            st.record(&p, critical, &sols);
        }
    }

    let mut solvers = serde_json::Map::new();
    for (m, st) in methods.iter().zip(stats.iter_mut()) {
        solvers.insert(m.name().to_owned(), st.json(n));
    }
    let report = serde_json::json!({
        "problems": n,
        "seed": seed,
        "sampling": "even: gear triangle, odd: random triangle (300 mm cube, sides >= 50 mm, \
            angles >= 10 deg, offset <= 200 mm); uniform rotation; centroid 260-520 mm away \
            within 30 deg of +z; all z > 20 mm; bearings (x/z, y/z, 1), noise-free",
        "found_threshold": "max point error < 1e-6 x distance of the farthest keypoint",
        "wrong_threshold": "pose-mapped point > 1e-9 rad off its bearing, or a side off by > 1e-6 relative",
        "near_critical_threshold": "|det J| / prod |rows of J| < 1e-4 at the true depths",
        "near_critical_problems": near_critical,
        "solvers": solvers,
    });
    let text = serde_json::to_string_pretty(&report)?;
    println!("{text}");
    if let Some(path) = out {
        if let Some(dir) = std::path::Path::new(&path).parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(&path, text + "\n")?;
        eprintln!("wrote {path}");
    }
    Ok(())
}
