//! The CLI: batch and merge: what they refuse.

use super::*;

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

/// `--jobs 2` runs on two worker processes (`docksim batch-worker`): the same lines,
/// byte for byte but for the wall time, and the same summary as threads and one job. On a
/// machine of at most two cores (CI's) the two workers also draw with llvmpipe inline
/// (`INLINE_RASTER`), so this holds that its pixels are the threaded rasterizer's.
#[test]
fn worker_processes_write_the_runs_that_threads_and_one_job_write() {
    let dir = tempfile::tempdir().expect("tmp");
    let scene = short_scene(dir.path());
    let lines = |name: &str, jobs: &str, jobs_as: &str| {
        let out = dir.path().join(name);
        let o = docksim(&[
            "batch",
            &scene,
            "--runs",
            "6",
            "--seed",
            "3",
            "--jobs",
            jobs,
            "--jobs-as",
            jobs_as,
            "--out",
            &s(&out),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(!err.contains("threads of this process instead"), "{err}");
        let text = String::from_utf8(read_bytes(&out.join("runs.jsonl"))).expect("utf-8");
        let mut v: Vec<String> = text
            .lines()
            .map(|l| {
                let cut = l.find(",\"wall_s\"").expect("a wall time");
                let end = l[cut + 1..].find(',').map_or(l.len(), |e| cut + 1 + e);
                format!("{}{}", &l[..cut], &l[end..])
            })
            .collect();
        v.sort();
        (v, read_bytes(&out.join("summary.json")))
    };
    let processes = lines("p", "2", "processes");
    let threads = lines("t", "2", "threads");
    let one = lines("o", "1", "processes");
    let one_thread = lines("ot", "1", "threads");
    assert_eq!(processes.0.len(), 6);
    assert_eq!(processes, threads);
    assert_eq!(processes, one);
    assert_eq!(processes, one_thread);
}

/// A worker that is not a docksim worker (here `/bin/false`) stops the batch with the
/// reason, and the folder resumes.
#[test]
fn a_failing_worker_process_stops_the_batch_resumably() {
    let dir = tempfile::tempdir().expect("tmp");
    let scene = sim::Scene::load(&root().join(short_scene(dir.path()))).expect("scene");
    let out = dir.path().join("b");
    let opts = sim::batch::BatchOptions {
        runs: 3,
        seed: 1,
        jobs: 2,
        out: out.clone(),
        shard: (0, 1),
        prediction: None,
        progress: Default::default(),
        whole_frames: false,
        workers: sim::batch::Workers::Processes("/bin/false".into()),
    };
    let err = sim::batch::run_batch(&scene, &opts)
        .expect_err("no worker")
        .to_string();
    assert!(
        err.contains("the worker process ended before sending run")
            || err.contains("cannot send the worker its spec"),
        "{err}"
    );
    assert!(err.contains("resumed into"), "{err}");
    let opts = sim::batch::BatchOptions {
        workers: sim::batch::Workers::Threads,
        ..opts
    };
    let summary = sim::batch::run_batch(&scene, &opts).expect("resumed");
    assert_eq!(summary.runs, 3);
}

/// Frames of two rasterizers differ pixel for pixel: a batch records the adapter that drew
/// its runs (`batch.json`'s `renderer`), a resume on another is refused, and so is a merge
/// of shards drawn on two, or of two model versions. A batch written before the renderer
/// was recorded is adopted.
#[test]
fn batches_never_mix_runs_of_two_rasterizers_or_two_models() {
    let dir = tempfile::tempdir().expect("tmp");
    let d = dir.path();
    let b = d.join("b");
    fake_batch(&b, 5, 2, (0, 1), &[0, 1], 5);
    let batch = [
        "batch",
        SCENE,
        "--seed",
        "5",
        "--runs",
        "2",
        "--out",
        &s(&b),
    ];
    let o = docksim(&batch);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    set_manifest_key(
        &b.join("batch.json"),
        "renderer",
        Some("Some GPU (Vulkan; driver 1.0)".into()),
    );
    let before = tree(&b);
    fails_with(
        &batch,
        "holds runs of this batch drawn on Some GPU (Vulkan; driver 1.0); this docksim would draw on",
    );
    assert_eq!(tree(&b), before, "a refused resume changed the folder");
    // A new batch records the adapter `docksim adapters` marks.
    let n = d.join("n");
    let o = docksim(&[
        "batch",
        SCENE,
        "--seed",
        "5",
        "--runs",
        "1",
        "--out",
        &s(&n),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let listed = docksim(&["adapters", "--json"]);
    let m: serde_json::Value =
        serde_json::from_slice(&read_bytes(&n.join("batch.json"))).expect("JSON");
    let list: Vec<serde_json::Value> = serde_json::from_slice(&listed.stdout).expect("JSON");
    let chosen = list
        .iter()
        .find(|a| a["chosen"] == true)
        .expect("one chosen");
    let name = chosen["name"].as_str().expect("a name");
    let r = m["renderer"].as_str().expect("a renderer");
    assert!(r.starts_with(&format!("{name} (")), "{r} is not {name}");
    // Shards drawn on two adapters, or by two models: not merged.
    let (s0, s1, out) = (d.join("s0"), d.join("s1"), d.join("m"));
    fake_batch(&s0, 5, 4, (0, 2), &[0, 2], 5);
    fake_batch(&s1, 5, 4, (1, 2), &[1, 3], 5);
    set_manifest_key(&s0.join("batch.json"), "renderer", Some("A (Gl)".into()));
    set_manifest_key(
        &s1.join("batch.json"),
        "renderer",
        Some("B (Vulkan)".into()),
    );
    let merge = ["merge", &s(&s0), &s(&s1), "--out", &s(&out)];
    fails_with(&merge, "runs were drawn on A (Gl)");
    assert!(!out.exists(), "a refused merge wrote its folder");
    set_manifest_key(&s1.join("batch.json"), "model_version", Some(1.into()));
    set_manifest_key(&s1.join("batch.json"), "renderer", Some("A (Gl)".into()));
    fails_with(&merge, "model version");
    // One adapter, one model (one shard from before the renderer was recorded): merged,
    // the record naming the adapter.
    set_manifest_key(
        &s1.join("batch.json"),
        "model_version",
        Some(sim::batch::MODEL_VERSION.into()),
    );
    set_manifest_key(&s0.join("batch.json"), "renderer", None);
    let o = docksim(&merge);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_slice(&read_bytes(&out.join("batch.json"))).expect("JSON");
    assert_eq!(m["renderer"], "A (Gl)");
    // The same merge again into its folder: accepted, also when its record is from before
    // the renderer was recorded; shards drawn on another adapter: refused there.
    let record = out.join("merge.json");
    let mut v: serde_json::Value = serde_json::from_slice(&read_bytes(&record)).expect("JSON");
    v["merge_of"]
        .as_object_mut()
        .expect("the merged batch")
        .remove("renderer");
    std::fs::write(&record, serde_json::to_string_pretty(&v).expect("JSON")).expect("write");
    let o = docksim(&merge);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for d in [&s0, &s1] {
        set_manifest_key(&d.join("batch.json"), "renderer", Some("C (Vulkan)".into()));
    }
    fails_with(&merge, "holds a merge of this batch's runs drawn on A (Gl)");
}
