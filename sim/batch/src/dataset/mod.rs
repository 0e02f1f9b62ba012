//! Synthetic camera datasets with labels (`docksim dataset`): frames of the testbed placed
//! at random poses, in BOP's scenewise layout plus a COCO keypoints file.
//!
//! Layout of `DIR` (the conventions are restated in `DIR/README.md`, written with it):
//!
//! ```text
//! DIR/README.md
//! DIR/dataset.json                 the manifest: scene (name, hash), seed, frames, options, split
//! DIR/dataset_info.json            the manifest plus the crate's version and conventions
//! DIR/camera.json                  BOP's dataset camera (fx, fy, cx, cy, size, depth_scale, cam_dist)
//! DIR/labels.jsonl                 one line per complete frame: its BOP and COCO entries
//! DIR/coco_keypoints.json          COCO keypoints + RLE segmentation of the whole dataset
//! DIR/models/obj_000001.ply        the gear's four tires, closed, gear frame O2, mm
//! DIR/models/models_info.json      diameter, extent, symmetries_discrete
//! DIR/SPLIT/000000/rgb/000000.png ...          the frames (PNG, RGB 8 bit)
//! DIR/SPLIT/000000/depth/000000.png ...        depth (PNG 16 bit, × depth_scale = mm)
//! DIR/SPLIT/000000/mask/000000_000000.png ...  the gear's silhouette, unoccluded (0/255)
//! DIR/SPLIT/000000/mask_visib/000000_000000.png  its visible part (0/255)
//! DIR/SPLIT/000000/scene_camera.json     cam_K, depth_scale, cam_dist, docksim_render
//! DIR/SPLIT/000000/scene_gt.json         cam_R_m2c (row-major), cam_t_m2c (mm): gear → camera
//! DIR/SPLIT/000000/scene_gt_info.json    BOP calc_gt_info's boxes, counts and visib_fract
//! DIR/SPLIT/000000/scene_gt_coco.json    the COCO file with paths relative to the scene
//! ```
//!
//! SPLIT is `--split` (default `train_pbr`).
//!
//! Frame k's randomness comes from ChaCha8 seeded with the master seed, stream k: the same
//! seed gives identical files, and any frame can be regenerated alone. Every file is
//! written to a temporary name and renamed (a failed write removes its temporary file).
//!
//! **Interrupted and resumed.** A frame's line is appended to `labels.jsonl`, in one
//! write, once its four PNGs (rgb, depth, mask, mask_visib) are in place: an interrupted dataset's `labels.jsonl` lists exactly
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

use crate::frames::{FrameSource, ViewKind};
use crate::render::raycast::{Solid, nearest};
use crate::render::testbed::tire_id_of;
use crate::render::{
    CameraEffects, Pattern, PatternKind, Prop, PropShape, RenderError, TestbedStyle, View,
};
use crate::scene::Scene;
use crate::world::mount::chaser_home_o3;
use crate::world::testbed::TestbedError;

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
    /// Where progress goes (nowhere by default).
    pub progress: crate::output::ProgressSink,
    /// BOP split folder the scene goes in (`DIR/SPLIT/000000/`); [`DEFAULT_SPLIT`].
    pub split: String,
    /// Domain randomization beyond light and noise (materials, backdrop, distractors).
    pub domain: DomainRandomization,
}

/// Domain randomization of a dataset's look, in the spirit of BlenderProc and Kubric:
/// each part off by default, every draw seeded per frame and written in the frame's
/// `docksim_render` metadata.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct DomainRandomization {
    /// Tire rubber (albedo 0.04-0.20) and metal, paint and belly albedos and tints.
    pub materials: bool,
    /// A textured backdrop (checker, stripes or noise; two colours; feature size
    /// 20-400 mm) on the ceiling behind the gear, and on the overview's floor.
    pub backdrop: bool,
    /// Up to this many distractor objects (boxes and cylinders of 15-120 mm, any colour,
    /// plain or textured) per frame, anywhere in the camera's view, in front of or
    /// behind the gear (never inside a tire): occluders in the labels and depth.
    pub distractors: u32,
}

/// Most distractors a frame may have (`--distractors`).
pub const MAX_DISTRACTORS: u32 = 32;

/// The split a dataset goes in unless `--split` names another: BOP's name for
/// physically-based synthetic training images.
pub const DEFAULT_SPLIT: &str = "train_pbr";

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
    /// Median time to place and render one frame (colour with its camera effects, two
    /// label passes, the solids) on the render thread, ms.
    pub median_frame_ms: f64,
    /// The adapter.
    pub adapter: String,
    /// Where the time went, summed over the frames made.
    pub stages: StageTimes,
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

pub use crate::output::write_atomic;

/// Encodes `img` as an RGB PNG (fast compression), its alpha dropped in one pass.
pub fn encode_png(img: &RgbaImage) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let rgb: Vec<u8> = img
        .as_raw()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let mut out = Vec::with_capacity(rgb.len() / 2);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub).write_image(
        &rgb,
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

/// Encodes a grey image (8 or 16 bit, native-endian samples) as PNG (fast compression).
fn encode_grey_png(
    bytes: &[u8],
    w: u32,
    h: u32,
    colour: image::ExtendedColorType,
) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub)
        .write_image(bytes, w, h, colour)?;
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
    /// Tire pixels in the image with nothing in front (label pass without the other
    /// bodies), per tire.
    pub px_all: [u64; 4],
    /// Tire pixels of BOP's enlarged canvas (3W × 3H, the image in its middle) outside the
    /// image: the silhouette's truncated part.
    pub px_outside: u64,
    /// Tire pixels seen in the frame, per tire.
    pub px_visib: [u64; 4],
    /// BOP `bbox_obj`: (x, y, w, h) of the whole silhouette on the enlarged canvas, not
    /// clipped, w = x_max − x_min (BOP's `calc_2d_bbox`); `[-1; 4]` when nothing is seen.
    pub bbox_obj: [i64; 4],
    /// BOP `bbox_visib`, the visible pixels' box in the same convention, or `[-1; 4]`.
    pub bbox_visib: [i64; 4],
    /// COCO `bbox`: the visible pixels' box with COCO's width (x_max − x_min + 1: the
    /// pixels' extent), or `[-1; 4]` when nothing is seen.
    pub coco_bbox: [i64; 4],
    /// Whether the chaser was raised to occlude.
    pub occluder: bool,
}

/// Pixel extent (x0, y0, x1, y1), inclusive.
type Extent = Option<(i64, i64, i64, i64)>;

fn extend(e: Extent, x: i64, y: i64) -> Extent {
    Some(match e {
        None => (x, y, x, y),
        Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
    })
}

fn union(a: Extent, b: Extent) -> Extent {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.min(b.1), a.2.max(b.2), a.3.max(b.3))),
        (a, None) => a,
        (None, b) => b,
    }
}

/// BOP's box (w = max − min) of an extent, or `[-1; 4]`.
fn bop_box(e: Extent) -> [i64; 4] {
    e.map_or([-1; 4], |(x0, y0, x1, y1)| [x0, y0, x1 - x0, y1 - y0])
}

/// A label pass as per-pixel tire ids (row-major; `None`: no tire, or an anti-aliased
/// edge pixel).
pub fn tire_ids(img: &RgbaImage) -> Vec<Option<u8>> {
    // `tire_id_of` of each red level with green and blue 0, looked up.
    let by_red: [Option<u8>; 256] =
        std::array::from_fn(|r| tire_id_of(&image::Rgba([r as u8, 0, 0, 255])).map(|k| k as u8));
    img.as_raw()
        .chunks_exact(4)
        .map(|p| {
            if p[1] | p[2] == 0 {
                by_red[usize::from(p[0])]
            } else {
                None
            }
        })
        .collect()
}

/// Counts and extent of tire pixels in a label pass's ids.
fn count_tires(ids: &[Option<u8>], w: u32) -> ([u64; 4], Extent) {
    let mut n = [0u64; 4];
    let mut e = None;
    for (i, id) in ids.iter().enumerate() {
        if let Some(k) = id {
            n[usize::from(*k)] += 1;
            e = extend(e, (i % w as usize) as i64, (i / w as usize) as i64);
        }
    }
    (n, e)
}

/// The ray (camera frame, z = 1) through the point (u, v) of the image (continuous pixel
/// coordinates) under `camera`'s lens model, if its undistortion converges.
fn pixel_ray(camera: &Camera, u: f64, v: f64) -> Option<DVec3> {
    let pd = DVec2::new(
        (u - camera.cx_px) / camera.fx_px,
        (v - camera.cy_px) / camera.fy_px,
    );
    let pu = camera.distortion.undistort(pd)?;
    pu.is_finite().then(|| DVec3::new(pu.x, pu.y, 1.0))
}

/// The tires' silhouette on BOP's enlarged canvas outside the image: its pixel count and
/// extent. Searched only when the box of the projected tire rims (and the in-image
/// silhouette `inside`) reaches the image's border, over that box; a canvas pixel counts
/// when the ray through its centre (the lens model extrapolated) meets a tire.
fn outside_silhouette(camera: &Camera, solids: &[Solid], inside: Extent) -> (u64, Extent) {
    let (w, h) = (i64::from(camera.width_px), i64::from(camera.height_px));
    let tires: Vec<Solid> = solids
        .iter()
        .filter(|s| s.tire.is_some())
        .copied()
        .collect();
    let mut region = inside;
    for s in &tires {
        for i in 0..64 {
            let (sn, cs) = (std::f64::consts::TAU * f64::from(i) / 64.0).sin_cos();
            for y in [-0.5, 0.5] {
                let p = s.model.transform_point3(DVec3::new(cs, y, sn));
                if let Ok(px) = camera.project_cam(p)
                    && px.is_finite()
                {
                    region = extend(region, px.x.floor() as i64, px.y.floor() as i64);
                }
            }
        }
    }
    let Some((rx0, ry0, rx1, ry1)) = region else {
        return (0, None);
    };
    if rx0 > 1 && ry0 > 1 && rx1 < w - 2 && ry1 < h - 2 {
        return (0, None);
    }
    let (rx0, ry0) = ((rx0 - 2).max(-w), (ry0 - 2).max(-h));
    let (rx1, ry1) = ((rx1 + 2).min(2 * w - 1), (ry1 + 2).min(2 * h - 1));
    let mut n = 0;
    let mut e = None;
    for y in ry0..=ry1 {
        for x in rx0..=rx1 {
            if (0..w).contains(&x) && (0..h).contains(&y) {
                continue;
            }
            let Some(dir) = pixel_ray(camera, x as f64 + 0.5, y as f64 + 0.5) else {
                continue;
            };
            if nearest(&tires, dir).is_some() {
                n += 1;
                e = extend(e, x, y);
            }
        }
    }
    (n, e)
}

/// The frame's labels from the testbed's true gear pose, the two label passes' tire ids
/// and the pass's solids (for the silhouette outside the image).
#[allow(clippy::too_many_arguments)]
pub fn label_frame(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
    visible_ids: &[Option<u8>],
    unoccluded_ids: &[Option<u8>],
    solids: &[Solid],
    occluder: bool,
) -> FrameLabels {
    let n2c = camera.nav_to_cam();
    let r = n2c * pose.gear_to_nav();
    let t = n2c * pose.position_mm;
    let (w, h) = (camera.width_px, camera.height_px);
    let (px_visib, visib_extent) = count_tires(visible_ids, w);
    let (px_all, all_extent) = count_tires(unoccluded_ids, w);
    let (px_outside, outside_extent) = outside_silhouette(camera, solids, all_extent);
    let seen_any = px_visib.iter().sum::<u64>() > 0;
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
        inside(c) && visible_ids[c.y as usize * w as usize + c.x as usize] == Some(k as u8)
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
    let (bbox_obj, bbox_visib) = if seen_any {
        (
            bop_box(union(all_extent, outside_extent)),
            bop_box(visib_extent),
        )
    } else {
        ([-1; 4], [-1; 4])
    };
    let coco_bbox = visib_extent.map_or([-1; 4], |(x0, y0, x1, y1)| {
        [x0, y0, x1 - x0 + 1, y1 - y0 + 1]
    });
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
        px_outside,
        px_visib,
        bbox_obj,
        bbox_visib,
        coco_bbox,
        occluder,
    }
}

/// BOP depth images' scale: a depth PNG value times this is mm (0.1 mm steps, 6.5 m
/// range).
pub const DEPTH_SCALE: f64 = 0.1;

/// The frame's depth image (row-major, PNG value × [`DEPTH_SCALE`] = z in mm): at every
/// pixel of the gear's unoccluded silhouette (`unoccluded_ids`), the depth of the nearest
/// surface the ray through the pixel's centre meets (the tire where it is seen, the
/// occluding body where one hides it), computed exactly from the label pass's solids;
/// 0 elsewhere (and where a depth exceeds the 16-bit range).
pub fn depth_image(
    camera: &Camera,
    solids: &[Solid],
    visible_ids: &[Option<u8>],
    unoccluded_ids: &[Option<u8>],
) -> Vec<u16> {
    let w = camera.width_px as usize;
    let tires: Vec<Solid> = solids
        .iter()
        .filter(|s| s.tire.is_some())
        .copied()
        .collect();
    let mut out = vec![0u16; unoccluded_ids.len()];
    for (i, (all, vis)) in unoccluded_ids.iter().zip(visible_ids).enumerate() {
        if all.is_none() {
            continue;
        }
        let list = if vis.is_some() { &tires } else { solids };
        let (x, y) = ((i % w) as f64, (i / w) as f64);
        // The ray through the pixel's centre. The (distorted) label pixel shows the ideal
        // pinhole pixel that contains that ray's point, which MSAA counted covered when
        // all its samples are: where the ray itself just misses (an edge through the
        // pixel's corner), the ray through that ideal pixel's centre, inside the convex
        // tire all its samples lie in.
        let Some(ray) = pixel_ray(camera, x + 0.5, y + 0.5) else {
            continue;
        };
        let z = nearest(list, ray)
            .or_else(|| {
                let (u, v) = (
                    (camera.fx_px * ray.x + camera.cx_px).floor() + 0.5,
                    (camera.fy_px * ray.y + camera.cy_px).floor() + 0.5,
                );
                let pinhole = DVec3::new(
                    (u - camera.cx_px) / camera.fx_px,
                    (v - camera.cy_px) / camera.fy_px,
                    1.0,
                );
                nearest(list, pinhole)
            })
            .map(|(z, _)| z);
        if let Some(z) = z {
            let q = (z / DEPTH_SCALE).round();
            if q >= 1.0 && q <= f64::from(u16::MAX) {
                out[i] = q as u16;
            }
        }
    }
    out
}

/// pycocotools' uncompressed RLE of a mask (row-major `w × h`): run lengths in
/// column-major (Fortran) order, starting with a run of zeros (0 when the first pixel is
/// set); `{"counts": [...], "size": [h, w]}`.
pub fn coco_rle(mask: impl Fn(usize) -> bool, w: u32, h: u32) -> Value {
    let (w, h) = (w as usize, h as usize);
    // The mask's box: the columns and rows outside it are zeros, counted without being
    // read (a frame's mask is a few per cent of it).
    let mut rows = None::<(usize, usize)>;
    let mut cols = None::<(usize, usize)>;
    for y in 0..h {
        let row = y * w;
        if let Some(x0) = (0..w).find(|&x| mask(row + x)) {
            let x1 = (x0..w).rev().find(|&x| mask(row + x)).unwrap_or(x0);
            rows = Some(rows.map_or((y, y), |(a, _)| (a, y)));
            cols = Some(cols.map_or((x0, x1), |(a, b)| (a.min(x0), b.max(x1))));
        }
    }
    let (Some((y0, y1)), Some((x0, x1))) = (rows, cols) else {
        return json!({ "counts": [w * h], "size": [h, w] });
    };
    let mut rle = Rle::default();
    // The zeros before the box's first column and above its top row; the box column by
    // column, with the zeros below it and above it in the next column; the zeros after.
    rle.add(false, x0 * h + y0);
    for x in x0..=x1 {
        for y in y0..=y1 {
            rle.add(mask(y * w + x), 1);
        }
        if x < x1 {
            rle.add(false, h - 1 - y1 + y0);
        }
    }
    rle.add(false, (h - 1 - y1) + (w - 1 - x1) * h);
    rle.counts.push(rle.run);
    json!({ "counts": rle.counts, "size": [h, w] })
}

/// Run lengths being built, starting with a run of zeros.
#[derive(Default)]
struct Rle {
    counts: Vec<u64>,
    current: bool,
    run: u64,
}

impl Rle {
    /// `n` more pixels of value `m`.
    fn add(&mut self, m: bool, n: usize) {
        if n == 0 {
            return;
        }
        if m != self.current {
            self.counts.push(self.run);
            self.run = 0;
            self.current = m;
        }
        self.run += n as u64;
    }
}

/// [`coco_rle`] as it reads every pixel (the reference the tests compare it with).
#[cfg(test)]
fn coco_rle_every_pixel(mask: impl Fn(usize) -> bool, w: u32, h: u32) -> Value {
    let (w, h) = (w as usize, h as usize);
    let mut counts: Vec<u64> = Vec::new();
    let mut current = false;
    let mut run = 0u64;
    for x in 0..w {
        for y in 0..h {
            let m = mask(y * w + x);
            if m != current {
                counts.push(run);
                run = 0;
                current = m;
            }
            run += 1;
        }
    }
    counts.push(run);
    json!({ "counts": counts, "size": [h, w] })
}

/// The random poses and looks of frame `k`.
#[derive(Debug, Clone, PartialEq)]
struct FrameDraw {
    gear: GearPose,
    chaser_o3: Option<DVec3>,
    style: TestbedStyle,
    pixel_sigma: f64,
    noise_seed: u64,
    props: Vec<Prop>,
}

fn pattern_json(p: &Pattern) -> Value {
    let kind = match p.kind {
        PatternKind::None => return Value::Null,
        PatternKind::Checker => "checker",
        PatternKind::Stripes => "stripes",
        PatternKind::Noise => "noise",
    };
    json!({ "kind": kind, "scale_mm": p.scale_mm, "colour2": p.colour2 })
}

impl FrameDraw {
    /// What was drawn for the frame's look (`scene_camera.json`'s `docksim_render`).
    fn meta(&self, base: &CameraEffects) -> Value {
        json!({
            "light_dir_nav": self.style.light_dir_nav.to_array(),
            "ambient": self.style.ambient,
            "diffuse": self.style.diffuse,
            "pixel_sigma": base.pixel_sigma + self.pixel_sigma,
            "pixel_sigma_drawn": self.pixel_sigma,
            "noise_seed": self.noise_seed,
            "chaser_raised": self.chaser_o3.is_some(),
            "light_colour": self.style.light_colour,
            "materials": {
                "tire": self.style.tire,
                "platform": self.style.platform,
                "rod": self.style.rod,
                "gripper": self.style.gripper,
                "belly": self.style.belly,
                "strut": self.style.strut,
                "chrome": self.style.chrome,
                "axle": self.style.axle,
                "ceiling": self.style.ceiling,
            },
            "backdrop": pattern_json(&self.style.backdrop),
            "distractors": self.props.iter().map(|p| json!({
                "shape": match p.shape { PropShape::Cube => "box", PropShape::Cylinder => "cylinder" },
                "centre_nav_mm": p.centre_nav_mm.to_array(),
                "rotation_nav": p.rot_nav.to_cols_array_2d(),
                "size_mm": p.size_mm.to_array(),
                "colour": p.colour,
                "pattern": pattern_json(&p.pattern),
            })).collect::<Vec<_>>(),
        })
    }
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
    // Everything below is drawn after the draws above, so a frame's pose, chaser, light
    // direction and noise do not depend on which of these are on.
    if opts.randomize_lighting {
        // A colour temperature's tint, warm (t > 0) to cool.
        let t: f32 = rng.random_range(-1.0..1.0);
        style.light_colour = [1.0 + 0.15 * t, 1.0 - 0.03 * t.abs(), 1.0 - 0.15 * t];
    }
    let domain = &opts.domain;
    if domain.materials {
        let rubber: f32 = rng.random_range(0.04..0.20);
        style.tire = std::array::from_fn(|_| rubber * rng.random_range(0.97..1.03f32));
        for slot in [
            &mut style.platform,
            &mut style.rod,
            &mut style.gripper,
            &mut style.strut,
            &mut style.chrome,
            &mut style.axle,
        ] {
            let base = rng.random_range(0.45..0.95f32);
            *slot = tinted(&mut rng, base);
        }
        let belly = rng.random_range(0.35..0.95f32);
        style.belly = tinted(&mut rng, belly);
        style.ceiling = rng.random_range(0.6..1.0);
    }
    if domain.backdrop {
        for slot in [&mut style.backdrop, &mut style.floor_pattern] {
            *slot = random_pattern(&mut rng, 20.0, 400.0, 0.2);
        }
    }
    let count = if domain.distractors > 0 {
        rng.random_range(0..=domain.distractors)
    } else {
        0
    };
    let props = (0..count)
        .filter_map(|_| distractor(&mut rng, scene, &gear))
        .collect();
    FrameDraw {
        gear,
        chaser_o3,
        style,
        pixel_sigma,
        noise_seed,
        props,
    }
}

fn rng_unit(rng: &mut ChaCha8Rng) -> f32 {
    rng.random_range(0.0..1.0)
}

/// An albedo `base` with each channel tinted by ±7 %.
fn tinted(rng: &mut ChaCha8Rng, base: f32) -> [f32; 3] {
    std::array::from_fn(|_| (base * rng.random_range(0.93..1.07f32)).clamp(0.0, 1.0))
}

/// A random texture: kind, feature size log-uniform in `[lo_mm, hi_mm]`, a second colour
/// with channels in `[min_level, 1]`.
fn random_pattern(rng: &mut ChaCha8Rng, lo_mm: f32, hi_mm: f32, min_level: f32) -> Pattern {
    let kind = match rng.random_range(0..3u8) {
        0 => PatternKind::Checker,
        1 => PatternKind::Stripes,
        _ => PatternKind::Noise,
    };
    let scale_mm = lo_mm * (hi_mm / lo_mm).powf(rng_unit(rng));
    let colour2 = std::array::from_fn(|_| rng.random_range(min_level..=1.0));
    Pattern {
        kind,
        scale_mm,
        colour2,
    }
}

/// Tries at most this many placements for one distractor before giving it up.
const DISTRACTOR_TRIES: usize = 16;

/// One distractor in the camera's view (its centre on a ray through the image, 150 mm
/// from the camera to 1.5× the gear's distance), not overlapping a tire's bounding
/// sphere nor the camera; `None` when no placement was found.
fn distractor(rng: &mut ChaCha8Rng, scene: &Scene, gear: &GearPose) -> Option<Prop> {
    let cam = &scene.camera;
    let g = &scene.gear;
    let tire_bound = g.tire_radius_mm.hypot(g.tire_width_mm / 2.0);
    let tires: Vec<DVec3> = g
        .tire_centres()
        .iter()
        .map(|c| gear.position_mm + gear.gear_to_nav() * *c)
        .collect();
    let far = 1.5 * gear.position_mm.length().max(300.0);
    let shape = if rng.random_range(0..2u8) == 0 {
        PropShape::Cube
    } else {
        PropShape::Cylinder
    };
    let size_mm = DVec3::new(
        rng.random_range(15.0..120.0),
        rng.random_range(15.0..120.0),
        rng.random_range(15.0..120.0),
    );
    let size_mm = match shape {
        PropShape::Cube => size_mm,
        PropShape::Cylinder => DVec3::new(size_mm.x, size_mm.y, size_mm.x),
    };
    let bound = size_mm.length() / 2.0;
    // A uniformly random rotation (Shoemake's method).
    let (u1, u2, u3): (f64, f64, f64) = (
        rng.random_range(0.0..1.0),
        rng.random_range(0.0..1.0),
        rng.random_range(0.0..1.0),
    );
    let tau = std::f64::consts::TAU;
    let q = glam::DQuat::from_xyzw(
        (1.0 - u1).sqrt() * (tau * u2).sin(),
        (1.0 - u1).sqrt() * (tau * u2).cos(),
        u1.sqrt() * (tau * u3).sin(),
        u1.sqrt() * (tau * u3).cos(),
    )
    .normalize();
    let colour: [f32; 3] = std::array::from_fn(|_| rng.random_range(0.03..=1.0));
    let pattern = if rng.random_range(0..2u8) == 0 {
        Pattern::default()
    } else {
        random_pattern(rng, 5.0, 60.0, 0.03)
    };
    for _ in 0..DISTRACTOR_TRIES {
        let u = rng.random_range(0.0..f64::from(cam.width_px));
        let v = rng.random_range(0.0..f64::from(cam.height_px));
        let d = rng.random_range(150.0..far);
        let ray = DVec3::new(
            (u - cam.cx_px) / cam.fx_px,
            (v - cam.cy_px) / cam.fy_px,
            1.0,
        );
        let centre = cam.cam_to_nav() * (ray.normalize() * d);
        let clear_of_tires = tires
            .iter()
            .all(|t| (*t - centre).length() > tire_bound + bound + 2.0);
        if clear_of_tires && centre.length() > bound + 20.0 {
            return Some(Prop {
                shape,
                rot_nav: DMat3::from_quat(q),
                centre_nav_mm: centre,
                size_mm,
                colour,
                pattern,
            });
        }
    }
    None
}

/// Frame `k`'s two label passes (visible, unoccluded) as `generate` renders them, for
/// checking a dataset's masks.
pub fn frame_label_passes(
    scene: &Scene,
    opts: &DatasetOptions,
    k: u32,
) -> Result<(RgbaImage, RgbaImage), DatasetError> {
    let mut source = FrameSource::new(scene, ViewKind::Camera)?;
    let view = View::camera(&scene.camera);
    let d = draw_frame(scene, opts, k);
    source.set_props(d.props.clone());
    let tb = scene.testbed_posed(Some(&d.gear), d.chaser_o3.map(|o| (o, DMat3::IDENTITY)))?;
    Ok((
        source.label_pass(&tb, &view, true)?,
        source.label_pass(&tb, &view, false)?,
    ))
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
    /// `--split`.
    pub split: String,
    /// [`RENDER_VERSION`] of the docksim that made it (1 when the manifest has none:
    /// datasets from before the gear's struts and belly).
    #[serde(default = "first_render_version")]
    pub render_version: u32,
    /// `--randomize-materials`, `--randomize-backdrop`, `--distractors`.
    #[serde(default)]
    pub domain: DomainRandomization,
}

/// What the frames look like, bumped whenever the same scene, seed and options would
/// render different pixels or labels (so a dataset never resumes into frames of another
/// look): 2 added the gear's struts, axles and belly, the camera bracket, and the light's
/// colour under `--randomize-lighting`.
pub const RENDER_VERSION: u32 = 2;

fn first_render_version() -> u32 {
    1
}

/// The manifest's file name.
pub const MANIFEST: &str = "dataset.json";

/// The per-frame label lines, `DIR/labels.jsonl`: one JSON object per complete frame,
/// appended in one write once the frame's PNG is in place.
pub const LABEL_LINES: &str = "labels.jsonl";

/// Longest label line read back, bytes (a line is 2-40 KB, most of it the RLE mask).
const MAX_LABEL_LINE_BYTES: u64 = 1 << 20;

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
    if old != *m && old.split != m.split {
        return Err(format!(
            "holds another dataset (split {}); this one is split {}: use another --out",
            crate::scene::printable(&old.split),
            crate::scene::printable(&m.split)
        ));
    }
    if old != *m && old.render_version != m.render_version {
        return Err(format!(
            "holds a dataset rendered by another docksim (render version {}; this one renders \
             version {}, see `RENDER_VERSION`): its frames would not match; use another --out",
            old.render_version, m.render_version
        ));
    }
    if old != *m && old.domain != m.domain {
        return Err(format!(
            "holds another dataset (domain randomization {:?}); this one is {:?}: use another --out",
            old.domain, m.domain
        ));
    }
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
    scene_dir: &Path,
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
        if frame_paths(scene_dir, k).iter().all(|p| p.is_file()) {
            out.entry(k).or_insert(v);
        }
    }
    Ok(out)
}

/// Frame `k`'s PNG, in `000000/rgb/`.
fn frame_file(k: u32) -> String {
    format!("{k:06}.png")
}

/// The image folders of a scene, in [`frame_paths`] order.
const IMAGE_DIRS: [&str; 4] = ["rgb", "depth", "mask", "mask_visib"];

/// Frame `k`'s files: rgb, depth, then the mask and visible mask of its one object
/// instance (gt id 0, BOP's `{im_id:06d}_{gt_id:06d}.png`).
fn frame_paths(scene_dir: &Path, k: u32) -> [PathBuf; 4] {
    [
        scene_dir.join("rgb").join(frame_file(k)),
        scene_dir.join("depth").join(frame_file(k)),
        scene_dir.join("mask").join(format!("{k:06}_000000.png")),
        scene_dir
            .join("mask_visib")
            .join(format!("{k:06}_000000.png")),
    ]
}

/// Checks a split name: a plain folder name.
fn check_split(split: &str) -> Result<(), DatasetError> {
    let ok = !split.is_empty()
        && split.len() <= 64
        && split
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        && split != "models";
    if ok {
        Ok(())
    } else {
        Err(DatasetError::Option(format!(
            "--split {}: must be 1-64 letters, digits, '_' or '-' (and not `models`)",
            crate::scene::printable(split)
        )))
    }
}

/// What the render thread hands a frame's worker: the rendered frame, its two label
/// passes and solids, and what was drawn. The worker labels, encodes and writes it.
struct RenderedFrame {
    k: u32,
    rgb: RgbaImage,
    visible_pass: RgbaImage,
    unoccluded_pass: RgbaImage,
    solids: Vec<Solid>,
    gear: GearPose,
    occluder: bool,
    render_meta: Value,
    /// Time to place and render it (colour and both label passes), s.
    render_s: f64,
}

/// Per-stage wall times of the frames made, s (summed over frames; the worker stages run
/// on two threads beside the render thread).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Placing the testbed and rendering (colour with its camera effects, two label
    /// passes, the solids), on the render thread.
    pub render_s: f64,
    /// Tire ids, labels, the silhouette outside the image, depth, the label line (RLE).
    pub label_s: f64,
    /// PNG encoding of rgb, depth, mask and mask_visib.
    pub encode_s: f64,
    /// Writing the files (temporary name, sync, rename) and the label line, on two I/O
    /// threads.
    pub write_s: f64,
}

impl StageTimes {
    fn add(&mut self, o: &StageTimes) {
        self.render_s += o.render_s;
        self.label_s += o.label_s;
        self.encode_s += o.encode_s;
        self.write_s += o.write_s;
    }
}

/// A frame's images as the files hold them.
struct FrameImages {
    rgb: RgbaImage,
    depth: Vec<u16>,
    unoccluded: Vec<Option<u8>>,
    visible: Vec<Option<u8>>,
}

impl FrameImages {
    /// The encoded files, in [`frame_paths`] order.
    fn encode(&self, w: u32, h: u32) -> Result<[Vec<u8>; 4], image::ImageError> {
        let depth: Vec<u8> = self.depth.iter().flat_map(|d| d.to_ne_bytes()).collect();
        let mask = |ids: &[Option<u8>]| -> Vec<u8> {
            ids.iter()
                .map(|id| if id.is_some() { 255 } else { 0 })
                .collect()
        };
        Ok([
            encode_png(&self.rgb)?,
            encode_grey_png(&depth, w, h, image::ExtendedColorType::L16)?,
            encode_grey_png(&mask(&self.unoccluded), w, h, image::ExtendedColorType::L8)?,
            encode_grey_png(&mask(&self.visible), w, h, image::ExtendedColorType::L8)?,
        ])
    }
}

/// A rendered frame's labels (as [`generate`] has always made them), its images and its
/// label line.
fn label_rendered(
    scene: &Scene,
    split: &str,
    f: RenderedFrame,
) -> Result<(FrameImages, String), serde_json::Error> {
    let visible = tire_ids(&f.visible_pass);
    let unoccluded = tire_ids(&f.unoccluded_pass);
    let l = label_frame(
        &scene.camera,
        &scene.gear,
        &f.gear,
        &visible,
        &unoccluded,
        &f.solids,
        f.occluder,
    );
    let depth = depth_image(&scene.camera, &f.solids, &visible, &unoccluded);
    let mut v = frame_labels_json(&scene.camera, split, f.k, &l, &visible);
    v["scene_camera"]["docksim_render"] = f.render_meta;
    let mut line = serde_json::to_string(&v)?;
    line.push('\n');
    Ok((
        FrameImages {
            rgb: f.rgb,
            depth,
            unoccluded,
            visible,
        },
        line,
    ))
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
    check_split(&opts.split)?;
    if opts.domain.distractors > MAX_DISTRACTORS {
        return Err(DatasetError::Option(format!(
            "--distractors {} is more than {MAX_DISTRACTORS}",
            opts.domain.distractors
        )));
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
        split: opts.split.clone(),
        render_version: RENDER_VERSION,
        domain: opts.domain,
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
    let scene_dir = opts.out.join(&opts.split).join("000000");
    let rgb_dir = scene_dir.join("rgb");
    let models_dir = opts.out.join("models");
    let mut dirs: Vec<PathBuf> = IMAGE_DIRS.iter().map(|d| scene_dir.join(d)).collect();
    dirs.push(models_dir);
    for d in &dirs {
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
    write_dataset_files(scene, opts, &manifest)?;
    let readme = opts.out.join("README.md");
    write_atomic(&readme, dataset_readme(scene, opts).as_bytes())
        .map_err(|e| write_err(&readme, e))?;
    let lpath = opts.out.join(LABEL_LINES);
    crate::output::check_file(&lpath).map_err(|why| write_err(&lpath, why))?;
    let done = read_label_lines(&lpath, &scene_dir, opts.frames)?;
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
    let bar = &opts.progress;
    bar.start("frames", u64::from(opts.frames));
    bar.advance(u64::from(resumed), "");
    let mut frame_ms = Vec::new();
    let mut rendered = 0u32;
    // The render thread places and renders; two workers beside it label and encode each
    // frame; two I/O threads write its files and then append its line. The first error
    // stops everything: no frame is rendered or written after it.
    let (tx, rx) = mpsc::sync_channel::<RenderedFrame>(2);
    let (cam_w, cam_h) = (scene.camera.width_px, scene.camera.height_px);
    let rx = Arc::new(Mutex::new(rx));
    let first_error: Mutex<Option<DatasetError>> = Mutex::new(None);
    let stopped = AtomicBool::new(false);
    let written = AtomicU32::new(0);
    let stages = Mutex::new(StageTimes::default());
    let fail = |e: DatasetError| {
        stopped.store(true, Ordering::SeqCst);
        if let Ok(mut w) = first_error.lock() {
            w.get_or_insert(e);
        }
    };
    // Encoded frames go to two I/O threads, which write them (a sync per file) and
    // append their lines, so that the workers wait on the disk only when both are busy.
    // Handed over, not queued: at most seven frames are in flight (two writing, two
    // labelled or encoded, two queued, one rendering) when a write fails.
    type Encoded = (u32, [Vec<u8>; 4], String, StageTimes);
    let (io_tx, io_rx) = mpsc::sync_channel::<Encoded>(0);
    let io_rx = Arc::new(Mutex::new(io_rx));
    let result: Result<(), DatasetError> = std::thread::scope(|s| {
        for _ in 0..2 {
            let io_rx = Arc::clone(&io_rx);
            let scene_dir = scene_dir.clone();
            let (lines_file, lpath, stopped, written, fail, stages) =
                (&lines_file, &lpath, &stopped, &written, &fail, &stages);
            s.spawn(move || {
                loop {
                    let job = match io_rx.lock() {
                        Ok(guard) => guard.recv(),
                        Err(_) => return,
                    };
                    let Ok((k, files, line, mut times)) = job else {
                        return;
                    };
                    if stopped.load(Ordering::SeqCst) {
                        continue;
                    }
                    let t0 = Instant::now();
                    let paths = frame_paths(&scene_dir, k);
                    let wrote = paths.iter().zip(&files).try_for_each(|(path, bytes)| {
                        write_atomic(path, bytes).map_err(|e| write_err(path, e))
                    });
                    if let Err(e) = wrote {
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
                    drop(f);
                    written.fetch_add(1, Ordering::Relaxed);
                    times.write_s = t0.elapsed().as_secs_f64();
                    if let Ok(mut st) = stages.lock() {
                        st.add(&times);
                    }
                }
            });
        }
        for _ in 0..2 {
            let rx = Arc::clone(&rx);
            let io_tx = io_tx.clone();
            let scene_dir = scene_dir.clone();
            let (lpath, stopped, fail) = (&lpath, &stopped, &fail);
            let split = opts.split.as_str();
            s.spawn(move || {
                loop {
                    let job = match rx.lock() {
                        Ok(guard) => guard.recv(),
                        Err(_) => return,
                    };
                    let Ok(frame) = job else {
                        return;
                    };
                    if stopped.load(Ordering::SeqCst) {
                        continue;
                    }
                    let k = frame.k;
                    let mut times = StageTimes {
                        render_s: frame.render_s,
                        ..StageTimes::default()
                    };
                    let t0 = Instant::now();
                    let (img, line) = match label_rendered(scene, split, frame) {
                        Ok(v) => v,
                        Err(e) => {
                            fail(write_err(lpath, e));
                            continue;
                        }
                    };
                    let t1 = Instant::now();
                    let files = match img.encode(cam_w, cam_h) {
                        Ok(f) => f,
                        Err(e) => {
                            fail(write_err(&frame_paths(&scene_dir, k)[0], e));
                            continue;
                        }
                    };
                    drop(img);
                    times.label_s = (t1 - t0).as_secs_f64();
                    times.encode_s = t1.elapsed().as_secs_f64();
                    if io_tx.send((k, files, line, times)).is_err() {
                        return;
                    }
                }
            });
        }
        drop(io_tx);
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
                let tb = scene
                    .testbed_posed(Some(&d.gear), d.chaser_o3.map(|o| (o, DMat3::IDENTITY)))?;
                source.set_style(d.style);
                source.set_props(d.props.clone());
                let mut effects = base_effects;
                effects.pixel_sigma += d.pixel_sigma;
                source.set_effects(effects);
                let rgb = source.frame(&tb, d.noise_seed)?;
                let visible_pass = source.label_pass(&tb, &view, true)?;
                let unoccluded_pass = source.label_pass(&tb, &view, false)?;
                let solids = source.solids(&tb, &view)?;
                let render_s = t0.elapsed().as_secs_f64();
                frame_ms.push(render_s * 1e3);
                let frame = RenderedFrame {
                    k,
                    rgb,
                    visible_pass,
                    unoccluded_pass,
                    solids,
                    gear: tb.gear_pose(),
                    occluder: d.chaser_o3.is_some(),
                    render_meta: d.meta(&base_effects),
                    render_s,
                };
                rendered += 1;
                if tx.send(frame).is_err() {
                    break;
                }
                bar.advance(1, "");
            }
            Ok(())
        };
        let r = render_all();
        drop(tx);
        r
    });
    // The writers are joined.
    bar.finish();
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(DatasetError::Stopped {
            error: Box::new(e),
            rendered,
            written: written.into_inner(),
        });
    }
    result?;
    // Every frame and its line are on disk: the BOP and COCO files from the lines.
    let lines = read_label_lines(&lpath, &scene_dir, opts.frames)?;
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
    write_labels(scene, &opts.split, &opts.out, &scene_dir, &lines)?;
    let wall_s = started.elapsed().as_secs_f64();
    frame_ms.sort_by(f64::total_cmp);
    Ok(DatasetSummary {
        frames: opts.frames,
        resumed,
        wall_s,
        frames_per_s: f64::from(rendered) / wall_s,
        median_frame_ms: frame_ms.get(frame_ms.len() / 2).copied().unwrap_or(0.0),
        adapter,
        stages: stages.into_inner().unwrap_or_default(),
    })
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

/// The lens's distortion coefficients in OpenCV's order (k1, k2, p1, p2, k3), as
/// `scene_camera.json`'s `cam_dist` gives them.
pub fn cam_dist_opencv(camera: &Camera) -> [f64; 5] {
    let d = &camera.distortion;
    [d.k1, d.k2, d.p1, d.p2, d.k3]
}

/// Suggested COCO OKS sigmas, one per keypoint (see the dataset README).
pub const KPT_OKS_SIGMAS: [f64; 7] = [0.025; 7];

/// COCO/mmpose flip pairs (0-based keypoint indices) swapped by a left-right mirror: B and
/// C, the two front tires, the two rear tires.
pub const FLIP_PAIRS: [[usize; 2]; 3] = [[1, 2], [3, 4], [5, 6]];

/// Frame `k`'s line of `labels.jsonl`: everything the BOP and COCO files say about it,
/// under the keys `scene_camera`, `scene_gt`, `scene_gt_info` (BOP, frame key `k`),
/// `coco_image` and `coco_annotation` (COCO; `null` when no tire pixel is seen), and
/// `frame` = k.
pub fn frame_labels_json(
    cam: &Camera,
    split: &str,
    k: u32,
    l: &FrameLabels,
    visible_ids: &[Option<u8>],
) -> Value {
    let in_image: u64 = l.px_all.iter().sum();
    let all = in_image + l.px_outside;
    let visib: u64 = l.px_visib.iter().sum();
    let flat: Vec<Value> = l
        .keypoints
        .iter()
        .flat_map(|&(x, y, v)| [json!(x), json!(y), json!(v)])
        .collect();
    let annotation = if visib > 0 {
        json!({
            "id": k + 1,
            "image_id": k,
            "category_id": 1,
            "keypoints": flat,
            "num_keypoints": l.keypoints.iter().filter(|p| p.2 > 0).count(),
            "bbox": l.coco_bbox,
            "area": visib,
            "segmentation": coco_rle(|i| visible_ids[i].is_some(), cam.width_px, cam.height_px),
            "iscrowd": 0,
            "gear_pose_o1": {
                "x_mm": l.gear.position_mm.x, "y_mm": l.gear.position_mm.y,
                "z_mm": l.gear.position_mm.z, "roll_deg": l.gear.roll_deg,
                "pitch_deg": l.gear.pitch_deg, "yaw_deg": l.gear.yaw_deg,
            },
        })
    } else {
        Value::Null
    };
    json!({
        "frame": k,
        "scene_camera": {
            "cam_K": cam_k_opencv(cam),
            "depth_scale": DEPTH_SCALE,
            "cam_dist": cam_dist_opencv(cam),
        },
        "scene_gt": [{ "obj_id": GEAR_OBJ_ID, "cam_R_m2c": l.cam_r_m2c, "cam_t_m2c": l.cam_t_m2c }],
        "scene_gt_info": [{
            "bbox_obj": l.bbox_obj,
            "bbox_visib": l.bbox_visib,
            "px_count_all": all,
            "px_count_valid": in_image,
            "px_count_visib": visib,
            "visib_fract": if all > 0 { visib as f64 / all as f64 } else { 0.0 },
            "tires_px_count_all": l.px_all,
            "tires_px_count_visib": l.px_visib,
            "px_count_outside": l.px_outside,
            "chaser_raised": l.occluder,
        }],
        "coco_image": {
            "id": k,
            "file_name": format!("{split}/000000/rgb/{}", frame_file(k)),
            "width": cam.width_px,
            "height": cam.height_px,
        },
        "coco_annotation": annotation,
    })
}

/// The COCO category of the gear.
fn coco_category() -> Value {
    json!({
        "id": 1,
        "name": "landing_gear",
        "supercategory": "aircraft",
        "keypoints": KEYPOINT_NAMES,
        "skeleton": [[1, 2], [2, 3], [3, 1], [4, 5]],
        "kpt_oks_sigmas": KPT_OKS_SIGMAS,
        "flip_pairs": FLIP_PAIRS,
    })
}

/// The BOP and COCO files from the frames' label lines (in frame order), each written
/// atomically.
fn write_labels(
    scene: &Scene,
    split: &str,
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
        if !v["coco_annotation"].is_null() {
            annotations.push(v["coco_annotation"].clone());
        }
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
    let info = json!({
        "description": format!("docksim synthetic frames of scene `{}`", scene.name),
        "version": env!("CARGO_PKG_VERSION"),
    });
    let mut coco = json!({
        "info": info,
        "images": images,
        "annotations": annotations,
        "categories": [coco_category()],
    });
    write_json(&out.join("coco_keypoints.json"), &coco)?;
    // BOP's per-scene COCO file: the same annotations, image paths relative to the scene.
    if let Some(imgs) = coco["images"].as_array_mut() {
        let prefix = format!("{split}/000000/");
        for img in imgs {
            if let Some(name) = img["file_name"].as_str() {
                img["file_name"] = json!(name.strip_prefix(&prefix).unwrap_or(name));
            }
        }
    }
    write_json(&scene_dir.join("scene_gt_coco.json"), &coco)
}

/// The gear's four tires as one watertight mesh in the gear frame (mm): per tire, two
/// rings of `segments` vertices shared by the tread and the caps, and a centre per cap;
/// triangles counter-clockwise seen from outside. Returns (positions, normals, faces).
pub fn gear_model_mesh(
    gear: &GearGeometry,
    segments: u32,
) -> (Vec<DVec3>, Vec<DVec3>, Vec<[usize; 3]>) {
    let n = segments.max(3) as usize;
    let (r, half) = (gear.tire_radius_mm, 0.5 * gear.tire_width_mm);
    let mut pos = Vec::new();
    let mut nrm = Vec::new();
    let mut faces = Vec::new();
    for c in gear.tire_centres() {
        let base = pos.len();
        // Ring vertex i at y = −half is base + 2i, at +half base + 2i + 1; normals the
        // mean of the tread's and the cap's.
        for i in 0..n {
            let (s, co) = (std::f64::consts::TAU * i as f64 / n as f64).sin_cos();
            for y in [-half, half] {
                pos.push(c + DVec3::new(r * co, y, r * s));
                nrm.push(DVec3::new(co, y.signum(), s).normalize());
            }
        }
        let (lo, hi) = (base + 2 * n, base + 2 * n + 1);
        pos.push(c - DVec3::Y * half);
        nrm.push(-DVec3::Y);
        pos.push(c + DVec3::Y * half);
        nrm.push(DVec3::Y);
        for i in 0..n {
            let j = (i + 1) % n;
            let (a0, a1, b0, b1) = (
                base + 2 * i,
                base + 2 * i + 1,
                base + 2 * j,
                base + 2 * j + 1,
            );
            // The same winding as the renderer's cylinder (outward normals).
            faces.push([a0, a1, b1]);
            faces.push([a0, b1, b0]);
            faces.push([lo, a0, b0]);
            faces.push([hi, b1, a1]);
        }
    }
    (pos, nrm, faces)
}

/// The rotation by 180° about the gear's x2 axis that maps the tire-only model onto
/// itself (front tires swapped, rear tires swapped), as BOP's `symmetries_discrete`
/// entry: a 4×4 matrix, row-major, translation in mm.
pub const SYMMETRY_X180: [f64; 16] = [
    1.0, 0.0, 0.0, 0.0, //
    0.0, -1.0, 0.0, 0.0, //
    0.0, 0.0, -1.0, 0.0, //
    0.0, 0.0, 0.0, 1.0,
];

/// The gear's tires as one PLY mesh in the gear frame (mm), and BOP's models_info.json.
fn write_models(scene: &Scene, out: &Path) -> Result<(), DatasetError> {
    let (verts, normals, faces) = gear_model_mesh(&scene.gear, crate::render::gear::TIRE_SEGMENTS);
    let mut ply = format!(
        "ply\nformat ascii 1.0\ncomment docksim gear: four tires (closed cylinders), gear frame O2, mm\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        verts.len(),
        faces.len()
    );
    for (v, n) in verts.iter().zip(&normals) {
        ply.push_str(&format!(
            "{:.4} {:.4} {:.4} {:.5} {:.5} {:.5}\n",
            v.x, v.y, v.z, n.x, n.y, n.z
        ));
    }
    for f in &faces {
        ply.push_str(&format!("3 {} {} {}\n", f[0], f[1], f[2]));
    }
    let path = out.join("models").join("obj_000001.ply");
    write_atomic(&path, ply.as_bytes()).map_err(|e| write_err(&path, e))?;
    let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
    for p in &verts {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let mut diameter = 0.0f64;
    for (i, a) in verts.iter().enumerate() {
        for b in &verts[i + 1..] {
            diameter = diameter.max(a.distance(*b));
        }
    }
    let size = hi - lo;
    let info = json!({ GEAR_OBJ_ID.to_string(): {
        "diameter": diameter,
        "min_x": lo.x, "min_y": lo.y, "min_z": lo.z,
        "size_x": size.x, "size_y": size.y, "size_z": size.z,
        "symmetries_discrete": [SYMMETRY_X180],
    }});
    write_json(&out.join("models").join("models_info.json"), &info)
}

/// `DIR/camera.json` (BOP's dataset-level camera, plus `cam_dist`) and
/// `DIR/dataset_info.json` (the manifest, the crate's version, the conventions).
fn write_dataset_files(
    scene: &Scene,
    opts: &DatasetOptions,
    manifest: &DatasetManifest,
) -> Result<(), DatasetError> {
    let k = cam_k_opencv(&scene.camera);
    let camera = json!({
        "cx": k[2], "cy": k[5], "fx": k[0], "fy": k[4],
        "width": scene.camera.width_px, "height": scene.camera.height_px,
        "depth_scale": DEPTH_SCALE,
        "cam_dist": cam_dist_opencv(&scene.camera),
    });
    write_json(&opts.out.join("camera.json"), &camera)?;
    let info = json!({
        "generator": "docksim dataset",
        "docksim_version": env!("CARGO_PKG_VERSION"),
        "scene": manifest.scene,
        "scene_hash": manifest.scene_hash,
        "seed": manifest.seed,
        "frames": manifest.frames,
        "split": manifest.split,
        "randomize_lighting": manifest.randomize_lighting,
        "randomize_noise": manifest.randomize_noise,
        "occluded_fraction": manifest.occluded_fraction,
        "render_version": manifest.render_version,
        "domain_randomization": manifest.domain,
        "scene_noise": {
            "pixel_sigma": scene.noise.pixel_sigma,
        },
        "obj_ids": [GEAR_OBJ_ID],
        "depth_scale": DEPTH_SCALE,
        "im_size": [scene.camera.width_px, scene.camera.height_px],
        "keypoints": KEYPOINT_NAMES,
        "cam_dist_order": ["k1", "k2", "p1", "p2", "k3"],
    });
    write_json(&opts.out.join("dataset_info.json"), &info)
}

/// The options of `opts` as `docksim dataset` flags (after `--split`).
fn regenerate_flags(opts: &DatasetOptions) -> String {
    let mut f = String::new();
    if opts.randomize_lighting {
        f.push_str(" --randomize-lighting");
    }
    if opts.randomize_noise {
        f.push_str(" --randomize-noise");
    }
    if opts.occluded_fraction > 0.0 {
        f.push_str(&format!(" --occluded-fraction {}", opts.occluded_fraction));
    }
    if opts.domain.materials {
        f.push_str(" --randomize-materials");
    }
    if opts.domain.backdrop {
        f.push_str(" --randomize-backdrop");
    }
    if opts.domain.distractors > 0 {
        f.push_str(&format!(" --distractors {}", opts.domain.distractors));
    }
    f
}

fn dataset_readme(scene: &Scene, opts: &DatasetOptions) -> String {
    format!(
        r#"# docksim synthetic dataset

Scene `{name}`, {frames} frames, master seed {seed}; regenerate with
`docksim dataset SCENE --frames {frames} --seed {seed} --split {split}{flags} --out DIR` (same seed, same files).
Frame k draws its randomness from ChaCha8(seed) stream k.

## What a frame shows
The testbed rendered by wgpu through the navigation camera (scene `camera`): the landing
gear (four tires, their oleo struts and axles, the aircraft's belly panel) on the target
platform, both Stewart platforms, the gripper. The object labelled is the four tires (the
model in `models/`); struts, axles, belly, the chaser and any distractor are occluders in
`mask_visib`, `visib_fract` and depth. The target is placed
at a pose drawn uniformly within ± the scene's motion excursion on each axis about its rest
pose; in a fraction {occ} of the frames the chaser stands raised and level (the path the
chase plan avoids) and may hide tires. Lighting randomized: {light}; extra pixel noise
randomized: {noise}. Domain randomization: materials {materials}, backdrop {backdrop},
up to {distractors} distractors a frame. Camera effects of the scene's `noise` section apply.

## Files
- `dataset.json`: the manifest (resume key). `dataset_info.json`: the same with the
  docksim version ({version}), the split, `depth_scale`, the keypoint names.
- `camera.json`: BOP's dataset camera: `fx`, `fy`, `cx`, `cy` (OpenCV pixel convention),
  `width`, `height`, `depth_scale`, and `cam_dist`.
- `{split}/000000/` (BOP's split/scene layout; `--split` names the split):
  `rgb/{{im_id:06d}}.png`, `depth/{{im_id:06d}}.png`, `mask/{{im_id:06d}}_000000.png`,
  `mask_visib/{{im_id:06d}}_000000.png` (one object instance per frame, gt id 0),
  `scene_camera.json`, `scene_gt.json`, `scene_gt_info.json`, `scene_gt_coco.json`.
- `coco_keypoints.json` (image paths relative to DIR) and `{split}/000000/scene_gt_coco.json`
  (paths relative to the scene folder): the same COCO images and annotations.
- `models/obj_000001.ply`, `models/models_info.json`.

## Frames and units
- O1, the navigation frame: X1 forward, Z1 down, origin at the camera's centre; mm.
- Camera frame (OpenCV): x right, y down, z along the optical axis; the camera is at O1,
  pitched up by the elevation λ = {lambda}°.
- Model frame = the gear frame O2: origin at the circumcentre of the keypoint triangle A, B, C;
  x2 from A toward the rear axle's middle, y2 toward tire B, z2 = x2 × y2; mm.
- `cam_R_m2c` (row-major) and `cam_t_m2c` (mm) map a model point to the camera frame:
  p_cam = R · p_model + t. `cam_K` is row-major in OpenCV's pixel convention (integer
  coordinates at pixel centres: the principal point is ours less 0.5 px).
- `cam_dist` (scene_camera.json, per frame, and camera.json): the lens's distortion
  coefficients in OpenCV's order [k1, k2, p1, p2, k3]. Frames and labels follow OpenCV's
  model exactly: `cv2.projectPoints(p, rvec, tvec, cam_K, cam_dist)` gives the labels'
  pixels (less 0.5 px for COCO's continuous coordinates). With all zeros the frames are
  pinhole images.
- `scene_camera.json`'s `docksim_render` (per frame): what was drawn for the frame's look:
  `light_dir_nav` (the direction the light travels, O1), `ambient`, `diffuse`,
  `pixel_sigma` (the noise σ in grey levels, the scene's plus `pixel_sigma_drawn`),
  `noise_seed`, `chaser_raised`, `light_colour` (RGB multipliers), `materials` (every
  albedo, linear RGB), `backdrop` (null or `kind`, `scale_mm`, `colour2`), `distractors`
  (each one's `shape`, `centre_nav_mm`, `rotation_nav` (columns), `size_mm`, `colour`,
  `pattern`).
- Depth (`depth/`, 16-bit PNG): value × `depth_scale` ({depth_scale}) = the z coordinate in
  mm (BOP's convention: depth, not range) of the nearest surface through the pixel's centre,
  at every pixel of the gear's unoccluded silhouette (`mask`): the tire where it is seen,
  the body in front where one hides it. 0 elsewhere: the background and bodies outside the
  gear's silhouette are not measured. It is computed exactly (analytic ray casting of the
  same solids the label pass draws, through the lens model), not read from the GPU.
- Masks: `mask` is the gear's silhouette with nothing in front, `mask_visib` its visible
  part, 255 on the object, 0 elsewhere; a pixel belongs to the gear when the label pass
  covers it wholly (anti-aliased edge pixels do not).
- `scene_gt_info.json` follows BOP's `calc_gt_info`: `px_count_all` counts the silhouette
  on an enlarged canvas (3W × 3H, the image in its middle), so a gear crossing the image
  edge has `visib_fract` = `px_count_visib` / `px_count_all` below 1; `px_count_valid` the
  silhouette's pixels inside the image (all with depth); `bbox_obj` is the whole
  silhouette's box on that canvas, not clipped (x or y may be negative, x + w beyond the
  image); `bbox_visib` the visible pixels' box. Both are BOP's `[x, y, w, h]` with
  w = x_max − x_min and h = y_max − y_min (`misc.calc_2d_bbox`), and `[-1, -1, -1, -1]`
  when nothing is seen. Outside the image the canvas pixels' rays extend the lens model
  (BOP renders a pinhole model there). Extras: `tires_px_count_*` per tire (front right,
  front left, B, C), `px_count_outside` (the canvas outside the image), `chaser_raised`.
- COCO keypoints are continuous pixel coordinates with the image's top-left corner at (0, 0)
  (a pixel's centre at +0.5), as projected with the scene's lens (distortion included).
  Order: {kps}. A is the midpoint of the front tires' centres, B and C the rear tires'
  centres. Visibility: 2 seen (the tire, both front tires for A, covers the point's pixel),
  1 in the image but hidden, 0 outside the image (then x = y = 0).
- COCO `segmentation`: the visible mask (`mask_visib`) as pycocotools' uncompressed RLE
  (`counts` = run lengths in column-major order, starting with a run of zeros;
  `size` = [height, width]), as BOP's `calc_gt_coco` writes it; `annToMask` decodes it.
  `area` is its pixel count. `bbox` is COCO's: the visible pixels' box, `[x, y, w, h]`
  with w = x_max − x_min + 1 (the pixels' extent). Hidden keypoints (v = 1) may lie
  outside it (a hidden tire behind the chaser): the box is the modal one, as COCO's
  person boxes are; the amodal box is `bbox_obj` in `scene_gt_info.json`. A frame where
  no tire pixel is seen has no COCO annotation (as in BOP's `calc_gt_coco`).
- The category carries `kpt_oks_sigmas` (for `COCOeval.params.kpt_oks_sigmas`; COCOeval's
  default 17 person sigmas do not fit 7 keypoints): 0.025 for each keypoint, COCO's
  sigma for its most precisely placed person keypoints (the eyes, 0.025; nose 0.026), since
  these points are exact geometric labels, not human clicks; set your own for a looser
  OKS. `flip_pairs` (0-based, mmpose's convention): the keypoints a left-right mirror
  swaps: [B, C], [tire_front_right, tire_front_left], [tire_b, tire_c].
- `models/obj_000001.ply`: the four tires as closed cylinders ({segments} facets, shared
  vertices: watertight, outward normals) in the model frame, mm. `models_info.json` gives
  BOP's `diameter`, `min_*`, `size_*` and `symmetries_discrete`: the model is exactly
  invariant under a 180° rotation about x2 (it swaps the front tires and the rear tires),
  the 4×4 matrix row-major with the translation in mm (0), as BOP's MSSD/MSPD read it.

Every file is written to a temporary name and renamed. `labels.jsonl` gets one line per
frame, in one write, once its four images are in place: an interrupted dataset lists there
exactly its complete frames (`frame`, and that frame's `scene_camera`, `scene_gt`,
`scene_gt_info`, `coco_image` and `coco_annotation` entries); running the same command
again resumes it, and the BOP and COCO files are written when every frame is complete.
`dataset.json` names the dataset (scene, seed, frames, options, split).
"#,
        name = scene.name,
        frames = opts.frames,
        seed = opts.seed,
        occ = opts.occluded_fraction,
        light = opts.randomize_lighting,
        noise = opts.randomize_noise,
        materials = opts.domain.materials,
        backdrop = opts.domain.backdrop,
        distractors = opts.domain.distractors,
        flags = regenerate_flags(opts),
        lambda = scene.camera.elevation_deg,
        kps = KEYPOINT_NAMES.join(", "),
        version = env!("CARGO_PKG_VERSION"),
        split = opts.split,
        depth_scale = DEPTH_SCALE,
        segments = crate::render::gear::TIRE_SEGMENTS,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn tire_ids_are_tire_id_of_every_pixel() {
        // Every red level with green, blue and alpha at values around the label colours.
        let levels = [0u8, 1, 49, 50, 100, 150, 200, 250, 255];
        let mut px = Vec::new();
        for r in 0..=255u8 {
            for &g in &levels {
                for &b in &levels {
                    for a in [0u8, 128, 255] {
                        px.extend_from_slice(&[r, g, b, a]);
                    }
                }
            }
        }
        let n = (px.len() / 4) as u32;
        let img = RgbaImage::from_raw(n, 1, px).expect("image");
        let expected: Vec<Option<u8>> = img
            .pixels()
            .map(|p| tire_id_of(p).map(|k| k as u8))
            .collect();
        assert_eq!(tire_ids(&img), expected);
    }

    #[test]
    fn rle_within_the_box_equals_the_rle_of_every_pixel() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (w, h) = (37u32, 23u32);
        let n = (w * h) as usize;
        let mut masks: Vec<Vec<bool>> = vec![vec![false; n], vec![true; n]];
        // Boxes at the corners and edges, full-height and full-width bands, single pixels,
        // random blobs.
        for (x0, y0, x1, y1) in [
            (0, 0, 0, 0),
            (36, 22, 36, 22),
            (0, 0, 36, 0),
            (5, 0, 9, 22),
            (0, 4, 36, 6),
            (30, 10, 36, 22),
            (3, 3, 20, 15),
        ] {
            masks.push(
                (0..n)
                    .map(|i| {
                        let (x, y) = (i % w as usize, i / w as usize);
                        (x0..=x1).contains(&x) && (y0..=y1).contains(&y)
                    })
                    .collect(),
            );
        }
        for p in [0.02, 0.3, 0.9] {
            for _ in 0..20 {
                masks.push((0..n).map(|_| rng.random_range(0.0..1.0) < p).collect());
            }
        }
        for m in &masks {
            assert_eq!(
                coco_rle(|i| m[i], w, h),
                coco_rle_every_pixel(|i| m[i], w, h)
            );
        }
    }
}
