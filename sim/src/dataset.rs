//! Synthetic camera datasets with labels (`docksim dataset`): frames of the testbed placed
//! at random poses, in BOP's scenewise layout plus a COCO keypoints file.
//!
//! Layout of `DIR` (the conventions are restated in `DIR/README.md`, written with it):
//!
//! ```text
//! DIR/README.md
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
//! written to a temporary name and renamed, so a run that stops halfway leaves only whole
//! frames, and the label files list exactly the frames that were written.

use std::collections::BTreeMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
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
    /// Frames written.
    pub frames: u32,
    /// Wall time, s.
    pub wall_s: f64,
    /// Frames per second, PNG writes included.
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

/// Generates the dataset; see the module doc.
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
    write_models(scene, &opts.out)?;
    let readme = opts.out.join("README.md");
    write_atomic(&readme, dataset_readme(scene, opts).as_bytes())
        .map_err(|e| write_err(&readme, e))?;

    let mut source = FrameSource::new(scene, ViewKind::Camera)?;
    let adapter = source.renderer().adapter_info().name.clone();
    let view = View::camera(&scene.camera);
    let base_effects = scene.noise;
    let started = Instant::now();
    let bar = progress_bar(opts);
    let mut labels: BTreeMap<u32, FrameLabels> = BTreeMap::new();
    let mut frame_ms = Vec::new();
    // PNG encoding and writing run on two threads beside the renderer.
    let (tx, rx) = mpsc::sync_channel::<(u32, RgbaImage)>(4);
    let rx = Arc::new(Mutex::new(rx));
    let (done_tx, done_rx) = mpsc::channel::<(u32, Result<(), DatasetError>)>();
    let result: Result<(), DatasetError> = std::thread::scope(|s| {
        for _ in 0..2 {
            let rx = Arc::clone(&rx);
            let done_tx = done_tx.clone();
            let rgb_dir = rgb_dir.clone();
            s.spawn(move || {
                loop {
                    let job = match rx.lock() {
                        Ok(guard) => guard.recv(),
                        Err(_) => return,
                    };
                    let Ok((k, img)) = job else {
                        return;
                    };
                    let path = rgb_dir.join(format!("{k:06}.png"));
                    let _ = done_tx.send((k, write_png_atomic(&path, &img)));
                }
            });
        }
        drop(done_tx);
        let mut render_all = || -> Result<(), DatasetError> {
            for k in 0..opts.frames {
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
                labels.insert(k, l);
                frame_ms.push(t0.elapsed().as_secs_f64() * 1e3);
                if tx.send((k, img)).is_err() {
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
    // Writers are joined: collect which frames are on disk.
    let mut written = Vec::new();
    let mut write_error = None;
    for (k, r) in done_rx.try_iter() {
        match r {
            Ok(()) => written.push(k),
            Err(e) => write_error = write_error.or(Some(e)),
        }
    }
    written.sort_unstable();
    labels.retain(|k, _| written.binary_search(k).is_ok());
    write_labels(scene, &opts.out, &scene_dir, &labels)?;
    bar.finish_and_clear();
    result?;
    if let Some(e) = write_error {
        return Err(e);
    }
    let wall_s = started.elapsed().as_secs_f64();
    frame_ms.sort_by(f64::total_cmp);
    Ok(DatasetSummary {
        frames: opts.frames,
        wall_s,
        frames_per_s: f64::from(opts.frames) / wall_s,
        median_frame_ms: frame_ms[frame_ms.len() / 2],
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

fn write_labels(
    scene: &Scene,
    out: &Path,
    scene_dir: &Path,
    labels: &BTreeMap<u32, FrameLabels>,
) -> Result<(), DatasetError> {
    let cam = &scene.camera;
    let mut scene_camera = serde_json::Map::new();
    let mut scene_gt = serde_json::Map::new();
    let mut gt_info = serde_json::Map::new();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for (&k, l) in labels {
        let key = k.to_string();
        scene_camera.insert(
            key.clone(),
            json!({ "cam_K": cam_k_opencv(cam), "depth_scale": 1.0 }),
        );
        scene_gt.insert(
            key.clone(),
            json!([{ "obj_id": GEAR_OBJ_ID, "cam_R_m2c": l.cam_r_m2c, "cam_t_m2c": l.cam_t_m2c }]),
        );
        let all: u64 = l.px_all.iter().sum();
        let visib: u64 = l.px_visib.iter().sum();
        gt_info.insert(
            key,
            json!([{
                "bbox_obj": l.bbox_obj,
                "bbox_visib": l.bbox_visib,
                "px_count_all": all,
                "px_count_valid": all,
                "px_count_visib": visib,
                "visib_fract": if all > 0 { visib as f64 / all as f64 } else { 0.0 },
                "tires_px_count_all": l.px_all,
                "tires_px_count_visib": l.px_visib,
                "chaser_raised": l.occluder,
            }]),
        );
        images.push(json!({
            "id": k,
            "file_name": format!("000000/rgb/{k:06}.png"),
            "width": cam.width_px,
            "height": cam.height_px,
        }));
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
        annotations.push(json!({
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
        }));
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

Every file is written to a temporary name and renamed; the label files list exactly the
frames on disk.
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
