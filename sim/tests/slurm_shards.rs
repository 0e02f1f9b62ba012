//! Cluster shards without a cluster (issue 15): `docksim batch` run as a Slurm array task
//! or a Kubernetes indexed pod would run it, the scheduler's variables set by the test;
//! and `merge` copying each run's line byte for byte. The real Slurm is
//! `tests/slurm/smoke.sh`.
//!
//! No episode runs here: each task's folder is filled beforehand with the runs of the
//! shard the task must pick (as a finished task leaves it), so the batch has nothing to
//! do, and a task that picks any other shard is refused ("holds shard i of n of this
//! batch, but this task is shard j of m"); `merge` then proves the shards cover the batch.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const SCENE: &str = "scenes/z-motion.json";
const MASTER: u64 = 5;

/// Every variable the shard selection reads: cleared for each run, so a test run inside
/// a real Slurm job or pod sees only what the test sets.
const SCHEDULER_VARS: [&str; 6] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_MAX",
    "SLURM_ARRAY_TASK_STEP",
    "SLURM_ARRAY_TASK_COUNT",
    "JOB_COMPLETION_INDEX",
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_owned()
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn read_bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `docksim args`, with exactly the scheduler variables `vars`.
fn docksim_env(args: &[&str], vars: &[(&str, String)]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_docksim"));
    c.args(args).current_dir(root());
    for k in SCHEDULER_VARS {
        c.env_remove(k);
    }
    for (k, v) in vars {
        c.env(k, v);
    }
    c.output().expect("runs")
}

/// The variables Slurm sets in task `id` of `sbatch --array=min-max:step`.
fn array_task(id: u64, min: u64, max: u64, step: u64) -> Vec<(&'static str, String)> {
    vec![
        ("SLURM_ARRAY_TASK_ID", id.to_string()),
        ("SLURM_ARRAY_TASK_MIN", min.to_string()),
        ("SLURM_ARRAY_TASK_MAX", max.to_string()),
        ("SLURM_ARRAY_TASK_STEP", step.to_string()),
        (
            "SLURM_ARRAY_TASK_COUNT",
            ((max - min) / step + 1).to_string(),
        ),
    ]
}

/// A run line as a batch writes it, with `x` among its values.
fn run_line(k: u64, x: f64) -> String {
    let line = sim::batch::RunLine {
        index: k,
        seed: sim::batch::run_seed(MASTER, k),
        prediction: true,
        outcome: if k.is_multiple_of(2) {
            "docked"
        } else {
            "missed"
        }
        .into(),
        reason: String::new(),
        docking_error_mm: k.is_multiple_of(2).then_some(x * (1.0 + k as f64)),
        time_to_dock_s: Some(x + k as f64),
        max_prediction_error_mm: None,
        frames: 10,
        frames_located: 10,
        collisions: 0,
        blind_s: None,
        catches_put_off: 0,
        params: serde_json::json!({"frequency_scale": x, "amplitude_scale": 1.0 / (x + k as f64)}),
        wall_s: 0.5,
    };
    serde_json::to_string(&line).expect("JSON")
}

/// The folder a finished task of shard `(i, n)` of a `runs`-run batch leaves.
fn finished_shard(dir: &Path, runs: u64, (i, n): (u64, u64), x: f64) {
    let scene = sim::Scene::load(&root().join(SCENE)).expect("scene");
    let m = sim::batch::Manifest {
        scene: scene.name.clone(),
        scene_hash: sim::batch::scene_hash(&scene),
        master_seed: MASTER,
        runs,
        prediction: None,
        shard: [i, n],
        model_version: sim::batch::MODEL_VERSION,
        renderer: None,
    };
    std::fs::create_dir_all(dir).expect("mkdir");
    std::fs::write(
        dir.join("batch.json"),
        serde_json::to_string_pretty(&m).expect("JSON"),
    )
    .expect("write");
    let mut text = String::new();
    for k in (i..runs).step_by(n as usize) {
        text.push_str(&run_line(k, x));
        text.push('\n');
    }
    std::fs::write(dir.join("runs.jsonl"), text).expect("write");
}

fn batch_args(runs: u64, out: &Path) -> Vec<String> {
    [
        "batch",
        SCENE,
        "--runs",
        &runs.to_string(),
        "--seed",
        &MASTER.to_string(),
        "--out",
        &s(out),
    ]
    .map(str::to_owned)
    .to_vec()
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn refused(o: &Output, what: &str, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{what}: should be refused");
    for n in needles {
        assert!(err.contains(n), "{what}: stderr {err:?} lacks {n:?}");
    }
}

/// Issue 15, item 1: `--array=0-3`, the offset `--array=1-4` and the stepped
/// `--array=0-6:2` each run shards 0-3 of 4, once each: the merge covers the batch.
#[test]
fn offset_and_stepped_slurm_arrays_run_every_shard_once() {
    for (min, max, step) in [(0, 3, 1), (1, 4, 1), (0, 6, 2)] {
        let dir = tempfile::tempdir().expect("tmp");
        let mut folders = Vec::new();
        for (k, id) in (min..=max).step_by(step as usize).enumerate() {
            let out = dir.path().join(format!("shard-{id}"));
            // Task k of the array must pick shard k of 4.
            finished_shard(&out, 8, (k as u64, 4), 0.5);
            let before = read_bytes(&out.join("runs.jsonl"));
            let args = batch_args(8, &out);
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            let o = docksim_env(&args, &array_task(id, min, max, step));
            ok(&o, &format!("--array={min}-{max}:{step}, task {id}"));
            assert_eq!(read_bytes(&out.join("runs.jsonl")), before, "nothing rerun");
            folders.push(s(&out));
        }
        let merged = dir.path().join("all");
        let mut args: Vec<&str> = vec!["merge"];
        args.extend(folders.iter().map(String::as_str));
        args.extend(["--out", merged.to_str().expect("UTF-8")]);
        let o = docksim_env(&args, &[]);
        ok(&o, &format!("merge of --array={min}-{max}:{step}"));
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("merged 8 of 8 planned runs"),
            "{}",
            String::from_utf8_lossy(&o.stdout)
        );
    }
}

/// Issue 15, item 1: a resubmitted task (`sbatch --array=2` of an original `0-3`: Slurm
/// sets COUNT=1) is refused without `--shard-count` and runs its own shard with it; a
/// resubmitted part (`--array=2-3`) that would pick another shard is refused by its
/// folder, naming the folder's shard and the fix.
#[test]
fn a_resubmitted_array_task_runs_its_own_shard_or_is_refused() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("shard-2");
    finished_shard(&out, 8, (2, 4), 0.5);
    let (runs, manifest) = (
        read_bytes(&out.join("runs.jsonl")),
        read_bytes(&out.join("batch.json")),
    );
    let args = batch_args(8, &out);
    let mut args: Vec<&str> = args.iter().map(String::as_str).collect();
    refused(
        &docksim_env(&args, &array_task(2, 2, 2, 1)),
        "--array=2 without --shard-count",
        &["SLURM_ARRAY_TASK_COUNT=1", "resubmitted", "--shard-count N"],
    );
    refused(
        &docksim_env(&args, &array_task(2, 2, 3, 1)),
        "--array=2-3 without --shard-count",
        &[
            "holds shard 2 of 4 of this batch, but this task is shard 0 of 2",
            "--shard-count 4",
        ],
    );
    assert_eq!(
        read_bytes(&out.join("runs.jsonl")),
        runs,
        "the shard intact"
    );
    assert_eq!(read_bytes(&out.join("batch.json")), manifest);
    args.extend(["--shard-count", "4"]);
    ok(
        &docksim_env(&args, &array_task(2, 2, 2, 1)),
        "--array=2 with --shard-count 4",
    );
    ok(
        &docksim_env(&args, &array_task(2, 2, 3, 1)),
        "--array=2-3 with --shard-count 4",
    );
    assert_eq!(read_bytes(&out.join("runs.jsonl")), runs, "nothing rerun");
    // With --shard-count the id is the shard: an id past it is refused.
    let other = dir.path().join("shard-4");
    refused(
        &docksim_env(
            &batch_args(8, &other)
                .iter()
                .map(String::as_str)
                .chain(["--shard-count", "4"])
                .collect::<Vec<_>>(),
            &array_task(4, 1, 4, 1),
        ),
        "--array=1-4 with --shard-count 4, task 4",
        &["SLURM_ARRAY_TASK_ID=4 with --shard-count 4", "--array=0-3"],
    );
    assert!(!other.exists(), "nothing written");
}

/// Issue 15, items 1 and 2: missing, non-integer or inconsistent variables are refused,
/// naming them and the fix, before anything is written (never the whole batch in every
/// task).
#[test]
fn missing_or_inconsistent_slurm_variables_are_refused() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("shard");
    let args = batch_args(8, &out);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let id_only = vec![("SLURM_ARRAY_TASK_ID", "1".to_owned())];
    let mut bad_count = array_task(1, 0, 3, 1);
    bad_count[4].1 = "four".into();
    let mut bad_id = array_task(1, 0, 3, 1);
    bad_id[0].1 = "1.0".into();
    let off_grid = array_task(3, 0, 6, 2);
    // --array=0,3,7: Slurm 22.05 sets MIN 0, MAX 7, STEP 1, COUNT 3 (tests/slurm/smoke.sh).
    let mut list = array_task(3, 0, 7, 1);
    list[4].1 = "3".into();
    for (vars, what, needle) in [
        (&id_only, "no COUNT", "SLURM_ARRAY_TASK_COUNT is not"),
        (&bad_count, "COUNT=four", "SLURM_ARRAY_TASK_COUNT=\"four\""),
        (&bad_id, "ID=1.0", "SLURM_ARRAY_TASK_ID=\"1.0\""),
        (&off_grid, "ID 3 of 0-6:2", "not on the array's grid"),
        (&list, "a list array", "not a regular range"),
    ] {
        refused(&docksim_env(&args, vars), what, &[needle, "--shard-count"]);
        assert!(!out.exists(), "{what}: nothing written");
    }
    let k8s = vec![("JOB_COMPLETION_INDEX", "2".to_owned())];
    refused(
        &docksim_env(&args, &k8s),
        "JOB_COMPLETION_INDEX without --shard-count",
        &["JOB_COMPLETION_INDEX=2", "--shard-count"],
    );
    assert!(!out.exists(), "nothing written");
}

/// Issue 15, item 3: a merged record is its shard's line byte for byte (serde_json's
/// default parser reads 0.9923214713934793 as ...791: re-serializing would change it).
#[test]
fn merge_copies_each_run_line_byte_for_byte() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let (s0, s1, all) = (d.join("s0"), d.join("s1"), d.join("all"));
    let x = 0.992_321_471_393_479_3;
    finished_shard(&s0, 6, (0, 2), x);
    finished_shard(&s1, 6, (1, 2), x);
    let o = docksim_env(&["merge", &s(&s1), &s(&s0), "--out", &s(&all)], &[]);
    ok(&o, "merge");
    let text = |p: &Path| String::from_utf8(read_bytes(p)).expect("UTF-8");
    let merged = text(&all.join("runs.jsonl"));
    let mut want: Vec<String> = [&s0, &s1]
        .iter()
        .flat_map(|p| {
            text(&p.join("runs.jsonl"))
                .lines()
                .map(str::to_owned)
                .collect::<Vec<_>>()
        })
        .collect();
    want.sort_by_key(|l| {
        serde_json::from_str::<serde_json::Value>(l).expect("JSON")["index"]
            .as_u64()
            .expect("index")
    });
    assert!(merged.contains("0.9923214713934793"), "{merged}");
    let got: Vec<&str> = merged.lines().collect();
    assert_eq!(
        got, want,
        "merged lines are the shards' own, in index order"
    );
    assert!(merged.ends_with('\n'));
}
