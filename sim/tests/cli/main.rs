//! The `docksim` command line end to end: each command on the shipped scenes and frames, its
//! refusals and errors (tests by concern in the modules below; helpers here).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_owned()
}

fn docksim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_docksim"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("runs")
}

fn locate_json(image: &str) -> serde_json::Value {
    let out = docksim(&["locate", "scenes/z-motion.json", image]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// `v` without its timings (they differ from run to run).
fn untimed(mut v: serde_json::Value) -> serde_json::Value {
    v.as_object_mut().expect("an object").remove("timing_ms");
    v
}

fn fails_with(args: &[&str], needle: &str) {
    let out = docksim(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{args:?} should fail");
    assert!(
        err.contains(needle),
        "{args:?}: stderr {err:?} lacks {needle:?}"
    );
    assert!(out.stdout.is_empty(), "{args:?}: printed a result");
}

/// Writes the z-motion scene with `edit` applied to its JSON into `dir`.
fn edited(dir: &Path, name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let text = std::fs::read_to_string(root().join("scenes/z-motion.json")).expect("scene");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    edit(&mut v);
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(&v).expect("JSON")).expect("write");
    path.display().to_string()
}

const SCENE: &str = "scenes/z-motion.json";

/// A batch folder written by hand, as `docksim batch SCENE --seed master --runs runs`
/// (shard `shard`) leaves it, holding the runs `indices` (seeds from `seed_master`).
fn fake_batch(
    dir: &Path,
    master: u64,
    runs: u64,
    shard: (u64, u64),
    indices: &[u64],
    seed_master: u64,
) {
    let scene = sim::Scene::load(&root().join(SCENE)).expect("scene");
    let m = sim::batch::Manifest {
        scene: scene.name.clone(),
        scene_hash: sim::batch::scene_hash(&scene),
        master_seed: master,
        runs,
        prediction: None,
        shard: [shard.0, shard.1],
        model_version: sim::batch::MODEL_VERSION,
        renderer: None,
    };
    std::fs::create_dir_all(dir).expect("mkdir");
    std::fs::write(
        dir.join("batch.json"),
        serde_json::to_string_pretty(&m).expect("JSON"),
    )
    .expect("write");
    std::fs::write(dir.join("runs.jsonl"), run_lines(indices, seed_master)).expect("write");
}

/// Sets (`Some`) or removes (`None`) the `key` of the JSON manifest `path`.
fn set_manifest_key(path: &Path, key: &str, value: Option<serde_json::Value>) {
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(path).expect("read")).expect("JSON");
    let o = v.as_object_mut().expect("an object");
    match value {
        Some(x) => o.insert(key.into(), x),
        None => o.remove(key),
    };
    std::fs::write(path, serde_json::to_string_pretty(&v).expect("JSON")).expect("write");
}

fn run_lines(indices: &[u64], seed_master: u64) -> String {
    let mut text = String::new();
    for &k in indices {
        let line = sim::batch::RunLine {
            index: k,
            seed: sim::batch::run_seed(seed_master, k),
            prediction: true,
            outcome: if k % 2 == 0 { "docked" } else { "missed" }.into(),
            reason: String::new(),
            docking_error_mm: (k % 2 == 0).then_some(1.0 + k as f64),
            time_to_dock_s: None,
            max_prediction_error_mm: None,
            frames: 10,
            frames_located: 10,
            collisions: 0,
            blind_s: None,
            catches_put_off: 0,
            params: serde_json::json!({}),
            wall_s: 0.5,
        };
        text.push_str(&serde_json::to_string(&line).expect("JSON"));
        text.push('\n');
    }
    text
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn read_bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The z-motion scene cut to a 0.3 s episode: a run takes a fraction of a second.
fn short_scene(dir: &Path) -> String {
    edited(dir, "short.json", |v| {
        v["episode"]["duration_s"] = 0.3.into()
    })
}

/// `docksim ARGS` with files limited to `blocks` × 512 bytes (RLIMIT_FSIZE through dash's
/// `ulimit -f`) and SIGXFSZ ignored, so that a write past the limit fails with EFBIG as on
/// a full disk (and the process is not killed).
fn docksim_fsize_limited(blocks: u32, args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ && ulimit -f {blocks} && exec \"$0\" \"$@\""
        ))
        .arg(env!("CARGO_BIN_EXE_docksim"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("runs")
}

fn partial_files(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d)
            .expect("ls")
            .map(|e| e.expect("entry"))
        {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.to_string_lossy().ends_with(".partial") {
                found.push(p);
            }
        }
    }
    found
}

/// Every file under `dir`, relative, with its bytes (the lock file left out).
fn tree(dir: &Path) -> std::collections::BTreeMap<PathBuf, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d)
            .expect("ls")
            .map(|e| e.expect("entry"))
        {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if e.file_name() != ".docksim.lock" {
                let rel = p.strip_prefix(dir).expect("inside").to_owned();
                out.insert(rel, read_bytes(&p));
            }
        }
    }
    out
}

/// A batch folder written by an earlier docksim model (its batch.json has no
/// `model_version`: version 1) is never resumed into: its runs came from another physics,
/// rendering and sensor model.
#[test]
fn a_batch_of_an_earlier_model_is_not_resumed() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("old");
    let scene = sim::Scene::load(&root().join(SCENE)).expect("scene");
    std::fs::create_dir_all(&out).expect("mkdir");
    let old = serde_json::json!({
        "scene": scene.name,
        "scene_hash": sim::batch::scene_hash(&scene),
        "master_seed": 1,
        "runs": 2,
        "prediction": null,
        "shard": [0, 1],
    });
    std::fs::write(out.join("batch.json"), old.to_string()).expect("write");
    std::fs::write(out.join("runs.jsonl"), run_lines(&[0], 1)).expect("write");
    let before = std::fs::read(out.join("runs.jsonl")).expect("read");
    let o = docksim(&[
        "batch",
        SCENE,
        "--runs",
        "2",
        "--seed",
        "1",
        "--out",
        &s(&out),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("another docksim model (version 1"), "{err}");
    assert_eq!(std::fs::read(out.join("runs.jsonl")).expect("read"), before);
}

mod batch;
mod commands;
mod resume;
mod safety;
