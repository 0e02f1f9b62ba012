//! Synthetic camera datasets with labels (`docksim dataset`): frames of the testbed placed
//! at random poses, in BOP's scenewise layout plus a COCO keypoints file.
//!
//! Layout of `DIR` (the conventions are restated in `DIR/README.md`, written with it):
//!
//! ```text
//! DIR/README.md
//! DIR/dataset.json                 the manifest: scene (name, hash), seed, frames, options
//! DIR/labels.jsonl                 one line per complete frame: its BOP and COCO entries
//! DIR/coco_keypoints.json          COCO keypoints: A, B, C, then the four tire centres
//! DIR/models/obj_000001.ply        the gear's four tires, gear frame O2, mm
//! DIR/models/models_info.json
//! DIR/000000/rgb/000000.png ...    the frames (PNG, RGB 8 bit)
//! DIR/000000/scene_camera.json     cam_K (row-major, OpenCV pixel convention)
//! DIR/000000/scene_gt.json         cam_R_m2c (row-major), cam_t_m2c (mm): gear → camera
//! DIR/000000/scene_gt_info.json    bbox_obj, bbox_visib, px_count_all/visib, visib_fract
//! ```
//!
//! Frame k's randomness comes from ChaCha8 seeded with the master seed, stream k: the same
//! seed gives identical files, and any frame can be regenerated alone. Every file is
//! written to a temporary name and renamed (a failed write removes its temporary file).
//!
//! **Interrupted and resumed.** A frame's line is appended to `labels.jsonl`, in one
//! write, once its PNG is in place: an interrupted dataset's `labels.jsonl` lists exactly
//! its complete frames, each with every label the final files give it. Running the same
//! command (same scene, seed, frames and options: `dataset.json`) into the same folder
//! resumes it, making only the missing frames; the BOP and COCO files are written, from
//! the lines, once every frame is complete, identical to those of an uninterrupted run.
//! Any other non-empty folder (another dataset's, one without `dataset.json`) is refused,
//! one process writes a folder at a time (`.docksim.lock`), and the first write error
//! stops the run.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose, TireId};
use glam::{DMat3, DVec2, DVec3};
use image::RgbaImage;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

use crate::check::chaser_home_o3;
use crate::frames::{FrameSource, ViewKind};
use crate::render::testbed::tire_id_of;
use crate::render::{RenderError, TestbedStyle, View};
use crate::scene::Scene;
use crate::world::testbed::{Testbed, TestbedError};

/// BOP object id of the gear.
pub const GEAR_OBJ_ID: u32 = 1;
/// The COCO keypoints, in order.
pub const KEYPOINT_NAMES: [&str; 7] = [
    "A",
    "B",
    "C",
    "tire_front_right",
    "tire_front_left",
    "tire_b",
    "tire_c",
];

/// What `docksim dataset` does.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetOptions {
    /// Number of frames.
    pub frames: u32,
    /// Master seed.
    pub seed: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Randomize the light's direction and strengths per frame.
    pub randomize_lighting: bool,
    /// Randomize the pixel noise σ per frame (0..4 grey levels) on top of the scene's.
    pub randomize_noise: bool,
    /// Fraction of frames whose chaser stands raised and level toward the docking pose
    /// without the plan's tilt, its gripper hiding part of the tires.
    pub occluded_fraction: f64,
    /// Show a progress bar (on a terminal only).
    pub progress: bool,
}

/// What a run produced.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DatasetSummary {
    /// Frames in the dataset.
    pub frames: u32,
    /// Frames already complete in the folder (a resumed dataset), not made again.
    pub resumed: u32,
    /// Wall time, s.
    pub wall_s: f64,
    /// Frames made per second this run, PNG writes included.
    pub frames_per_s: f64,
    /// Median time to place, render (colour and two label passes) and label one frame, ms.
    pub median_frame_ms: f64,
    /// The adapter.
    pub adapter: String,
}

/// Why a dataset run failed.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The output folder cannot be used.
    #[error("output folder {path}: {reason}")]
    Output {
        /// The folder or file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A bad option.
    #[error("{0}")]
    Option(String),
    /// The scene cannot be placed.
    #[error(transparent)]
    Testbed(#[from] TestbedError),
    /// The scene's geometry check failed.
    #[error(transparent)]
    Check(#[from] crate::check::CheckError),
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The run stopped at its first write error.
    #[error(
        "{error}: stopped at this first write error after {rendered} frames rendered this run ({written} written with their labels; run the same command again to resume)"
    )]
    Stopped {
        /// The first error.
        error: Box<DatasetError>,
        /// Frames rendered this run.
        rendered: u32,
        /// Frames written (PNG and label line) this run.
        written: u32,
    },
    /// A frame could not be written (the frames before it are complete and labelled).
    #[error("writing {path}: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> DatasetError {
    DatasetError::Write {
        path: path.to_owned(),
        reason: e.to_string(),
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
/// A target that exists and is not a regular file (a device, a FIFO, a folder) is refused.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    crate::output::check_file(path).map_err(std::io::Error::other)?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if written.is_err() {
        // A write that failed (a full disk) leaves no `.partial` behind.
        let _ = fs::remove_file(&tmp);
    }
    written
}

/// Encodes `img` as an RGB PNG (fast compression).
pub fn encode_png(img: &RgbaImage) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let rgb = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
    let mut out = Vec::with_capacity(rgb.len() / 2);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub).write_image(
        rgb.as_raw(),
        rgb.width(),
        rgb.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

/// Writes `img` atomically as `format` (PNG, or JPEG at quality 95; RGB either way).
pub fn write_image_atomic(
    path: &Path,
    img: &RgbaImage,
    format: image::ImageFormat,
) -> Result<(), DatasetError> {
    let bytes = match format {
        image::ImageFormat::Jpeg => {
            let rgb = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
            let mut out = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 95)
                .encode_image(&rgb)
                .map_err(|e| write_err(path, e))?;
            out
        }
        _ => encode_png(img).map_err(|e| write_err(path, e))?,
    };
    write_atomic(path, &bytes).map_err(|e| write_err(path, e))
}

/// Writes `img` as a PNG atomically.
pub fn write_png_atomic(path: &Path, img: &RgbaImage) -> Result<(), DatasetError> {
    let bytes = encode_png(img).map_err(|e| write_err(path, e))?;
    write_atomic(path, &bytes).map_err(|e| write_err(path, e))
}

/// One frame's labels.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLabels {
    /// The gear's true pose (O2 in O1) in the frame.
    pub gear: GearPose,
    /// Gear → camera rotation, row-major.
    pub cam_r_m2c: [f64; 9],
    /// Gear origin in the camera frame, mm.
    pub cam_t_m2c: [f64; 3],
    /// Keypoints (x, y, visibility 0/1/2) in [`KEYPOINT_NAMES`] order; continuous pixel
    /// coordinates (top-left corner (0, 0), pixel centres at +0.5).
    pub keypoints: [(f64, f64, u8); 7],
    /// Tire pixels with nothing in front (label pass without the other bodies), per tire.
    pub px_all: [u64; 4],
    /// Tire pixels seen in the frame, per tire.
    pub px_visib: [u64; 4],
    /// Bounding box (x, y, w, h) of all tire pixels unoccluded, or `[-1; 4]` when none.
    pub bbox_obj: [i64; 4],
    /// Bounding box of the visible tire pixels, or `[-1; 4]` when none.
    pub bbox_visib: [i64; 4],
    /// Whether the chaser was raised to occlude.
    pub occluder: bool,
}

/// Counts and bounding box of tire pixels in a label pass.
fn count_tires(img: &RgbaImage) -> ([u64; 4], [i64; 4]) {
    let mut n = [0u64; 4];
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    for (x, y, px) in img.enumerate_pixels() {
        if let Some(k) = tire_id_of(px) {
            n[k] += 1;
            let (x, y) = (i64::from(x), i64::from(y));
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
    }
    let bbox = if x1 >= x0 {
        [x0, y0, x1 - x0 + 1, y1 - y0 + 1]
    } else {
        [-1; 4]
    };
    (n, bbox)
}

/// The frame's labels from the testbed's true gear pose and the two label passes.
pub fn label_frame(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
    visible_pass: &RgbaImage,
    unoccluded_pass: &RgbaImage,
    occluder: bool,
) -> FrameLabels {
    let n2c = camera.nav_to_cam();
    let r = n2c * pose.gear_to_nav();
    let t = n2c * pose.position_mm;
    let (px_visib, bbox_visib) = count_tires(visible_pass);
    let (px_all, bbox_obj) = count_tires(unoccluded_pass);
    let (w, h) = (camera.width_px, camera.height_px);
    let inside = |p: DVec2| {
        p.is_finite() && p.x >= 0.0 && p.y >= 0.0 && p.x < f64::from(w) && p.y < f64::from(h)
    };
    let project = |p_gear: DVec3| {
        camera
            .project_nav(pose.to_nav(p_gear))
            .unwrap_or(DVec2::NAN)
    };
    // A tire is seen when its own pixels cover its centre's projection.
    let tire_seen: [bool; 4] = std::array::from_fn(|k| {
        let c = project(gear.tire_centres()[k]);
        inside(c) && tire_id_of(visible_pass.get_pixel(c.x as u32, c.y as u32)) == Some(k)
    });
    // A keypoint: 0 outside the image, 2 when its tires (both front ones for A) are
    // seen, else 1.
    let seen = |p: DVec2, tires: &[usize]| -> (f64, f64, u8) {
        if !inside(p) {
            return (0.0, 0.0, 0);
        }
        let v = if tires.iter().all(|&k| tire_seen[k]) {
            2
        } else {
            1
        };
        (p.x, p.y, v)
    };
    let kp = gear.keypoints();
    let centres = gear.tire_centres();
    let (fr, fl, b, c) = (
        TireId::FrontRight as usize,
        TireId::FrontLeft as usize,
        TireId::RearB as usize,
        TireId::RearC as usize,
    );
    let keypoints = [
        seen(project(kp[0]), &[fr, fl]),
        seen(project(kp[1]), &[b]),
        seen(project(kp[2]), &[c]),
        seen(project(centres[fr]), &[fr]),
        seen(project(centres[fl]), &[fl]),
        seen(project(centres[b]), &[b]),
        seen(project(centres[c]), &[c]),
    ];
    let rows = r.transpose();
    FrameLabels {
        gear: *pose,
        cam_r_m2c: [
            rows.x_axis.x,
            rows.x_axis.y,
            rows.x_axis.z,
            rows.y_axis.x,
            rows.y_axis.y,
            rows.y_axis.z,
            rows.z_axis.x,
            rows.z_axis.y,
            rows.z_axis.z,
        ],
        cam_t_m2c: t.to_array(),
        keypoints,
        px_all,
        px_visib,
        bbox_obj,
        bbox_visib,
        occluder,
    }
}

/// The random poses and looks of frame `k`.
#[derive(Debug, Clone, PartialEq)]
struct FrameDraw {
    gear: GearPose,
    chaser_o3: Option<DVec3>,
    style: TestbedStyle,
    pixel_sigma: f64,
    noise_seed: u64,
}

fn draw_frame(scene: &Scene, opts: &DatasetOptions, k: u32) -> FrameDraw {
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    rng.set_stream(u64::from(k));
    let (rest, excursion) = scene.target.as_ref().map_or_else(
        || (GearPose::default(), [0.0; 6]),
        |t| (t.rest_pose(), t.motion.max_excursion()),
    );
    let mut u = |a: f64| {
        if a > 0.0 {
            rng.random_range(-a..=a)
        } else {
            0.0
        }
    };
    let d: [f64; 6] = std::array::from_fn(|i| u(excursion[i]));
    let gear = GearPose {
        position_mm: rest.position_mm + DVec3::new(d[0], d[1], d[2]),
        roll_deg: rest.roll_deg + d[3],
        pitch_deg: rest.pitch_deg + d[4],
        yaw_deg: rest.yaw_deg + d[5],
    };
    let occlude = rng.random_range(0.0..1.0) < opts.occluded_fraction;
    let chaser_o3 = match (&scene.chaser, occlude) {
        (Some(c), true) => {
            // Straight up from the start toward the docking height, level: the path the
            // plan's tilt exists to avoid.
            let rise = c.mechanism.h_ct_mm + c.mechanism.h_c_mm - c.mechanism.h_t_mm;
            let frac = rng.random_range(0.4..1.0);
            Some(chaser_home_o3(c) - DVec3::Z * rise * frac)
        }
        _ => None,
    };
    let mut style = TestbedStyle::default();
    if opts.randomize_lighting {
        style.ambient = rng.random_range(0.25..0.45);
        style.diffuse = rng.random_range(0.45..0.8);
        style.light_dir_nav = DVec3::new(
            rng.random_range(-0.6..0.6),
            rng.random_range(-0.6..0.6),
            -1.0,
        );
    }
    let pixel_sigma = if opts.randomize_noise {
        rng.random_range(0.0..4.0)
    } else {
        0.0
    };
    let noise_seed = rng.random_range(0..u64::MAX);
    FrameDraw {
        gear,
        chaser_o3,
        style,
        pixel_sigma,
        noise_seed,
    }
}

/// Most frames in one dataset (`--frames`).
pub const MAX_FRAMES: u32 = 1_000_000;

/// The dataset's manifest, `DIR/dataset.json`: which dataset the folder holds. A run
/// resumes a folder whose manifest equals its own and refuses any other.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetManifest {
    /// Scene name.
    pub scene: String,
    /// [`crate::batch::scene_hash`] of the scene.
    pub scene_hash: String,
    /// Master seed.
    pub seed: u64,
    /// Frames of the whole dataset.
    pub frames: u32,
    /// `--randomize-lighting`.
    pub randomize_lighting: bool,
    /// `--randomize-noise`.
    pub randomize_noise: bool,
    /// `--occluded-fraction`.
    pub occluded_fraction: f64,
}

/// The manifest's file name.
pub const MANIFEST: &str = "dataset.json";

/// The per-frame label lines, `DIR/labels.jsonl`: one JSON object per complete frame,
/// appended in one write once the frame's PNG is in place.
pub const LABEL_LINES: &str = "labels.jsonl";

/// Longest label line read back, bytes (a line is about 1.5 KB).
const MAX_LABEL_LINE_BYTES: u64 = 16 << 10;

/// Whether `out` can take the dataset `m`: `Ok(false)` for a new (or empty) folder,
/// `Ok(true)` for this same dataset to resume, `Err(why)` for anything else.
fn dataset_folder(out: &Path, m: &DatasetManifest) -> Result<bool, String> {
    let Ok(entries) = fs::read_dir(out) else {
        return Ok(false);
    };
    let mut names: Vec<String> = entries
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != crate::output::LOCK_FILE)
        .collect();
    if names.is_empty() {
        return Ok(false);
    }
    let mpath = out.join(MANIFEST);
    if fs::symlink_metadata(&mpath).is_err() {
        names.sort();
        let shown = names.iter().take(4).cloned().collect::<Vec<_>>().join(", ");
        let what = if names
            .iter()
            .any(|n| n == "coco_keypoints.json" || n == "000000")
        {
            "holds a dataset without a dataset.json (written before datasets had one, or by another tool)"
        } else {
            "is not empty and holds no dataset.json"
        };
        return Err(format!(
            "{what} ({}{}): refusing to mix a dataset into it; use a new or empty folder",
            crate::scene::printable(&shown),
            if names.len() > 4 { ", ..." } else { "" }
        ));
    }
    let bytes =
        crate::input::read_bounded(&mpath, crate::input::MAX_MANIFEST_BYTES, "dataset manifest")
            .map_err(|why| format!("{}: {why}", mpath.display()))?;
    let old: DatasetManifest = serde_json::from_slice(&bytes).map_err(|e| {
        format!(
            "{}: not a dataset manifest ({e}): refusing to mix a dataset into the folder",
            mpath.display()
        )
    })?;
    if old != *m {
        return Err(format!(
            "holds another dataset (scene {} {}, seed {}, {} frames, lighting {}, noise {}, occluded {}); \
             this one is scene {} {}, seed {}, {} frames, lighting {}, noise {}, occluded {}: use another --out",
            crate::scene::printable(&old.scene),
            old.scene_hash,
            old.seed,
            old.frames,
            old.randomize_lighting,
            old.randomize_noise,
            old.occluded_fraction,
            crate::scene::printable(&m.scene),
            m.scene_hash,
            m.seed,
            m.frames,
            m.randomize_lighting,
            m.randomize_noise,
            m.occluded_fraction
        ));
    }
    Ok(true)
}

/// The complete frames of `DIR/labels.jsonl` (by frame index): a line whose frame is
/// outside the dataset is refused; a line cut by a crash, or whose PNG is missing, is
/// skipped (that frame is made again).
fn read_label_lines(
    path: &Path,
    rgb_dir: &Path,
    frames: u32,
) -> Result<BTreeMap<u32, Value>, DatasetError> {
    let mut out = BTreeMap::new();
    if fs::symlink_metadata(path).is_err() {
        return Ok(out);
    }
    let max = (u64::from(frames) + 16) * MAX_LABEL_LINE_BYTES;
    let bytes =
        crate::input::read_bounded(path, max, "label file").map_err(|why| write_err(path, why))?;
    for (n, line) in bytes.split(|&b| b == b'\n').enumerate() {
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let Ok(v) = serde_json::from_slice::<Value>(line) else {
            eprintln!(
                "{}: line {} unreadable (cut by a crash?), its frame will be made again",
                path.display(),
                n + 1
            );
            continue;
        };
        let Some(k) = v["frame"].as_u64().and_then(|k| u32::try_from(k).ok()) else {
            return Err(write_err(
                path,
                format!("line {}: no frame index: not this dataset's", n + 1),
            ));
        };
        if k >= frames {
            return Err(write_err(
                path,
                format!(
                    "line {}: frame {k} is outside this dataset of {frames} frames: refusing to adopt it",
                    n + 1
                ),
            ));
        }
        if rgb_dir.join(frame_file(k)).is_file() {
            out.entry(k).or_insert(v);
        }
    }
    Ok(out)
}

/// Frame `k`'s PNG, in `000000/rgb/`.
fn frame_file(k: u32) -> String {
    format!("{k:06}.png")
}

/// Generates the dataset, or resumes it; see the module doc.
pub fn generate(scene: &Scene, opts: &DatasetOptions) -> Result<DatasetSummary, DatasetError> {
    if opts.frames == 0 {
        return Err(DatasetError::Option("--frames must be at least 1".into()));
    }
    if opts.frames > MAX_FRAMES {
        return Err(DatasetError::Option(format!(
            "--frames {}: at most {MAX_FRAMES} frames in one dataset",
            opts.frames
        )));
    }
    crate::output::check_dir(&opts.out).map_err(|reason| DatasetError::Output {
        path: opts.out.clone(),
        reason,
    })?;
    if !(0.0..=1.0).contains(&opts.occluded_fraction) {
        return Err(DatasetError::Option(
            "--occluded-fraction must be within 0..=1".into(),
        ));
    }
    crate::check::check(scene)?;
    let manifest = DatasetManifest {
        scene: scene.name.clone(),
        scene_hash: crate::batch::scene_hash(scene),
        seed: opts.seed,
        frames: opts.frames,
        randomize_lighting: opts.randomize_lighting,
        randomize_noise: opts.randomize_noise,
        occluded_fraction: opts.occluded_fraction,
    };
    let output = |reason: String| DatasetError::Output {
        path: opts.out.clone(),
        reason,
    };
    dataset_folder(&opts.out, &manifest).map_err(output)?;
    fs::create_dir_all(&opts.out).map_err(|e| output(format!("cannot create it: {e}")))?;
    let _lock = crate::output::lock_folder(&opts.out)
        .map_err(|(path, reason)| DatasetError::Output { path, reason })?;
    // Again under the lock: another dataset may have started meanwhile.
    let resuming = dataset_folder(&opts.out, &manifest).map_err(output)?;
    let scene_dir = opts.out.join("000000");
    let rgb_dir = scene_dir.join("rgb");
    let models_dir = opts.out.join("models");
    for d in [&rgb_dir, &models_dir] {
        fs::create_dir_all(d).map_err(|e| DatasetError::Output {
            path: d.clone(),
            reason: format!("cannot create it: {e}"),
        })?;
    }
    let probe = rgb_dir.join(".docksim-write-test");
    fs::write(&probe, b"ok")
        .and_then(|()| fs::remove_file(&probe))
        .map_err(|e| DatasetError::Output {
            path: rgb_dir.clone(),
            reason: format!("not writable: {e}"),
        })?;
    let mpath = opts.out.join(MANIFEST);
    if !resuming {
        let text =
            serde_json::to_string_pretty(&manifest).map_err(|e| write_err(&mpath, e))? + "\n";
        write_atomic(&mpath, text.as_bytes()).map_err(|e| write_err(&mpath, e))?;
    }
    write_models(scene, &opts.out)?;
    let readme = opts.out.join("README.md");
    write_atomic(&readme, dataset_readme(scene, opts).as_bytes())
        .map_err(|e| write_err(&readme, e))?;
    let lpath = opts.out.join(LABEL_LINES);
    crate::output::check_file(&lpath).map_err(|why| write_err(&lpath, why))?;
    let done = read_label_lines(&lpath, &rgb_dir, opts.frames)?;
    let resumed = u32::try_from(done.len()).unwrap_or(u32::MAX);
    let mut lines_file = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&lpath)
        .map_err(|e| write_err(&lpath, e))?;
    // A line cut by a crash ends without a newline: end it, so the next line starts on
    // its own (the cut line is skipped when read, its frame made again).
    if fs::metadata(&lpath).is_ok_and(|m| m.len() > 0) {
        let mut last = [0u8; 1];
        let ends_cut = fs::File::open(&lpath).is_ok_and(|mut f| {
            use std::io::{Read, Seek, SeekFrom};
            f.seek(SeekFrom::End(-1)).is_ok() && f.read_exact(&mut last).is_ok() && last[0] != b'\n'
        });
        if ends_cut {
            writeln!(lines_file).map_err(|e| write_err(&lpath, e))?;
        }
    }
    let lines_file = Mutex::new(lines_file);

    let mut source = FrameSource::new(scene, ViewKind::Camera)?;
    let adapter = source.renderer().adapter_info().name.clone();
    let view = View::camera(&scene.camera);
    let base_effects = scene.noise;
    let started = Instant::now();
    let bar = progress_bar(opts);
    bar.inc(u64::from(resumed));
    let mut frame_ms = Vec::new();
    let mut rendered = 0u32;
    // PNG encoding, writing and the label line run on two threads beside the renderer.
    // The first write error stops everything: no frame is rendered or written after it.
    let (tx, rx) = mpsc::sync_channel::<(u32, RgbaImage, String)>(4);
    let rx = Arc::new(Mutex::new(rx));
    let first_error: Mutex<Option<DatasetError>> = Mutex::new(None);
    let stopped = AtomicBool::new(false);
    let written = AtomicU32::new(0);
    let fail = |e: DatasetError| {
        stopped.store(true, Ordering::SeqCst);
        if let Ok(mut w) = first_error.lock() {
            w.get_or_insert(e);
        }
    };
    let result: Result<(), DatasetError> = std::thread::scope(|s| {
        for _ in 0..2 {
            let rx = Arc::clone(&rx);
            let rgb_dir = rgb_dir.clone();
            let (lines_file, lpath, stopped, written, fail) =
                (&lines_file, &lpath, &stopped, &written, &fail);
            s.spawn(move || {
                loop {
                    let job = match rx.lock() {
                        Ok(guard) => guard.recv(),
                        Err(_) => return,
                    };
                    let Ok((k, img, line)) = job else {
                        return;
                    };
                    if stopped.load(Ordering::SeqCst) {
                        continue;
                    }
                    let path = rgb_dir.join(frame_file(k));
                    if let Err(e) = write_png_atomic(&path, &img) {
                        fail(e);
                        continue;
                    }
                    // The frame is on disk: its labels, in one write.
                    let Ok(mut f) = lines_file.lock() else {
                        return;
                    };
                    if let Err(e) = f.write_all(line.as_bytes()) {
                        drop(f);
                        fail(write_err(lpath, e));
                        continue;
                    }
                    written.fetch_add(1, Ordering::Relaxed);
                }
            });
        }
        let mut render_all = || -> Result<(), DatasetError> {
            for k in 0..opts.frames {
                if stopped.load(Ordering::SeqCst) {
                    break;
                }
                if done.contains_key(&k) {
                    continue;
                }
                let t0 = Instant::now();
                let d = draw_frame(scene, opts, k);
                let tb = Testbed::new_posed(
                    scene,
                    Some(&d.gear),
                    d.chaser_o3.map(|o| (o, DMat3::IDENTITY)),
                )?;
                source.set_style(d.style);
                let mut effects = base_effects;
                effects.pixel_sigma += d.pixel_sigma;
                source.set_effects(effects);
                let img = source.frame(&tb, d.noise_seed)?;
                let visible = source.label_pass(&tb, &view, true)?;
                let unoccluded = source.label_pass(&tb, &view, false)?;
                let l = label_frame(
                    &scene.camera,
                    &scene.gear,
                    &tb.gear_pose(),
                    &visible,
                    &unoccluded,
                    d.chaser_o3.is_some(),
                );
                let mut line = serde_json::to_string(&frame_labels_json(&scene.camera, k, &l))
                    .map_err(|e| write_err(&lpath, e))?;
                line.push('\n');
                frame_ms.push(t0.elapsed().as_secs_f64() * 1e3);
                rendered += 1;
                if tx.send((k, img, line)).is_err() {
                    break;
                }
                bar.inc(1);
            }
            Ok(())
        };
        let r = render_all();
        drop(tx);
        r
    });
    // The writers are joined.
    bar.finish_and_clear();
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(DatasetError::Stopped {
            error: Box::new(e),
            rendered,
            written: written.into_inner(),
        });
    }
    result?;
    // Every frame and its line are on disk: the BOP and COCO files from the lines.
    let lines = read_label_lines(&lpath, &rgb_dir, opts.frames)?;
    if lines.len() as u64 != u64::from(opts.frames) {
        return Err(write_err(
            &lpath,
            format!(
                "lists {} of the {} frames after the run: the labels were not all written",
                lines.len(),
                opts.frames
            ),
        ));
    }
    write_labels(scene, &opts.out, &scene_dir, &lines)?;
    let wall_s = started.elapsed().as_secs_f64();
    frame_ms.sort_by(f64::total_cmp);
    Ok(DatasetSummary {
        frames: opts.frames,
        resumed,
        wall_s,
        frames_per_s: f64::from(rendered) / wall_s,
        median_frame_ms: frame_ms.get(frame_ms.len() / 2).copied().unwrap_or(0.0),
        adapter,
    })
}

fn progress_bar(opts: &DatasetOptions) -> indicatif::ProgressBar {
    if !opts.progress {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(u64::from(opts.frames));
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{spinner} frames {pos}/{len} [{bar:30}] {per_sec} eta {eta}",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

fn write_json(path: &Path, v: &Value) -> Result<(), DatasetError> {
    let text = serde_json::to_string_pretty(v).map_err(|e| write_err(path, e))?;
    write_atomic(path, text.as_bytes()).map_err(|e| write_err(path, e))
}

/// OpenCV/BOP intrinsics: integer pixel coordinates at pixel centres, so the principal
/// point is ours (top-left corner at (0, 0)) less half a pixel.
pub fn cam_k_opencv(camera: &Camera) -> [f64; 9] {
    [
        camera.fx_px,
        0.0,
        camera.cx_px - 0.5,
        0.0,
        camera.fy_px,
        camera.cy_px - 0.5,
        0.0,
        0.0,
        1.0,
    ]
}

/// Frame `k`'s line of `labels.jsonl`: everything the BOP and COCO files say about it,
/// under the keys `scene_camera`, `scene_gt`, `scene_gt_info` (BOP, frame key `k`),
/// `coco_image` and `coco_annotation` (COCO), and `frame` = k.
pub fn frame_labels_json(cam: &Camera, k: u32, l: &FrameLabels) -> Value {
    let all: u64 = l.px_all.iter().sum();
    let visib: u64 = l.px_visib.iter().sum();
    let flat: Vec<Value> = l
        .keypoints
        .iter()
        .flat_map(|&(x, y, v)| [json!(x), json!(y), json!(v)])
        .collect();
    let bbox = if l.bbox_visib[0] >= 0 {
        l.bbox_visib
    } else {
        l.bbox_obj
    };
    json!({
        "frame": k,
        "scene_camera": { "cam_K": cam_k_opencv(cam), "depth_scale": 1.0 },
        "scene_gt": [{ "obj_id": GEAR_OBJ_ID, "cam_R_m2c": l.cam_r_m2c, "cam_t_m2c": l.cam_t_m2c }],
        "scene_gt_info": [{
            "bbox_obj": l.bbox_obj,
            "bbox_visib": l.bbox_visib,
            "px_count_all": all,
            "px_count_valid": all,
            "px_count_visib": visib,
            "visib_fract": if all > 0 { visib as f64 / all as f64 } else { 0.0 },
            "tires_px_count_all": l.px_all,
            "tires_px_count_visib": l.px_visib,
            "chaser_raised": l.occluder,
        }],
        "coco_image": {
            "id": k,
            "file_name": format!("000000/rgb/{}", frame_file(k)),
            "width": cam.width_px,
            "height": cam.height_px,
        },
        "coco_annotation": {
            "id": k + 1,
            "image_id": k,
            "category_id": 1,
            "keypoints": flat,
            "num_keypoints": l.keypoints.iter().filter(|p| p.2 > 0).count(),
            "bbox": bbox,
            "area": visib,
            "iscrowd": 0,
            "gear_pose_o1": {
                "x_mm": l.gear.position_mm.x, "y_mm": l.gear.position_mm.y,
                "z_mm": l.gear.position_mm.z, "roll_deg": l.gear.roll_deg,
                "pitch_deg": l.gear.pitch_deg, "yaw_deg": l.gear.yaw_deg,
            },
        },
    })
}

/// The BOP and COCO files from the frames' label lines (in frame order), each written
/// atomically.
fn write_labels(
    scene: &Scene,
    out: &Path,
    scene_dir: &Path,
    lines: &BTreeMap<u32, Value>,
) -> Result<(), DatasetError> {
    let mut scene_camera = serde_json::Map::new();
    let mut scene_gt = serde_json::Map::new();
    let mut gt_info = serde_json::Map::new();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for (&k, v) in lines {
        let key = k.to_string();
        scene_camera.insert(key.clone(), v["scene_camera"].clone());
        scene_gt.insert(key.clone(), v["scene_gt"].clone());
        gt_info.insert(key, v["scene_gt_info"].clone());
        images.push(v["coco_image"].clone());
        annotations.push(v["coco_annotation"].clone());
    }
    write_json(
        &scene_dir.join("scene_camera.json"),
        &Value::Object(scene_camera),
    )?;
    write_json(&scene_dir.join("scene_gt.json"), &Value::Object(scene_gt))?;
    write_json(
        &scene_dir.join("scene_gt_info.json"),
        &Value::Object(gt_info),
    )?;
    let coco = json!({
        "info": {
            "description": format!("docksim synthetic frames of scene `{}`", scene.name),
            "version": "1",
        },
        "images": images,
        "annotations": annotations,
        "categories": [{
            "id": 1,
            "name": "landing_gear",
            "supercategory": "aircraft",
            "keypoints": KEYPOINT_NAMES,
            "skeleton": [[1, 2], [2, 3], [3, 1], [4, 5]],
        }],
    });
    write_json(&out.join("coco_keypoints.json"), &coco)
}

/// The gear's tires as one PLY mesh in the gear frame (mm), and BOP's models_info.json.
fn write_models(scene: &Scene, out: &Path) -> Result<(), DatasetError> {
    use crate::render::Mesh;
    let g = &scene.gear;
    let tire = Mesh::cylinder(g.tire_radius_mm, g.tire_width_mm, 64);
    let mut verts = Vec::new();
    let mut faces = Vec::new();
    for c in g.tire_centres() {
        let base = verts.len();
        for v in &tire.vertices {
            verts.push([
                f64::from(v[0]) + c.x,
                f64::from(v[1]) + c.y,
                f64::from(v[2]) + c.z,
                f64::from(v[3]),
                f64::from(v[4]),
                f64::from(v[5]),
            ]);
        }
        for t in tire.indices.chunks_exact(3) {
            faces.push([
                base + t[0] as usize,
                base + t[1] as usize,
                base + t[2] as usize,
            ]);
        }
    }
    let mut ply = format!(
        "ply\nformat ascii 1.0\ncomment docksim gear: four tires, gear frame O2, mm\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        verts.len(),
        faces.len()
    );
    for v in &verts {
        ply.push_str(&format!(
            "{:.4} {:.4} {:.4} {:.5} {:.5} {:.5}\n",
            v[0], v[1], v[2], v[3], v[4], v[5]
        ));
    }
    for f in &faces {
        ply.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
    }
    let path = out.join("models").join("obj_000001.ply");
    write_atomic(&path, ply.as_bytes()).map_err(|e| write_err(&path, e))?;
    let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
    for v in &verts {
        let p = DVec3::new(v[0], v[1], v[2]);
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let mut diameter = 0.0f64;
    for a in &verts {
        for b in verts.iter().step_by(7) {
            diameter = diameter
                .max((DVec3::new(a[0], a[1], a[2]) - DVec3::new(b[0], b[1], b[2])).length());
        }
    }
    let size = hi - lo;
    let info = json!({ GEAR_OBJ_ID.to_string(): {
        "diameter": diameter,
        "min_x": lo.x, "min_y": lo.y, "min_z": lo.z,
        "size_x": size.x, "size_y": size.y, "size_z": size.z,
    }});
    write_json(&out.join("models").join("models_info.json"), &info)
}

fn dataset_readme(scene: &Scene, opts: &DatasetOptions) -> String {
    format!(
        r#"# docksim synthetic dataset

Scene `{name}`, {frames} frames, master seed {seed}; regenerate with
`docksim dataset SCENE --frames {frames} --seed {seed} --out DIR` (same seed, same files).
Frame k draws its randomness from ChaCha8(seed) stream k.

## What a frame shows
The testbed rendered by wgpu through the navigation camera (scene `camera`): the gear's
four tires on the target platform, both Stewart platforms, the gripper. The target is placed
at a pose drawn uniformly within ± the scene's motion excursion on each axis about its rest
pose; in a fraction {occ} of the frames the chaser stands raised and level (the path the
chase plan avoids) and may hide tires. Lighting randomized: {light}; extra pixel noise
randomized: {noise}. Camera effects of the scene's `noise` section apply.

## Frames and units
- O1, the navigation frame: X1 forward, Z1 down, origin at the camera's centre; mm.
- Camera frame (OpenCV): x right, y down, z along the optical axis; the camera is at O1,
  pitched up by the elevation λ = {lambda}°.
- Model frame = the gear frame O2: origin at the circumcentre of the keypoint triangle A, B, C;
  x2 from A toward the rear axle's middle, y2 toward tire B, z2 = x2 × y2; mm.
- `cam_R_m2c` (row-major) and `cam_t_m2c` (mm) map a model point to the camera frame:
  p_cam = R · p_model + t. `cam_K` is row-major in OpenCV's pixel convention (integer
  coordinates at pixel centres: the principal point is ours less 0.5 px).
- COCO keypoints are continuous pixel coordinates with the image's top-left corner at (0, 0)
  (a pixel's centre at +0.5), as projected with the scene's lens (distortion included).
  Order: {kps}. A is the midpoint of the front tires' centres, B and C the rear tires'
  centres. Visibility: 2 seen (the tire, both front tires for A, covers the point's pixel),
  1 in the image but hidden, 0 outside the image (then x = y = 0).
- `scene_gt_info.json`: `px_count_all` counts the tires' pixels with nothing else drawn,
  `px_count_visib` those seen in the frame, `visib_fract` their ratio; boxes are
  `[x, y, w, h]` of those pixels (clipped to the image; `[-1, -1, -1, -1]` when none);
  per-tire counts are in `tires_px_count_*` (order front right, front left, B, C).
- `models/obj_000001.ply`: the four tires as cylinders in the model frame, mm.

Every file is written to a temporary name and renamed. `labels.jsonl` gets one line per
frame, in one write, once its PNG is in place: an interrupted dataset lists there exactly
its complete frames (`frame`, and that frame's `scene_camera`, `scene_gt`,
`scene_gt_info`, `coco_image` and `coco_annotation` entries); running the same command
again resumes it, and the BOP and COCO files are written when every frame is complete.
`dataset.json` names the dataset (scene, seed, frames, options).
"#,
        name = scene.name,
        frames = opts.frames,
        seed = opts.seed,
        occ = opts.occluded_fraction,
        light = opts.randomize_lighting,
        noise = opts.randomize_noise,
        lambda = scene.camera.elevation_deg,
        kps = KEYPOINT_NAMES.join(", "),
    )
}
