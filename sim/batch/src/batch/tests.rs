use std::collections::BTreeMap;

use serde_json::json;

use super::{
    BatchError, MODEL_VERSION, Manifest, RunLine, mcnemar_exact, run_seed, shard_from,
    shard_from_env, summary, wilson,
};

/// The shard of a task with the variables `vars` and the options `index`/`count`.
fn shard_with(
    vars: &[(&str, &str)],
    index: Option<u64>,
    count: Option<u64>,
) -> Result<(u64, u64), BatchError> {
    let map: BTreeMap<String, String> = vars
        .iter()
        .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
        .collect();
    shard_from_env(index, count, &|k| map.get(k).cloned())
}

/// The variables Slurm sets in task `id` of `--array=min-max:step`.
fn array_task(id: u64, min: u64, max: u64, step: u64) -> Vec<(&'static str, String)> {
    let count = (max - min) / step + 1;
    vec![
        ("SLURM_ARRAY_TASK_ID", id.to_string()),
        ("SLURM_ARRAY_TASK_MIN", min.to_string()),
        ("SLURM_ARRAY_TASK_MAX", max.to_string()),
        ("SLURM_ARRAY_TASK_STEP", step.to_string()),
        ("SLURM_ARRAY_TASK_COUNT", count.to_string()),
    ]
}

#[test]
fn slurm_arrays_of_any_range_and_step_give_every_shard_once() {
    for (min, max, step) in [(0, 3, 1), (1, 4, 1), (0, 6, 2), (5, 14, 3), (0, 49, 1)] {
        let count = (max - min) / step + 1;
        let mut seen = Vec::new();
        for id in (min..=max).step_by(step as usize) {
            let vars = array_task(id, min, max, step);
            let vars: Vec<(&str, &str)> = vars.iter().map(|(k, v)| (*k, v.as_str())).collect();
            let (i, n) = shard_with(&vars, None, None)
                .unwrap_or_else(|e| panic!("--array={min}-{max}:{step} task {id}: {e}"));
            assert_eq!(n, count, "--array={min}-{max}:{step} task {id}");
            seen.push(i);
        }
        assert_eq!(
            seen,
            (0..count).collect::<Vec<_>>(),
            "--array={min}-{max}:{step}"
        );
    }
    // Explicit options win over the environment.
    let vars = array_task(1, 1, 4, 1);
    let vars: Vec<(&str, &str)> = vars.iter().map(|(k, v)| (*k, v.as_str())).collect();
    assert_eq!(
        shard_with(&vars, Some(3), Some(5)).expect("explicit"),
        (3, 5)
    );
    // With --shard-count the id is the shard: a resubmitted task keeps its shard.
    let again = array_task(2, 2, 2, 1);
    let again: Vec<(&str, &str)> = again.iter().map(|(k, v)| (*k, v.as_str())).collect();
    assert_eq!(
        shard_with(&again, None, Some(4)).expect("resubmitted"),
        (2, 4)
    );
    // ... and without it, it is refused rather than run as the whole batch.
    let e = shard_with(&again, None, None).expect_err("one-task array");
    assert!(e.to_string().contains("--shard-count N"), "{e}");
    let e = shard_with(&vars[..1], None, Some(1)).expect_err("id 1 of --shard-count 1");
    assert!(e.to_string().contains("must be below 1"), "{e}");
}

#[test]
fn inconsistent_slurm_variables_are_refused_naming_them() {
    let full = [
        ("SLURM_ARRAY_TASK_ID", "2"),
        ("SLURM_ARRAY_TASK_MIN", "0"),
        ("SLURM_ARRAY_TASK_MAX", "6"),
        ("SLURM_ARRAY_TASK_STEP", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "4"),
    ];
    let with = |k: &str, v: Option<&'static str>| -> Vec<(&'static str, &'static str)> {
        let mut out: Vec<(&'static str, &'static str)> = full
            .iter()
            .copied()
            .filter(|(name, _)| *name != k)
            .collect();
        if let Some(v) = v {
            out.push((full.iter().find(|(n, _)| *n == k).expect("known").0, v));
        }
        out
    };
    assert_eq!(shard_with(&full, None, None).expect("consistent"), (1, 4));
    for (vars, needle) in [
        (
            with("SLURM_ARRAY_TASK_COUNT", None),
            "SLURM_ARRAY_TASK_COUNT is not",
        ),
        (
            with("SLURM_ARRAY_TASK_COUNT", Some("four")),
            "SLURM_ARRAY_TASK_COUNT=\"four\"",
        ),
        (
            with("SLURM_ARRAY_TASK_COUNT", Some("")),
            "SLURM_ARRAY_TASK_COUNT=\"\"",
        ),
        (
            with("SLURM_ARRAY_TASK_ID", Some("2a")),
            "SLURM_ARRAY_TASK_ID=\"2a\"",
        ),
        (
            with("SLURM_ARRAY_TASK_MIN", None),
            "SLURM_ARRAY_TASK_MIN is not",
        ),
        (
            with("SLURM_ARRAY_TASK_STEP", None),
            "SLURM_ARRAY_TASK_STEP is not",
        ),
        (
            with("SLURM_ARRAY_TASK_STEP", Some("0")),
            "a count or step of 0",
        ),
        (
            with("SLURM_ARRAY_TASK_ID", Some("3")),
            "not on the array's grid",
        ),
        (
            with("SLURM_ARRAY_TASK_MIN", Some("4")),
            "not on the array's grid",
        ),
        (
            with("SLURM_ARRAY_TASK_ID", Some("8")),
            "not a regular range",
        ),
        (
            with("SLURM_ARRAY_TASK_MAX", Some("9")),
            "not a regular range",
        ),
        (with("SLURM_ARRAY_TASK_COUNT", Some("1")), "resubmitted"),
    ] {
        let e = shard_with(&vars, None, None).expect_err(needle).to_string();
        assert!(e.contains(needle), "{vars:?}: {e}");
        assert!(
            e.contains("--shard-count"),
            "{vars:?}: the fix is named: {e}"
        );
    }
    // Without MAX (not needed) the others still decide.
    assert_eq!(
        shard_with(&with("SLURM_ARRAY_TASK_MAX", None), None, None).expect("no MAX"),
        (1, 4)
    );
    // Kubernetes: the index needs --shard-count; a non-integer one is refused.
    let k8s = [("JOB_COMPLETION_INDEX", "3")];
    assert_eq!(
        shard_with(&k8s, None, Some(5)).expect("indexed job"),
        (3, 5)
    );
    assert!(shard_with(&k8s, None, None).is_err());
    assert!(shard_with(&[("JOB_COMPLETION_INDEX", "x")], None, Some(5)).is_err());
    // No environment: the whole batch, or shard 0 of --shard-count.
    assert_eq!(shard_with(&[], None, None).expect("plain"), (0, 1));
}

#[test]
fn wilson_matches_known_values() {
    // 8 of 10: Wilson 95 % [0.490, 0.943].
    let (lo, hi) = wilson(8, 10);
    assert!(
        (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
        "{lo} {hi}"
    );
    assert_eq!(wilson(0, 0), (0.0, 1.0));
    let (lo, hi) = wilson(20, 20);
    assert!(hi == 1.0 && (lo - 0.8389).abs() < 1e-3, "{lo}");
}

#[test]
fn mcnemar_exact_matches_the_binomial() {
    // b = 9, c = 1: 2·P(X ≤ 1 | n = 10) = 2·11/1024.
    assert!((mcnemar_exact(9, 1) - 22.0 / 1024.0).abs() < 1e-12);
    assert_eq!(mcnemar_exact(0, 0), 1.0);
    assert_eq!(mcnemar_exact(5, 5), 1.0);
}

#[test]
fn seeds_are_distinct_and_stable() {
    let a: Vec<u64> = (0..1000).map(|k| run_seed(7, k)).collect();
    let set: std::collections::HashSet<_> = a.iter().collect();
    assert_eq!(set.len(), 1000);
    assert_eq!(run_seed(7, 3), run_seed(7, 3));
    assert_ne!(run_seed(7, 3), run_seed(8, 3));
}

#[test]
fn shards_partition_the_indices() {
    assert_eq!(shard_from(Some(2), Some(4)).unwrap(), (2, 4));
    assert!(shard_from(Some(4), Some(4)).is_err());
    assert!(shard_from(Some(1), None).is_err());
}

#[test]
fn summary_ignores_duplicates_and_wall_time() {
    let m = Manifest {
        scene: "s".into(),
        scene_hash: "h".into(),
        master_seed: 1,
        runs: 3,
        prediction: None,
        shard: [0, 1],
        model_version: MODEL_VERSION,
        renderer: None,
    };
    let line = |i: u64, o: &str, e: Option<f64>, w: f64| RunLine {
        docking_error_mm: e,
        wall_s: w,
        ..RunLine::failed(i, i, true, o, String::new(), json!({}))
    };
    let a = vec![
        line(0, "docked", Some(1.0), 0.1),
        line(1, "missed", None, 0.2),
        line(2, "docked", Some(3.0), 0.3),
    ];
    let b = vec![
        line(2, "docked", Some(3.0), 9.0),
        line(0, "docked", Some(1.0), 8.0),
        line(1, "missed", None, 7.0),
        line(1, "missed", None, 7.0),
    ];
    assert_eq!(summary(&m, &a), summary(&m, &b));
    let s = summary(&m, &a);
    assert_eq!(s.outcomes["docked"], 2);
    assert_eq!(s.docking_error_mm.p50, Some(2.0));
}
