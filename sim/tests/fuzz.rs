//! Fuzz-style properties of the two readers a user feeds files to (issue 12): the scene
//! parser (`Scene::load`: random bytes, and mutated copies of a valid scene) and the
//! frame reader of `docksim locate` (`sim::input::read_frame`: random bytes, PNG and JPEG
//! headers declaring random sizes). Each case: no panic, and an error that names the file
//! and says why.
//!
//! **Peak memory.** Reads are capped ([`sim::input::MAX_SCENE_BYTES`] = 4 MiB for a
//! scene, [`sim::input::MAX_IMAGE_BYTES`] = 64 MiB for an image; the inputs here are
//! under 64 KiB) and a frame is decoded only when its header declares the camera's
//! 1280×1024, under the image crate's limit of 1280·1024·8 bytes + 1 MiB (11.5 MiB). So
//! the process's peak resident set stays far below [`PEAK_RSS_BOUND_MIB`]: a header
//! declaring 30000×30000 (3.6 GB as RGBA) decoded before the size check would pass it.
//! The bound is checked on Linux from `/proc/self/status` (`VmHWM`) after the cases.

use std::path::Path;

use proptest::prelude::*;

/// The peak resident set this test binary may reach, MiB.
const PEAK_RSS_BOUND_MIB: u64 = 256;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
}

fn valid_scene() -> Vec<u8> {
    std::fs::read(root().join("scenes/z-motion.json")).expect("scene")
}

/// The peak resident set of this process, MiB (Linux).
fn peak_rss_mib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024)
}

/// Loads `bytes` as a scene file; an error must start with the file's path and give a
/// reason after it.
fn load_scene(dir: &Path, bytes: &[u8]) -> Result<(), TestCaseError> {
    let path = dir.join("scene.json");
    std::fs::write(&path, bytes).expect("write");
    if let Err(e) = sim::Scene::load(&path) {
        let msg = e.to_string();
        let head = format!("{}: ", path.display());
        prop_assert!(msg.starts_with(&head), "no file in {msg:?}");
        prop_assert!(
            msg.len() > head.len() + 8,
            "no reason after the file: {msg:?}"
        );
    }
    Ok(())
}

/// A PNG whose header declares `w`×`h` (colour type and depth from `kind`), then an IDAT
/// chunk of `data` (maybe not a valid zlib stream), then IEND.
fn png_declaring(w: u32, h: u32, kind: u8, data: &[u8]) -> Vec<u8> {
    let (color, depth) = match kind % 5 {
        0 => (png::ColorType::Rgb, png::BitDepth::Eight),
        1 => (png::ColorType::Rgba, png::BitDepth::Sixteen),
        2 => (png::ColorType::Grayscale, png::BitDepth::One),
        3 => (png::ColorType::GrayscaleAlpha, png::BitDepth::Eight),
        _ => (png::ColorType::Grayscale, png::BitDepth::Eight),
    };
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut wr = enc.write_header().expect("header");
        wr.write_chunk(png::chunk::IDAT, data).expect("chunk");
        // Dropping the writer ends the file (IEND); its complaint about missing rows is
        // not ours.
        let _ = wr.finish();
    }
    out
}

/// A small real JPEG with its SOF0 frame header patched to declare `w`×`h`.
fn jpeg_declaring(w: u16, h: u16) -> Vec<u8> {
    let img = image::RgbImage::from_pixel(16, 16, image::Rgb([40, 80, 120]));
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 80)
        .encode_image(&img)
        .expect("jpeg");
    let sof = out
        .windows(2)
        .position(|p| p == [0xFF, 0xC0])
        .expect("SOF0");
    out[sof + 5..sof + 7].copy_from_slice(&h.to_be_bytes());
    out[sof + 7..sof + 9].copy_from_slice(&w.to_be_bytes());
    out
}

/// Reads `bytes` as the frame of a 1280×1024 camera: no panic, a reason on error, and a
/// declared size other than the camera's refused from the header.
fn read_frame(dir: &Path, bytes: &[u8], declared: Option<(u32, u32)>) -> Result<(), TestCaseError> {
    let path = dir.join("frame.img");
    std::fs::write(&path, bytes).expect("write");
    match sim::input::read_frame(&path, 1280, 1024) {
        Ok(img) => prop_assert_eq!(img.dimensions(), (1280, 1024)),
        Err(why) => {
            let why = why.to_string();
            prop_assert!(why.len() > 10, "no reason: {why:?}");
            if let Some((w, h)) = declared
                && (w, h) != (1280, 1024)
                && w > 0
                && h > 0
            {
                prop_assert!(
                    why.contains(&format!("the frame is {w}×{h} but the camera is 1280×1024")),
                    "{w}×{h} not refused from its header: {why:?}"
                );
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn scene_parser_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..2048)) {
        let dir = tempfile::tempdir().expect("tmp");
        load_scene(dir.path(), &bytes)?;
    }

    #[test]
    fn scene_parser_mutated_valid_scene(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
        cut in proptest::option::of(any::<prop::sample::Index>()),
        insert in proptest::option::of((
            any::<prop::sample::Index>(),
            prop::sample::select(vec![
                "1e308", "-1e308", "1e-320", "-0", "NaN", "null", "[]", "{}", "\"\u{1b}[2J\"",
                "\u{feff}", "99999999999999999999", "garbage", ",", "]", "}", "\"x\":1,",
            ]),
        )),
    ) {
        let mut bytes = valid_scene();
        for (i, b) in edits {
            let k = i.index(bytes.len());
            bytes[k] = b;
        }
        if let Some((i, text)) = insert {
            let k = i.index(bytes.len());
            bytes.splice(k..k, text.bytes());
        }
        if let Some(c) = cut {
            bytes.truncate(c.index(bytes.len()));
        }
        let dir = tempfile::tempdir().expect("tmp");
        load_scene(dir.path(), &bytes)?;
    }

    #[test]
    fn frame_reader_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        let dir = tempfile::tempdir().expect("tmp");
        read_frame(dir.path(), &bytes, None)?;
    }

    #[test]
    fn frame_reader_png_headers_of_random_sizes(
        w in prop_oneof![1u32..=64, 1u32..=30_000, Just(1280u32)],
        h in prop_oneof![1u32..=64, 1u32..=30_000, Just(1024u32)],
        kind in any::<u8>(),
        data in proptest::collection::vec(any::<u8>(), 0..512),
    ) {
        let dir = tempfile::tempdir().expect("tmp");
        read_frame(dir.path(), &png_declaring(w, h, kind, &data), Some((w, h)))?;
    }

    #[test]
    fn frame_reader_jpeg_headers_of_random_sizes(
        w in prop_oneof![1u16..=64, 1u16..=u16::MAX, Just(1280u16)],
        h in prop_oneof![1u16..=64, 1u16..=u16::MAX, Just(1024u16)],
    ) {
        let dir = tempfile::tempdir().expect("tmp");
        let declared = (u32::from(w), u32::from(h));
        read_frame(dir.path(), &jpeg_declaring(w, h), Some(declared))?;
    }
}

/// The CLI on a few of the same inputs: exit status 1 (never a signal), the file named.
#[test]
fn locate_cli_names_the_file_on_hostile_frames() {
    let dir = tempfile::tempdir().expect("tmp");
    let inputs: Vec<(&str, Vec<u8>)> = vec![
        ("zeros.png", vec![0; 1000]),
        ("huge.png", png_declaring(30_000, 30_000, 1, &[0; 64])),
        ("wide.png", png_declaring(1_000_000, 1, 0, &[0; 64])),
        (
            "camera-size-garbage.png",
            png_declaring(1280, 1024, 0, &[7; 300]),
        ),
        ("huge.jpg", jpeg_declaring(65_000, 65_000)),
        ("scene-as-image.png", valid_scene()),
    ];
    for (name, bytes) in inputs {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).expect("write");
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_docksim"))
            .args([
                "locate",
                "scenes/z-motion.json",
                &path.display().to_string(),
            ])
            .current_dir(root())
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(
            err.contains(&format!("{}: ", path.display())),
            "{name}: the file is not named: {err}"
        );
    }
}

/// The largest declared sizes, run here (the tests of this file run in parallel, in no
/// set order), then the process's peak resident set read against the bound.
#[test]
fn peak_memory_is_bounded() {
    let dir = tempfile::tempdir().expect("tmp");
    for (w, h) in [
        (30_000, 30_000),
        (20_000, 20_000),
        (1_000_000, 1),
        (1, 1_000_000),
    ] {
        for kind in 0..5 {
            let bytes = png_declaring(w, h, kind, &[0; 256]);
            let path = dir.path().join("f.png");
            std::fs::write(&path, bytes).expect("write");
            let why = sim::input::read_frame(&path, 1280, 1024)
                .expect_err("refused")
                .to_string();
            assert!(why.contains("before decoding"), "{why}");
        }
    }
    for (w, h) in [(65_000, 65_000), (1280, 1024)] {
        let path = dir.path().join("f.jpg");
        std::fs::write(&path, jpeg_declaring(w, h)).expect("write");
        let _ = sim::input::read_frame(&path, 1280, 1024);
    }
    match peak_rss_mib() {
        Some(mib) => {
            eprintln!("peak resident set {mib} MiB (bound {PEAK_RSS_BOUND_MIB} MiB)");
            assert!(mib < PEAK_RSS_BOUND_MIB, "peak resident set {mib} MiB");
        }
        None => eprintln!("no /proc/self/status: the peak memory is not measured here"),
    }
}
