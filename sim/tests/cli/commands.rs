//! The CLI: locate, check, step-response and render.

use super::*;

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
        v["physics"]["dt_s"] = 0.003.into()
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
fn adapters_lists_them_and_marks_the_one_frames_are_drawn_on() {
    let o = docksim(&["adapters", "--json"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    let list: Vec<serde_json::Value> = serde_json::from_slice(&o.stdout).expect("JSON");
    let chosen: Vec<&serde_json::Value> = list.iter().filter(|a| a["chosen"] == true).collect();
    assert_eq!(chosen.len(), 1, "{list:?}");
    let name = chosen[0]["name"].as_str().expect("a name");
    // `render` says which adapter drew the frame: the one marked.
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("f.png");
    let r = docksim(&["render", SCENE, "--out", &out.display().to_string()]);
    let rerr = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{rerr}");
    assert!(
        rerr.contains(&format!("on {name} (")),
        "{rerr} does not name {name}"
    );
    // A name that matches nothing: refused, naming it and what there is.
    let o = Command::new(env!("CARGO_BIN_EXE_docksim"))
        .args(["adapters"])
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-here")
        .current_dir(root())
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("no-such-adapter-here") && err.contains(name),
        "{err}"
    );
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
