//! The CLI: runs and datasets interrupted, resumed, refused.

use super::*;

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

/// A dataset whose worker process dies mid-run stops with that worker named, stops the
/// other, keeps only complete frames in `labels.jsonl`, and the same command resumes it.
#[cfg(target_os = "linux")]
#[test]
fn dataset_stops_when_a_worker_process_dies_and_resumes() {
    if std::thread::available_parallelism().map_or(1, std::num::NonZero::get) < 2 {
        return; // One core: the frames are made in threads, no worker to kill.
    }
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("ds");
    let args = [
        "dataset",
        SCENE,
        "--frames",
        "60",
        "--seed",
        "3",
        "--out",
        &s(&out),
    ];
    let child = Command::new(env!("CARGO_BIN_EXE_docksim"))
        .args(args)
        .current_dir(root())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let parent = child.id().to_string();
    // The parent's `docksim dataset-worker` children, once the first frame is listed.
    let workers = || -> Vec<String> {
        let mut found = Vec::new();
        for e in std::fs::read_dir("/proc").expect("/proc").flatten() {
            let stat = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
            let ppid = stat
                .rsplit(')')
                .next()
                .and_then(|t| t.split_whitespace().nth(1));
            let cmd = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
            if ppid == Some(parent.as_str())
                && String::from_utf8_lossy(&cmd).contains("dataset-worker")
            {
                found.push(e.file_name().to_string_lossy().into_owned());
            }
        }
        found
    };
    let lines = out.join("labels.jsonl");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&lines).map_or(0, |t| t.lines().count()) < 2
        && t0.elapsed().as_secs() < 60
    {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let pids = workers();
    assert_eq!(pids.len(), 2, "two workers on two cores: {pids:?}");
    let killed = Command::new("kill")
        .args(["-KILL", &pids[0]])
        .status()
        .expect("kill");
    assert!(killed.success());
    let o = child.wait_with_output().expect("wait");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "a dead worker fails the dataset: {err}"
    );
    assert!(
        err.contains("ended before it finished (signal: 9"),
        "the dead worker named: {err}"
    );
    assert!(
        err.contains("run the same command again to resume"),
        "{err}"
    );
    assert!(workers().is_empty(), "the other worker stopped too");
    // Only complete frames are listed; the same command completes the dataset.
    let listed = std::fs::read_to_string(&lines).expect("labels");
    assert!(listed.lines().count() < 60, "stopped before the end");
    let o = docksim(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let coco: serde_json::Value =
        serde_json::from_slice(&read_bytes(&out.join("coco_keypoints.json"))).expect("JSON");
    assert_eq!(coco["images"].as_array().map(Vec::len), Some(60));
    assert!(partial_files(&out).is_empty(), "{:?}", partial_files(&out));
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
    // The error is the first write that failed: an RGB frame among those rendered. Which
    // one comes first is the two worker processes' and their I/O threads' scheduling
    // (frames are written as they complete; a loaded machine has written frame 3 first).
    let failed: u32 = err
        .split("train_pbr/000000/rgb/")
        .nth(1)
        .and_then(|t| t.get(..6))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("an RGB frame's write error in {err:?}"));
    assert!(
        failed < rendered && err.contains(&format!("{failed:06}.png: File too large")),
        "the first failing frame ({failed}) is one rendered this run ({rendered}): {err}"
    );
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

/// A dataset records the adapter that drew its frames (`dataset.json`, `dataset_info.json`)
/// and never resumes on another: the frames would mix two rasterizers' pixels. A dataset
/// from before the renderer was recorded is resumed.
#[test]
fn dataset_never_mixes_frames_of_two_rasterizers() {
    let dir = tempfile::tempdir().expect("tmp");
    let ds = dir.path().join("ds");
    let args = [
        "dataset",
        SCENE,
        "--frames",
        "1",
        "--seed",
        "3",
        "--out",
        &s(&ds),
    ];
    let o = docksim(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let info: serde_json::Value =
        serde_json::from_slice(&read_bytes(&ds.join("dataset_info.json"))).expect("JSON");
    let manifest: serde_json::Value =
        serde_json::from_slice(&read_bytes(&ds.join("dataset.json"))).expect("JSON");
    let renderer = manifest["renderer"]
        .as_str()
        .expect("the renderer recorded");
    assert_eq!(info["renderer"], renderer);
    set_manifest_key(
        &ds.join("dataset.json"),
        "renderer",
        Some("Some GPU (Vulkan; driver 1.0)".into()),
    );
    let before = tree(&ds);
    fails_with(
        &args,
        "holds frames drawn on Some GPU (Vulkan; driver 1.0); this docksim would draw on",
    );
    assert_eq!(tree(&ds), before, "a refused resume changed the dataset");
    set_manifest_key(&ds.join("dataset.json"), "renderer", None);
    let o = docksim(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("1 of its 1 frames were already complete"),
        "{err}"
    );
}
