//! Monte Carlo batches: determinism, resume without duplicates, shards merged into the
//! one-machine summary, refusals; and the CI gate: a 20-run batch of the default scene
//! must not fall significantly below the success rate `results/` records.

use docksim_tests::scene;
use std::path::{Path, PathBuf};

use sim::Scene;
use sim::batch::{BatchOptions, merge, run_batch};

fn opts(out: PathBuf, runs: u64, jobs: usize, shard: (u64, u64)) -> BatchOptions {
    BatchOptions {
        runs,
        seed: 11,
        jobs,
        out,
        shard,
        prediction: None,
        progress: Default::default(),
        whole_frames: false,
        workers: Default::default(),
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn batches_are_deterministic_resumable_and_shardable() {
    let s = scene("z-motion.json");
    let dir = tempfile::tempdir().expect("tmp");
    let a = dir.path().join("a");
    run_batch(&s, &opts(a.clone(), 4, 2, (0, 1))).expect("batch");
    let summary_a = read(&a.join("summary.json"));
    assert_eq!(read(&a.join("runs.jsonl")).lines().count(), 4);
    // Again into the same folder: nothing to do, no duplicate, the same summary.
    run_batch(&s, &opts(a.clone(), 4, 2, (0, 1))).expect("resume");
    assert_eq!(read(&a.join("runs.jsonl")).lines().count(), 4);
    assert_eq!(read(&a.join("summary.json")), summary_a);
    // A half-written last line (a crash) is redone, not duplicated.
    let runs = read(&a.join("runs.jsonl"));
    let mut lines: Vec<&str> = runs.lines().collect();
    let cut = lines.pop().expect("line");
    let mut text = lines.join("\n");
    text.push('\n');
    text.push_str(&cut[..cut.len() / 2]);
    std::fs::write(a.join("runs.jsonl"), text).expect("write");
    run_batch(&s, &opts(a.clone(), 4, 1, (0, 1))).expect("resume after a crash");
    assert_eq!(read(&a.join("summary.json")), summary_a);
    // Shards on "two machines", merged: the same summary as one machine.
    let (s0, s1, m) = (
        dir.path().join("s0"),
        dir.path().join("s1"),
        dir.path().join("m"),
    );
    run_batch(&s, &opts(s0.clone(), 4, 1, (0, 2))).expect("shard 0");
    run_batch(&s, &opts(s1.clone(), 4, 1, (1, 2))).expect("shard 1");
    assert_eq!(read(&s0.join("runs.jsonl")).lines().count(), 2);
    merge(&[s0.clone(), s1.clone()], &m).expect("merge");
    assert_eq!(read(&m.join("summary.json")), summary_a);
    // Another scene into the same folder is refused, naming the folder's batch.
    let other = scene("sim-study.json");
    let e = run_batch(&other, &opts(a.clone(), 4, 1, (0, 1))).expect_err("refused");
    assert!(e.to_string().contains("holds another batch"), "{e}");
    // Shards of different seeds do not merge.
    let s2 = dir.path().join("s2");
    run_batch(
        &s,
        &BatchOptions {
            seed: 12,
            ..opts(s2.clone(), 4, 1, (1, 2))
        },
    )
    .expect("shard");
    let e = merge(&[s0, s2], &dir.path().join("m2")).expect_err("refused");
    assert!(e.to_string().contains("cannot merge"), "{e}");
}

#[test]
fn bad_distributions_are_refused_naming_the_field() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/z-motion.json"),
    )
    .expect("scene");
    for (edit, field) in [
        (
            r#"{"normal": {"mean": 0.0, "sd": -1.0}}"#,
            "randomize.pixel_sigma",
        ),
        (r#"{"uniform": [0.3, 0.2]}"#, "randomize.pixel_sigma"),
        (r#"{"uniform": [-1.0, 1.0]}"#, "randomize.pixel_sigma"),
    ] {
        let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
        v["randomize"]["pixel_sigma"] = serde_json::from_str(edit).expect("edit");
        let e = Scene::parse(&v.to_string(), Path::new("s.json")).expect_err("refused");
        assert!(e.to_string().contains(field), "{e}");
    }
}

/// The CI gate (`results/z-motion-batch/summary.json` was made by
/// `docksim batch scenes/z-motion.json --runs 200 --seed 1 --jobs 2 --out results/z-motion-batch`):
/// the first 20 runs of the same batch, here, must reach the recorded success rate within
/// their own 95 % Wilson interval (the margin: a 20-run estimate's spread).
#[test]
fn ci_gate_small_batch_of_the_default_scene() {
    let recorded: serde_json::Value = serde_json::from_str(&read(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../results/z-motion-batch/summary.json"),
    ))
    .expect("summary");
    let rate = recorded["success_rate"].as_f64().expect("rate");
    let s = scene("z-motion.json");
    let dir = tempfile::tempdir().expect("tmp");
    let o = BatchOptions {
        seed: recorded["master_seed"].as_u64().expect("seed"),
        ..opts(dir.path().join("ci"), 20, 2, (0, 1))
    };
    let summary = run_batch(&s, &o).expect("batch");
    let hi = summary.success_wilson_95[1];
    eprintln!(
        "CI batch: success {} (Wilson {:?}) vs recorded {rate}",
        summary.success_rate, summary.success_wilson_95
    );
    assert!(
        hi >= rate,
        "20-run success interval tops at {hi}, below the recorded {rate}"
    );
}
