//! The `docksim` command line: `locate` on the shipped frames, and its errors.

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

#[test]
fn locate_prints_keypoints_and_pose() {
    // scenes/frames/README.md gives the true poses.
    for (image, truth) in [
        (
            "scenes/frames/rest.png",
            [400.0, 0.0, -111.2, 0.0, 0.0, 0.0],
        ),
        (
            "scenes/frames/compound.png",
            [415.0, -12.0, -98.0, 4.0, -6.0, 8.0],
        ),
    ] {
        let v = locate_json(image);
        for k in ["A", "B", "C"] {
            let p = &v["keypoints_px"][k];
            assert!(
                p[0].as_f64().is_some() && p[1].as_f64().is_some(),
                "{image}: {k}"
            );
        }
        let pose = &v["pose"];
        let keys = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"];
        for (key, want) in keys.iter().zip(truth) {
            let got = pose[key].as_f64().unwrap_or(f64::NAN);
            let tol = if key.ends_with("_mm") { 0.5 } else { 0.2 };
            assert!(
                (got - want).abs() < tol,
                "{image}: {key} = {got}, truth {want}"
            );
        }
        assert!(
            v["selection"]["candidates"]
                .as_array()
                .is_some_and(|c| !c.is_empty())
        );
    }
}

/// `v` without its timings (they differ from run to run).
fn untimed(mut v: serde_json::Value) -> serde_json::Value {
    v.as_object_mut().expect("an object").remove("timing_ms");
    v
}

#[test]
fn locate_takes_the_scene_first_and_keeps_the_deprecated_scene_option() {
    let (scene, frame) = ("scenes/z-motion.json", "scenes/frames/rest.png");
    // `locate SCENE FRAME`, as every other command takes its scene first.
    let new = docksim(&["locate", scene, frame]);
    let err = String::from_utf8_lossy(&new.stderr);
    assert!(new.status.success(), "{err}");
    assert!(!err.contains("deprecated"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&new.stdout).expect("JSON");
    assert_eq!(v["scene"], scene);
    assert_eq!(v["image"], frame);
    // The old `locate FRAME --scene SCENE`, the option before or after the frame: the
    // same result, and a warning on stderr.
    for args in [
        ["locate", frame, "--scene", scene],
        ["locate", "--scene", scene, frame],
    ] {
        let old = docksim(&args);
        let err = String::from_utf8_lossy(&old.stderr);
        assert!(old.status.success(), "{args:?}: {err}");
        assert!(
            err.contains("deprecated") && err.contains("docksim locate SCENE FRAME"),
            "{args:?}: {err}"
        );
        let w: serde_json::Value = serde_json::from_slice(&old.stdout).expect("JSON");
        assert_eq!(untimed(w), untimed(v.clone()), "{args:?}");
    }
    // The scene twice, or a scene without a frame: usage errors naming what is wrong.
    fails_with(
        &["locate", scene, frame, "--scene", scene],
        "cannot be used with '--scene <SCENE>'",
    );
    fails_with(&["locate", scene], "<FRAME>");
    fails_with(&["locate", "--scene", scene], "<SCENE>");
    fails_with(&["locate"], "<FRAME>");
    // The help shows the new form only.
    let help = docksim(&["locate", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(help.status.success());
    assert!(
        text.contains("docksim locate [OPTIONS] <SCENE> <FRAME>"),
        "{text}"
    );
    assert!(!text.contains("--scene"), "{text}");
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

#[test]
fn bad_images_exit_non_zero_with_a_clear_message() {
    let dir = tempfile::tempdir().expect("tmp");
    let scene = "scenes/z-motion.json";
    let path = |n: &str| dir.path().join(n).display().to_string();
    fails_with(&["locate", scene, "no/such.png"], "cannot read the image");
    std::fs::write(path("empty.png"), b"").expect("write");
    fails_with(&["locate", scene, &path("empty.png")], "empty");
    std::fs::write(path("text.png"), b"this is not an image").expect("write");
    fails_with(&["locate", scene, &path("text.png")], "not a PNG or JPEG");
    image::RgbaImage::new(1, 1)
        .save(path("one.png"))
        .expect("write");
    fails_with(&["locate", scene, &path("one.png")], "1×1");
    for (name, v) in [("black.png", 0u8), ("white.png", 255u8)] {
        image::GrayImage::from_pixel(1280, 1024, image::Luma([v]))
            .save(path(name))
            .expect("write");
        fails_with(&["locate", scene, &path(name)], "not found");
    }
    let mut s = 12345u64;
    let noise = image::GrayImage::from_fn(1280, 1024, |_, _| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        image::Luma([s as u8])
    });
    noise.save(path("noise.png")).expect("write");
    fails_with(&["locate", scene, &path("noise.png")], "not found");
}

#[test]
fn bad_scenes_name_the_field() {
    let dir = tempfile::tempdir().expect("tmp");
    let text = std::fs::read_to_string(root().join("scenes/z-motion.json")).expect("scene");
    let bad = dir.path().join("bad.json");
    std::fs::write(
        &bad,
        text.replace("\"fx_px\": 1250.0", "\"fx_px\": -1250.0"),
    )
    .expect("write");
    let bad = bad.display().to_string();
    fails_with(&["locate", &bad, "scenes/frames/rest.png"], "camera.fx_px");
    fails_with(
        &["locate", "no/scene.json", "scenes/frames/rest.png"],
        "cannot read the scene",
    );
}

#[test]
fn check_passes_the_shipped_scenes() {
    for scene in [
        "scenes/z-motion.json",
        "scenes/compound.json",
        "scenes/sim-study.json",
    ] {
        let out = docksim(&["check", scene, "--json"]);
        assert!(
            out.status.success(),
            "{scene}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        let speed = v["target_max_leg_speed_mm_s"].as_f64().expect("speed");
        assert!(speed > 0.0 && speed < 100.0, "{scene}: {speed}");
    }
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

#[test]
fn check_refuses_bad_scenes_naming_the_field() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let cases: Vec<(String, &str)> = vec![
        (
            edited(d, "short.json", |v| {
                v["target"]["platform"]["max_length_mm"] = 395.0.into()
            }),
            "target.motion at t =",
        ),
        (
            edited(d, "fast.json", |v| {
                v["target"]["motion"]["z"][0]["frequency_hz"] = 4.0.into()
            }),
            "max_leg_speed_mm_s",
        ),
        (
            edited(d, "away.json", |v| {
                v["camera"]["elevation_deg"] = (-60.0).into()
            }),
            "camera",
        ),
        (
            edited(d, "neg.json", |v| {
                v["target"]["platform"]["base_radius_mm"] = (-5.0).into()
            }),
            "target.platform.base_radius_mm",
        ),
        (
            edited(d, "stroke.json", |v| {
                v["chaser"]["platform"]["min_length_mm"] = 600.0.into()
            }),
            "chaser.platform",
        ),
        (
            edited(d, "angle.json", |v| {
                v["target"]["rest_attitude_deg"][1] = 70.0.into()
            }),
            "target.rest_attitude_deg[1]",
        ),
        (
            edited(d, "unknown.json", |v| v["physics"]["gravity"] = 9.8.into()),
            "physics",
        ),
        (
            edited(d, "missing.json", |v| {
                v["controller"]
                    .as_object_mut()
                    .expect("object")
                    .remove("pose_period_s");
            }),
            "pose_period_s",
        ),
        (
            edited(d, "gap.json", |v| {
                v["chaser"]["mechanism"]["h_ct_mm"] = 150.0.into()
            }),
            "chaser.mechanism.h_ct_mm",
        ),
        (
            edited(d, "notarget.json", |v| {
                v.as_object_mut().expect("object").remove("target");
            }),
            "no `target` section",
        ),
        (
            edited(d, "dt.json", |v| v["physics"]["dt_s"] = 0.02.into()),
            "physics.dt_s",
        ),
    ];
    for (path, needle) in &cases {
        fails_with(&["check", path], needle);
    }
    std::fs::write(d.join("nan.json"), "{\"format_version\": NaN}").expect("write");
    fails_with(
        &["check", &d.join("nan.json").display().to_string()],
        "nan.json",
    );
}

#[test]
fn step_response_reproduces_the_papers_figures_and_plots() {
    let dir = tempfile::tempdir().expect("tmp");
    let plot = dir.path().join("step.png").display().to_string();
    let out = docksim(&[
        "step-response",
        "scenes/z-motion.json",
        "--json",
        "--out",
        &plot,
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let overshoot = v["overshoot_pct"].as_f64().expect("overshoot");
    let settling = v["settling_s"].as_f64().expect("settling");
    // Paper II-B: 9.6 % and 0.014 s, each within ±20 %.
    assert!((overshoot - 9.6).abs() <= 0.2 * 9.6, "{overshoot}");
    assert!((settling - 0.014).abs() <= 0.2 * 0.014, "{settling}");
    // The verdict (the library's `StepVerdict`) as the JSON has always written it.
    assert_eq!(
        v["paper"],
        serde_json::json!({"overshoot_pct": 9.6, "settling_s": 0.014, "tolerance": "±20 %"})
    );
    assert_eq!(
        v["within_tolerance"],
        serde_json::json!({"overshoot": true, "settling": true})
    );
    let img = image::open(&plot).expect("a PNG plot");
    assert!(img.width() > 100);
    fails_with(
        &[
            "step-response",
            "scenes/z-motion.json",
            "--step-mm",
            "0",
            "--out",
            &plot,
        ],
        "--step-mm",
    );
    // Under-damped motors: both figures outside the tolerance, said in JSON and in text.
    let soft = edited(
        dir.path(),
        "soft.json",
        |v| {
            v["physics"]["motor_gains"] =
                serde_json::json!({"stiffness_n_per_m": 171400.0, "damping_n_s_per_m": 100.0})
        },
    );
    let out = docksim(&["step-response", &soft, "--json", "--out", &plot]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(
        v["within_tolerance"],
        serde_json::json!({"overshoot": false, "settling": false})
    );
    let out = docksim(&["step-response", &soft, "--out", &plot]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        text.matches("(OUTSIDE ±20 % of the paper)").count(),
        2,
        "{text}"
    );
    let slow = edited(dir.path(), "slow.json", |v| {
        v["physics"]["dt_s"] = 0.002.into()
    });
    fails_with(
        &["step-response", &slow, "--out", &plot],
        "physics.motor_gains",
    );
}

#[test]
fn render_writes_camera_and_overview_frames() {
    let dir = tempfile::tempdir().expect("tmp");
    for view in ["camera", "overview"] {
        let out = dir.path().join(format!("{view}.png"));
        let o = docksim(&[
            "render",
            "scenes/z-motion.json",
            "--t",
            "0.5",
            "--view",
            view,
            "--out",
            &out.display().to_string(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(err.contains("render") && err.contains("ms"), "{err}");
        let img = image::open(&out).expect("a PNG").into_rgb8();
        assert_eq!(img.dimensions(), (1280, 1024));
    }
}

#[test]
fn render_and_dataset_refuse_bad_input_clearly() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let away = edited(d, "away.json", |v| {
        v["camera"]["elevation_deg"] = (-60.0).into()
    });
    let zero = edited(d, "zero.json", |v| v["camera"]["width_px"] = 0.into());
    let absurd = edited(d, "absurd.json", |v| v["camera"]["fx_px"] = (-5.0).into());
    let out = d.join("f.png").display().to_string();
    fails_with(&["render", &away, "--out", &out], "camera");
    fails_with(&["render", &zero, "--out", &out], "camera.width_px");
    fails_with(&["render", &absurd, "--out", &out], "camera.fx_px");
    fails_with(
        &["render", "scenes/z-motion.json", "--t=-1", "--out", &out],
        "--t -1",
    );
    let blocker = d.join("file");
    std::fs::write(&blocker, b"x").expect("write");
    let inside = blocker.join("ds").display().to_string();
    fails_with(
        &[
            "dataset",
            "scenes/z-motion.json",
            "--frames",
            "2",
            "--out",
            &inside,
        ],
        "cannot create",
    );
    let ds = d.join("ds").display().to_string();
    fails_with(&["dataset", &away, "--frames", "2", "--out", &ds], "camera");
    fails_with(
        &[
            "dataset",
            "scenes/z-motion.json",
            "--frames",
            "0",
            "--out",
            &ds,
        ],
        "--frames",
    );
}

// ---- Output folders and files: nothing lost, mixed or adopted (issue 12) ----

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
    };
    std::fs::create_dir_all(dir).expect("mkdir");
    std::fs::write(
        dir.join("batch.json"),
        serde_json::to_string_pretty(&m).expect("JSON"),
    )
    .expect("write");
    std::fs::write(dir.join("runs.jsonl"), run_lines(indices, seed_master)).expect("write");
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

/// Defect 2: `merge --out` must not destroy a batch folder nor rewrite an input shard.
#[test]
fn merge_refuses_an_existing_batch_or_one_of_its_inputs() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let (full, s0, s1) = (d.join("full"), d.join("s0"), d.join("s1"));
    fake_batch(&full, 5, 8, (0, 1), &[0, 1, 2, 3, 4, 5, 6, 7], 5);
    fake_batch(&s0, 5, 8, (0, 2), &[0, 2, 4, 6], 5);
    fake_batch(&s1, 5, 8, (1, 2), &[1, 3, 5, 7], 5);
    let (full_runs, s0_runs, s0_manifest) = (
        read_bytes(&full.join("runs.jsonl")),
        read_bytes(&s0.join("runs.jsonl")),
        read_bytes(&s0.join("batch.json")),
    );
    // One shard into a complete batch's folder: refused, the batch intact.
    fails_with(
        &["merge", &s(&s0), &s(&s1), "--out", &s(&full)],
        "holds a batch that no merge wrote",
    );
    assert_eq!(read_bytes(&full.join("runs.jsonl")), full_runs);
    // A shard into itself: refused naming the input, the shard intact.
    fails_with(
        &["merge", &s(&s0), &s(&s1), "--out", &s(&s0)],
        "is one of the merge's inputs",
    );
    assert_eq!(read_bytes(&s0.join("runs.jsonl")), s0_runs);
    assert_eq!(read_bytes(&s0.join("batch.json")), s0_manifest);
    // Any other non-empty folder: refused.
    let other = d.join("other");
    std::fs::create_dir_all(&other).expect("mkdir");
    std::fs::write(other.join("notes.txt"), b"mine").expect("write");
    fails_with(
        &["merge", &s(&s0), &s(&s1), "--out", &s(&other)],
        "is not empty",
    );
    assert_eq!(read_bytes(&other.join("notes.txt")), b"mine");
    // A new folder, an empty one, and the same merge redone: accepted.
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).expect("mkdir");
    for out in [d.join("m"), empty, d.join("m")] {
        let o = docksim(&["merge", &s(&s0), &s(&s1), "--out", &s(&out)]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value =
            serde_json::from_slice(&read_bytes(&out.join("summary.json"))).expect("JSON");
        assert_eq!(v["runs"], 8);
    }
    // The merged folder of another batch: refused.
    let t0 = d.join("t0");
    fake_batch(&t0, 6, 2, (0, 1), &[0, 1], 6);
    fails_with(
        &["merge", &s(&t0), "--out", &s(&d.join("m"))],
        "holds the merge of another batch",
    );
}

/// Defect 9: a merge covering fewer than the planned runs needs `--partial`.
#[test]
fn merge_refuses_an_incomplete_merge_without_partial() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let (s0, s1) = (d.join("s0"), d.join("s1"));
    fake_batch(&s0, 5, 8, (0, 2), &[0, 2, 4, 6], 5);
    fake_batch(&s1, 5, 8, (1, 2), &[1, 3], 5);
    let m = d.join("m");
    fails_with(
        &["merge", &s(&s0), "--out", &s(&m)],
        "4 of the batch's 8 planned runs",
    );
    fails_with(
        &["merge", &s(&s0), &s(&s1), "--out", &s(&m)],
        "6 of the batch's 8 planned runs",
    );
    assert!(!m.join("summary.json").exists(), "nothing written");
    let o = docksim(&["merge", &s(&s0), &s(&s1), "--out", &s(&m), "--partial"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("partial merge: 6 of the 8"), "{err}");
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("6 of 8 planned runs"),
        "{:?}",
        o.stdout
    );
    let v: serde_json::Value =
        serde_json::from_slice(&read_bytes(&m.join("summary.json"))).expect("JSON");
    assert_eq!(
        (v["runs"].as_u64(), v["runs_planned"].as_u64()),
        (Some(6), Some(8))
    );
}

/// Defect 3: a batch never adopts runs it cannot vouch for.
#[test]
fn batch_refuses_runs_of_an_unknown_or_other_batch() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let batch = |out: &Path, needle: &str| {
        fails_with(
            &[
                "batch",
                SCENE,
                "--runs",
                "4",
                "--seed",
                "2",
                "--out",
                &s(out),
            ],
            needle,
        );
    };
    // batch.json not UTF-8, truncated, or missing, beside runs.jsonl of seed 1.
    for (name, manifest) in [
        ("binary", Some(&b"\xff\xfe\x00garbage"[..])),
        ("truncated", Some(&b"{\"scene\": \"z-mo"[..])),
        ("missing", None),
    ] {
        let out = d.join(name);
        fake_batch(&out, 1, 4, (0, 1), &[0, 1, 2, 3], 1);
        match manifest {
            Some(b) => std::fs::write(out.join("batch.json"), b).expect("write"),
            None => std::fs::remove_file(out.join("batch.json")).expect("rm"),
        }
        let runs = read_bytes(&out.join("runs.jsonl"));
        batch(&out, "refusing to adopt them");
        assert_eq!(read_bytes(&out.join("runs.jsonl")), runs, "{name}");
        assert!(!out.join("summary.json").exists(), "{name}");
    }
    // A readable batch.json of seed 2 beside lines of seed 1: refused naming the line.
    let mixed = d.join("mixed");
    fake_batch(&mixed, 2, 4, (0, 1), &[0, 1, 2, 3], 2);
    let mut lines = run_lines(&[0, 1], 2);
    lines.push_str(&run_lines(&[2, 3], 1));
    std::fs::write(mixed.join("runs.jsonl"), lines).expect("write");
    batch(&mixed, "line 3: run 2 has seed");
    // An index outside the batch (its seed right for that index): refused.
    let outside = d.join("outside");
    fake_batch(&outside, 2, 4, (0, 1), &[0, 1, 2, 3, 7], 2);
    batch(
        &outside,
        "line 5: run index 7 is outside this batch of 4 runs",
    );
}

/// Defect 8: one writer per batch folder.
#[test]
fn batch_refuses_a_folder_in_use() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("b");
    fake_batch(&out, 2, 4, (0, 1), &[0, 1, 2, 3], 2);
    // Another docksim holding the folder's lock, as `docksim batch` takes it.
    let hold = |folder: &Path| {
        std::fs::create_dir_all(folder).expect("mkdir");
        let mut lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(folder.join(".docksim.lock"))
            .expect("lock file");
        lock.try_lock().expect("lock");
        std::io::Write::write_all(&mut lock, b"424242\n").expect("write");
        lock
    };
    let lock = hold(&out);
    let args = [
        "batch",
        SCENE,
        "--runs",
        "4",
        "--seed",
        "2",
        "--out",
        &s(&out),
    ];
    fails_with(&args, "folder in use by another docksim (PID 424242)");
    assert!(!out.join("summary.json").exists());
    let m = dir.path().join("m");
    let m_lock = hold(&m);
    fails_with(
        &["merge", &s(&out), "--out", &s(&m)],
        "folder in use by another docksim",
    );
    assert!(!m.join("summary.json").exists());
    drop((lock, m_lock));
    let o = docksim(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.join("summary.json").exists());
}

/// Defects 5 and 6: counts typed by the user are bounded, `--jobs` is capped.
#[test]
fn huge_counts_are_refused_and_jobs_capped() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("b");
    fails_with(
        &["batch", SCENE, "--runs", "1000000000000", "--out", &s(&out)],
        "--runs 1000000000000: at most 10000000",
    );
    assert!(
        !out.join("batch.json").exists(),
        "no manifest for 10^12 runs"
    );
    let ds = dir.path().join("ds");
    fails_with(
        &["dataset", SCENE, "--frames", "4294967295", "--out", &s(&ds)],
        "--frames 4294967295: at most 1000000",
    );
    // A complete batch resumed with --jobs 10000: capped, and it exits.
    fake_batch(&out, 2, 4, (0, 1), &[0, 1, 2, 3], 2);
    let o = docksim(&[
        "batch",
        SCENE,
        "--runs",
        "4",
        "--seed",
        "2",
        "--jobs",
        "10000",
        "--out",
        &s(&out),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("--jobs 10000 capped at"), "{err}");
}

/// Defect 1: a writer never replaces a FIFO, a device or a folder with a file.
#[test]
fn writers_refuse_special_files() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    // A link to a character device (never the device itself is touched).
    let dev = d.join("dev-link.png");
    std::os::unix::fs::symlink("/dev/null", &dev).expect("symlink");
    fails_with(
        &["step-response", SCENE, "--out", &s(&dev)],
        "is a character device, not a regular file",
    );
    fails_with(
        &["render", SCENE, "--out", &s(&dev)],
        "is a character device, not a regular file",
    );
    assert!(
        std::fs::symlink_metadata(&dev).is_ok_and(|m| m.file_type().is_symlink()),
        "the link is intact"
    );
    // A folder where a file is meant.
    let folder = d.join("folder.png");
    std::fs::create_dir_all(&folder).expect("mkdir");
    fails_with(
        &["render", SCENE, "--out", &s(&folder)],
        "is a folder, not a regular file",
    );
    // A FIFO, for file and folder outputs alike.
    let fifo = d.join("fifo");
    match std::process::Command::new("mkfifo").arg(&fifo).status() {
        Ok(st) if st.success() => {}
        _ => {
            eprintln!("mkfifo unavailable: the FIFO cases are skipped");
            return;
        }
    }
    fails_with(&["render", SCENE, "--out", &s(&fifo)], "is a FIFO");
    for args in [
        vec!["batch", SCENE, "--runs", "2", "--out", &s(&fifo)],
        vec!["run", SCENE, "--out", &s(&fifo)],
        vec!["dataset", SCENE, "--frames", "1", "--out", &s(&fifo)],
    ] {
        fails_with(&args, "is a FIFO, not a folder");
    }
    let s0 = d.join("s0");
    fake_batch(&s0, 5, 2, (0, 1), &[0, 1], 5);
    fails_with(
        &["merge", &s(&s0), "--out", &s(&fifo)],
        "is a FIFO, not a folder",
    );
    // A FIFO inside a batch folder where the summary goes.
    let b = d.join("b");
    fake_batch(&b, 2, 2, (0, 1), &[0, 1], 2);
    let summary = b.join("summary.json");
    std::process::Command::new("mkfifo")
        .arg(&summary)
        .status()
        .expect("mkfifo");
    fails_with(
        &[
            "batch",
            SCENE,
            "--runs",
            "2",
            "--seed",
            "2",
            "--out",
            &s(&b),
        ],
        "is a FIFO, not a regular file",
    );
    use std::os::unix::fs::FileTypeExt;
    for p in [&fifo, &summary] {
        assert!(
            std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_fifo()),
            "{} is still a FIFO",
            p.display()
        );
    }
}

/// Defect 7: reads are bounded. A device, a FIFO or an oversized scene is refused before it
/// is read; an image's size is checked from its header before it is decoded.
#[test]
fn reads_are_bounded_devices_refused_images_checked_before_decoding() {
    // `/dev/zero` would be read until memory runs out.
    fails_with(
        &["check", "/dev/zero"],
        "/dev/zero: is a character device, not a regular file: refusing to read it as the scene file",
    );
    fails_with(
        &["locate", SCENE, "/dev/zero"],
        "/dev/zero: is a character device, not a regular file: refusing to read it as the image",
    );
    fails_with(
        &["locate", "/dev/zero", "scenes/frames/rest.png"],
        "is a character device",
    );
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    // A FIFO nobody writes to: opening it would block forever.
    let fifo = d.join("scene.fifo");
    if std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|st| st.success())
    {
        fails_with(&["check", &s(&fifo)], "is a FIFO, not a regular file");
    }
    // A scene file above the 4 MiB cap (valid JSON: whitespace after a real scene).
    let big = d.join("big.json");
    let mut text = std::fs::read_to_string(root().join(SCENE)).expect("scene");
    text.push_str(&" ".repeat(5 << 20));
    std::fs::write(&big, text).expect("write");
    fails_with(
        &["check", &s(&big)],
        "larger than the 4 MiB a scene file may be",
    );
    // A small PNG declaring 20000×20000 (1-bit grey, all zero: 50 MB of rows deflated to
    // ~50 KB; decoded as RGBA it would be 1.6 GB). Under a 1 GiB address-space limit the
    // old decode-then-check aborted on its allocation; the header check refuses it first.
    let huge = d.join("huge.png");
    {
        let f = std::fs::File::create(&huge).expect("create");
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), 20_000, 20_000);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::One);
        enc.set_compression(png::Compression::Fast);
        let mut w = enc.write_header().expect("header");
        let mut stream = w.stream_writer().expect("stream");
        let row = vec![0u8; 2_500];
        for _ in 0..20_000 {
            std::io::Write::write_all(&mut stream, &row).expect("row");
        }
        stream.finish().expect("finish");
    }
    let size = std::fs::metadata(&huge).expect("meta").len();
    assert!(size < 2 << 20, "the PNG is small: {size} bytes");
    let t0 = std::time::Instant::now();
    let out = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 1048576 && exec \"$0\" locate scenes/z-motion.json \"$1\"")
        .arg(env!("CARGO_BIN_EXE_docksim"))
        .arg(&huge)
        .current_dir(root())
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "a clean refusal: {err}");
    assert!(
        err.contains("the frame is 20000×20000 but the camera is 1280×1024")
            && err.contains("before decoding"),
        "{err}"
    );
    assert!(err.contains("huge.png"), "{err}");
    eprintln!(
        "20000×20000 PNG ({size} bytes) refused in {:.0} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );
}

/// Defect 10: validation gaps (dt, sinusoid count, randomized ranges, trailing text).
#[test]
fn check_refuses_tiny_steps_many_sinusoids_wild_draws_and_trailing_text() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let sine = serde_json::json!({"amplitude_mm": 0.1, "frequency_hz": 0.15, "phase_deg": 0.0});
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            edited(d, "dt.json", |v| v["physics"]["dt_s"] = 1e-9.into()),
            vec!["invalid `physics.dt_s`: 1e-9 s is below 1e-5 s"],
        ),
        (
            edited(d, "sines.json", |v| {
                v["target"]["motion"]["z"] = serde_json::Value::Array(vec![sine.clone(); 65])
            }),
            vec!["invalid `target.motion.z`: has 65 sinusoids, more than the 64"],
        ),
        (
            edited(d, "sigma.json", |v| {
                v["randomize"]["pixel_sigma"] = serde_json::json!({"uniform": [0.0, 1e9]})
            }),
            vec![
                "invalid `randomize.pixel_sigma`: can draw 1e9",
                "`noise.pixel_sigma`",
            ],
        ),
        (
            edited(d, "amp.json", |v| {
                v["randomize"]["amplitude_scale"] = serde_json::json!({"fixed": 1e308})
            }),
            vec![
                "invalid `randomize.amplitude_scale`: can draw 1e308",
                "`target.motion.z[0].amplitude_mm`",
            ],
        ),
        (
            edited(d, "freq.json", |v| {
                v["randomize"]["frequency_scale"] = serde_json::json!({"uniform": [0.5, 50.0]})
            }),
            vec![
                "invalid `randomize.frequency_scale`: can draw 50",
                "`target.motion.z[0].frequency_hz`",
            ],
        ),
        (
            edited(d, "principal.json", |v| {
                v["randomize"]["principal_error_px"] =
                    serde_json::json!({"normal": {"mean": 0.0, "sd": 500.0}})
            }),
            vec![
                "invalid `randomize.principal_error_px`: can draw -2000",
                "`camera.cx_px`",
            ],
        ),
    ];
    for (path, needles) in &cases {
        for needle in needles {
            fails_with(&["check", path], needle);
        }
        let err = String::from_utf8_lossy(&docksim(&["check", path]).stderr).into_owned();
        assert!(!err.contains("0000000000"), "a compact number: {err}");
    }
    // Text after the JSON document.
    let text = std::fs::read_to_string(root().join(SCENE)).expect("scene");
    let trailing = d.join("trailing.json");
    std::fs::write(&trailing, format!("{text}garbage")).expect("write");
    fails_with(
        &["check", &s(&trailing)],
        "trailing.json: at `.`: text after the end of the JSON document: trailing characters",
    );
    // Whitespace after it is fine.
    let spaced = d.join("spaced.json");
    std::fs::write(&spaced, format!("{text}\n\n  \n")).expect("write");
    let o = docksim(&["check", &s(&spaced)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Defect 12: messages said once, numbers compact, a BOM accepted, control characters
/// escaped, `render --out` honouring its extension.
#[test]
fn messages_are_said_once_compact_and_escaped() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    // An invalid field, said once.
    let bad = edited(d, "fx.json", |v| v["camera"]["fx_px"] = (-1250.0).into());
    let err = String::from_utf8_lossy(&docksim(&["check", &bad]).stderr).into_owned();
    assert_eq!(
        err.matches("invalid `camera.fx_px`").count(),
        1,
        "said once: {err}"
    );
    assert_eq!(err.matches("must be positive").count(), 1, "{err}");
    // A huge number in scientific notation.
    let huge = edited(d, "huge.json", |v| v["physics"]["dt_s"] = 1e308.into());
    fails_with(&["check", &huge], "1e308 s is above 0.005 s");
    // A UTF-8 byte-order mark is skipped.
    let text = std::fs::read_to_string(root().join(SCENE)).expect("scene");
    let bom = d.join("bom.json");
    std::fs::write(&bom, format!("\u{feff}{text}")).expect("write");
    let o = docksim(&["check", &s(&bom)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A UTF-16 one is named.
    let utf16 = d.join("utf16.json");
    let mut bytes = vec![0xFF, 0xFE];
    bytes.extend(text.encode_utf16().flat_map(u16::to_le_bytes));
    std::fs::write(&utf16, bytes).expect("write");
    fails_with(
        &["check", &s(&utf16)],
        "starts with a UTF-16 byte-order mark",
    );
    // A name with an escape sequence and a newline reaches the terminal escaped.
    let named = edited(d, "named.json", |v| {
        v["name"] = "evil\u{1b}[2J\nname".into()
    });
    let o = docksim(&["check", &named]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!out.contains('\u{1b}'), "raw ESC printed: {out:?}");
    assert!(out.contains("ok (evil\\u{1b}[2J\\nname)"), "{out:?}");
    // `render --out` writes the format its extension names, or refuses.
    for (name, format) in [
        ("frame.jpg", image::ImageFormat::Jpeg),
        ("frame.JPEG", image::ImageFormat::Jpeg),
        ("frame.png", image::ImageFormat::Png),
    ] {
        let out = d.join(name);
        let o = docksim(&["render", SCENE, "--out", &s(&out)]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let got = image::guess_format(&read_bytes(&out)).expect("an image");
        assert_eq!(got, format, "{name}");
    }
    for name in ["frame.bmp", "frame"] {
        let out = d.join(name);
        fails_with(
            &["render", SCENE, "--out", &s(&out)],
            "use .png or .jpg/.jpeg",
        );
        assert!(!out.exists(), "{name} not written");
    }
}

/// The merge's output inside one of its inputs is refused, the input intact.
#[test]
fn merge_refuses_an_output_inside_an_input() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let (s0, s1) = (d.join("s0"), d.join("s1"));
    fake_batch(&s0, 5, 4, (0, 2), &[0, 2], 5);
    fake_batch(&s1, 5, 4, (1, 2), &[1, 3], 5);
    for out in [s0.join("sub"), s0.join("sub/deeper"), s1.join("x")] {
        fails_with(
            &["merge", &s(&s0), &s(&s1), "--out", &s(&out)],
            "is inside one of the merge's inputs",
        );
        assert!(!out.exists(), "{} not created", out.display());
    }
    // Through a relative path with `.` and a link to the input.
    let link = d.join("link");
    std::os::unix::fs::symlink(&s0, &link).expect("symlink");
    fails_with(
        &["merge", &s(&s0), &s(&s1), "--out", &s(&link.join("./m"))],
        "is inside one of the merge's inputs",
    );
    // A folder holding an input.
    fails_with(
        &["merge", &s(&s0), &s(&s1), "--out", &s(d)],
        "holds one of the merge's inputs",
    );
    let names: Vec<_> = std::fs::read_dir(&s0)
        .expect("ls")
        .map(|e| e.expect("entry").file_name())
        .collect();
    assert_eq!(names.len(), 2, "s0 holds only its batch: {names:?}");
    let o = docksim(&["merge", &s(&s0), &s(&s1), "--out", &s(&d.join("m"))]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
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

/// Defect 11: a batch stops at its first write error, with that error, and resumes.
#[test]
fn batch_stops_at_the_first_write_error_and_resumes() {
    let dir = tempfile::tempdir().expect("tmp");
    let scene = short_scene(dir.path());
    let out = dir.path().join("b");
    let args = [
        "batch",
        &scene,
        "--runs",
        "40",
        "--seed",
        "3",
        "--out",
        &s(&out),
    ];
    // 6 blocks: the manifest and three or so run lines fit.
    let o = docksim_fsize_limited(6, &args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "a full disk fails the batch");
    assert!(
        err.contains("runs.jsonl: File too large")
            && err.contains("the batch stopped at this first write error"),
        "{err}"
    );
    // It stopped: the runs it simulated are those that fit and the one that did not.
    let ran: usize = err
        .split("after ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("a run count in {err:?}"));
    let lines = std::fs::read_to_string(out.join("runs.jsonl"))
        .expect("runs")
        .lines()
        .filter(|l| serde_json::from_str::<sim::batch::RunLine>(l).is_ok())
        .count();
    assert!(
        lines >= 1 && ran == lines + 1,
        "ran {ran}, {lines} whole lines"
    );
    assert!(
        !out.join("summary.json").exists(),
        "no summary after the error"
    );
    assert!(partial_files(&out).is_empty(), "{:?}", partial_files(&out));
    // The disk freed: the same command finishes the batch, every run once.
    let o = docksim(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&read_bytes(&out.join("summary.json"))).expect("JSON");
    assert_eq!(v["runs"], 40);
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

/// Defect 4: a dataset never mixes into another dataset's folder nor any other non-empty
/// one; the same command resumes its own.
#[test]
fn dataset_refuses_another_datasets_folder() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let ds = d.join("ds");
    let args = |seed: &str, frames: &str| {
        vec![
            "dataset".to_owned(),
            SCENE.to_owned(),
            "--frames".to_owned(),
            frames.to_owned(),
            "--seed".to_owned(),
            seed.to_owned(),
            "--out".to_owned(),
            s(&ds),
        ]
    };
    let run = |a: Vec<String>| docksim(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let o = run(args("1", "2"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let first = tree(&ds);
    assert!(first.contains_key(Path::new("dataset.json")));
    // Another seed, another frame count, another option: refused, the first intact.
    for a in [
        args("2", "2"),
        args("1", "3"),
        [args("1", "2"), vec!["--randomize-lighting".to_owned()]].concat(),
    ] {
        let o = run(a.clone());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{a:?} accepted");
        assert!(err.contains("holds another dataset"), "{err}");
        assert_eq!(tree(&ds), first, "{a:?} changed the first dataset");
    }
    // The same command again: resumed, nothing made, the files the same.
    let o = run(args("1", "2"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("2 of its 2 frames were already complete"),
        "{err}"
    );
    assert_eq!(tree(&ds), first);
    // A dataset without its manifest (as datasets were written before), and a folder of
    // someone's files: refused, untouched.
    std::fs::remove_file(ds.join("dataset.json")).expect("rm");
    let before = tree(&ds);
    let o = run(args("1", "2"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("holds a dataset without a dataset.json"),
        "{err}"
    );
    assert_eq!(tree(&ds), before);
    let mine = d.join("mine");
    std::fs::create_dir_all(&mine).expect("mkdir");
    std::fs::write(mine.join("notes.txt"), b"mine").expect("write");
    fails_with(
        &["dataset", SCENE, "--frames", "1", "--out", &s(&mine)],
        "is not empty and holds no dataset.json (notes.txt)",
    );
    assert_eq!(tree(&mine).len(), 1, "nothing added");
}

/// Defect 4: a dataset killed mid-run is usable up to its last complete frame
/// (`labels.jsonl`), and the same command resumes it to the files an uninterrupted run
/// writes.
#[test]
fn dataset_interrupted_is_usable_and_resumes_to_the_same_files() {
    let dir = tempfile::tempdir().expect("tmp");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let args = |out: &Path| {
        vec![
            "dataset".to_owned(),
            SCENE.to_owned(),
            "--frames".to_owned(),
            "40".to_owned(),
            "--seed".to_owned(),
            "7".to_owned(),
            "--occluded-fraction".to_owned(),
            "0.5".to_owned(),
            "--out".to_owned(),
            s(out),
        ]
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_docksim"))
        .args(args(&a))
        .current_dir(root())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn");
    let lines_path = a.join("labels.jsonl");
    let count = || {
        std::fs::read_to_string(&lines_path)
            .map(|t| t.lines().count())
            .unwrap_or(0)
    };
    let t0 = std::time::Instant::now();
    while count() < 3 && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().expect("kill");
    let status = child.wait().expect("wait");
    assert!(!status.success(), "killed before the end");
    // What is there: whole frames, each with its labels; no final files yet.
    let text = std::fs::read_to_string(&lines_path).expect("labels");
    let lines: Vec<serde_json::Value> = text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect();
    assert!(
        lines.len() >= 3 && lines.len() < 40,
        "{} lines",
        lines.len()
    );
    for v in &lines {
        let k = v["frame"].as_u64().expect("frame");
        let png = a.join(format!("train_pbr/000000/rgb/{k:06}.png"));
        let img = image::open(&png)
            .unwrap_or_else(|e| panic!("{}: {e}", png.display()))
            .into_rgb8();
        assert_eq!(img.dimensions(), (1280, 1024));
        // A listed frame has every file of its unit.
        for f in [
            format!("train_pbr/000000/depth/{k:06}.png"),
            format!("train_pbr/000000/mask/{k:06}_000000.png"),
            format!("train_pbr/000000/mask_visib/{k:06}_000000.png"),
        ] {
            assert!(a.join(&f).is_file(), "{f} missing for a listed frame");
        }
        assert_eq!(
            v["coco_image"]["file_name"],
            format!("train_pbr/000000/rgb/{k:06}.png")
        );
        assert!(v["scene_gt"][0]["cam_t_m2c"].is_array());
        assert!(v["coco_annotation"]["keypoints"].is_array());
    }
    assert!(!a.join("coco_keypoints.json").exists());
    // Resumed, and an uninterrupted run beside it: the same files.
    for out in [&a, &b] {
        let o = docksim(&args(out).iter().map(String::as_str).collect::<Vec<_>>());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (ta, tb) = (tree(&a), tree(&b));
    assert_eq!(
        ta.keys().collect::<Vec<_>>(),
        tb.keys().collect::<Vec<_>>(),
        "the same files"
    );
    for (p, bytes) in &ta {
        if p == Path::new("labels.jsonl") {
            // Lines land in the order frames finish: the same lines, maybe not in order.
            let sorted = |b: &[u8]| {
                let mut v: Vec<String> = String::from_utf8_lossy(b)
                    .lines()
                    .filter(|l| !l.trim().is_empty())
                    .map(str::to_owned)
                    .collect();
                v.sort();
                v.dedup();
                v
            };
            assert_eq!(sorted(bytes), sorted(&tb[p]), "labels.jsonl");
        } else {
            assert!(*bytes == tb[p], "{} differs after the resume", p.display());
        }
    }
    assert!(partial_files(&a).is_empty(), "{:?}", partial_files(&a));
    let coco: serde_json::Value =
        serde_json::from_slice(&ta[Path::new("coco_keypoints.json")]).expect("JSON");
    assert_eq!(coco["images"].as_array().map(Vec::len), Some(40));
}

/// Defect 11: a dataset stops at its first write error, reports that one, and leaves no
/// `.partial` file.
#[test]
fn dataset_stops_at_the_first_write_error_without_partial_files() {
    let dir = tempfile::tempdir().expect("tmp");
    // Heavy pixel noise: each frame's PNG is ~3 MB, past a 1 MiB file-size limit that the
    // manifest, README and models (67 KB) stay under.
    let scene = edited(dir.path(), "noisy.json", |v| {
        v["noise"]["pixel_sigma"] = 40.0.into()
    });
    let out = dir.path().join("ds");
    let o = docksim_fsize_limited(
        2048,
        &["dataset", &scene, "--frames", "40", "--out", &s(&out)],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the write error fails the dataset");
    assert!(
        err.contains("train_pbr/000000/rgb/000000.png: File too large")
            || err.contains("train_pbr/000000/rgb/000001.png: File too large"),
        "the first frame's error: {err}"
    );
    assert_eq!(err.matches("File too large").count(), 1, "one error: {err}");
    let rendered: u32 = err
        .split("after ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("a frame count in {err:?}"));
    // Two writing, two labelling, two queued, one rendering: at most seven more rendered
    // after the failure.
    assert!(rendered <= 8, "stopped early: {rendered} of 40 rendered");
    assert!(partial_files(&out).is_empty(), "{:?}", partial_files(&out));
    let pngs = std::fs::read_dir(out.join("train_pbr/000000/rgb"))
        .expect("ls")
        .count();
    assert_eq!(pngs, 0, "no frame fits");
}

#[test]
fn dataset_undistorted_frames_are_the_pinhole_cameras() {
    // A scene with k1 = -0.25: `--undistorted` frames and labels are those of the same
    // scene with its lens removed (pixel for pixel), with cam_dist all zeros; without the
    // flag the lens is in the frame and in cam_dist.
    let dir = tempfile::tempdir().expect("tmp");
    let mut scene: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root().join("scenes/compound.json")).expect("scene"))
            .expect("json");
    let write = |name: &str, v: &serde_json::Value| {
        let p = dir.path().join(name);
        std::fs::write(&p, serde_json::to_vec(v).expect("json")).expect("write");
        p.display().to_string()
    };
    scene["camera"]["distortion"] =
        serde_json::json!({"k1": -0.25, "k2": 0.0, "p1": 0.0, "p2": 0.0, "k3": 0.0});
    let lens = write("lens.json", &scene);
    scene["camera"]["distortion"] =
        serde_json::json!({"k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, "k3": 0.0});
    let pinhole = write("pinhole.json", &scene);
    let make = |scene: &str, name: &str, flag: Option<&str>| {
        let out = dir.path().join(name).display().to_string();
        let mut args = vec![
            "dataset", scene, "--frames", "1", "--seed", "4", "--out", &out,
        ];
        args.extend(flag);
        let o = docksim(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let scene_dir = dir.path().join(name).join("train_pbr/000000");
        let cam: serde_json::Value = serde_json::from_slice(
            &std::fs::read(scene_dir.join("scene_camera.json")).expect("scene_camera"),
        )
        .expect("json");
        let dist: Vec<f64> = cam["0"]["cam_dist"]
            .as_array()
            .expect("cam_dist")
            .iter()
            .map(|v| v.as_f64().expect("number"))
            .collect();
        let rgb = image::open(scene_dir.join("rgb/000000.png"))
            .expect("rgb")
            .into_rgba8();
        (dist, rgb)
    };
    let (d_flag, rgb_flag) = make(&lens, "undistorted", Some("--undistorted"));
    let (d_pin, rgb_pin) = make(&pinhole, "pinhole", None);
    let (d_lens, rgb_lens) = make(&lens, "lens", None);
    assert!(d_flag.iter().all(|&v| v == 0.0), "{d_flag:?}");
    assert_eq!(d_flag, d_pin);
    assert_eq!(d_lens[0], -0.25, "{d_lens:?}");
    assert!(
        rgb_flag == rgb_pin,
        "the undistorted frame is not the pinhole camera's"
    );
    assert!(
        rgb_flag != rgb_lens,
        "the lens left no trace in the distorted frame"
    );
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
