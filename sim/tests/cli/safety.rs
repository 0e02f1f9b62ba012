//! The CLI: writers and readers that never lose or mix a user's data, and messages.

use super::*;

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
    // A step with no tuned gains and none given: refused when the scene is read, so a
    // batch writes nothing (it used to start and record every run as an error).
    let untuned = edited(d, "untuned.json", |v| v["physics"]["dt_s"] = 0.003.into());
    fails_with(
        &["check", &untuned],
        "invalid `physics.motor_gains`: no gains are tuned for dt 0.003 s",
    );
    let out = d.join("untuned-batch");
    fails_with(
        &["batch", &untuned, "--runs", "2", "--out", &s(&out)],
        "invalid `physics.motor_gains`",
    );
    assert!(!out.exists(), "nothing written for a refused scene");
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
