//! BOP's files: the camera (`cam_K`, `cam_dist`), a frame's label line, the scene's
//! `scene_camera`, `scene_gt`, `scene_gt_info` and COCO files written from the lines, the
//! gear's model with `models_info.json`, `camera.json` and `dataset_info.json`.

use std::collections::BTreeMap;
use std::path::Path;

use controller::camera::Camera;
use controller::gear::GearGeometry;
use controller::vision::PixelRect;
use glam::DVec3;
use serde_json::{Value, json};

use super::coco::{coco_category, coco_rle_within};
use super::manifest::frame_file;
use super::{
    DEPTH_SCALE, DatasetError, DatasetManifest, DatasetOptions, FrameLabels, GEAR_OBJ_ID,
    KEYPOINT_NAMES, write_atomic, write_err,
};
use crate::scene::Scene;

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

/// The COCO box of the visible pixels as a rectangle: every visible pixel lies inside.
fn visible_box(l: &FrameLabels) -> Option<PixelRect> {
    let [x, y, w, h] = l.coco_bbox;
    (x >= 0 && y >= 0 && w >= 0 && h >= 0).then(|| PixelRect {
        x0: x as u32,
        y0: y as u32,
        x1: (x + w) as u32,
        y1: (y + h) as u32,
    })
}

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
            "segmentation": coco_rle_within(
                |i| visible_ids[i].is_some(),
                cam.width_px,
                cam.height_px,
                visible_box(l),
            ),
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

/// The BOP and COCO files from the frames' label lines (in frame order), each written
/// atomically.
pub(super) fn write_labels(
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
pub(super) fn write_models(scene: &Scene, out: &Path) -> Result<(), DatasetError> {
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
    let diameter = diameter(&verts);
    let size = hi - lo;
    let info = json!({ GEAR_OBJ_ID.to_string(): {
        "diameter": diameter,
        "min_x": lo.x, "min_y": lo.y, "min_z": lo.z,
        "size_x": size.x, "size_y": size.y, "size_z": size.z,
        "symmetries_discrete": [SYMMETRY_X180],
    }});
    write_json(&out.join("models").join("models_info.json"), &info)
}

/// The largest distance between two of `points` (0 for fewer than two): the largest
/// squared distance's root, which is the same number (the root is monotonic and correctly
/// rounded), taken over four independent maxima (a max rounds nothing) so that the loop
/// is not one chain of roots and maxima: 0.6-3 ms for the gear model's 1 032 vertices in
/// `docksim dataset`, against 61-115 ms for a root per pair.
fn diameter(points: &[DVec3]) -> f64 {
    let mut far = [0.0f64; 4];
    for (i, a) in points.iter().enumerate() {
        let mut quads = points[i + 1..].chunks_exact(4);
        for q in &mut quads {
            for (m, b) in far.iter_mut().zip(q) {
                *m = m.max(a.distance_squared(*b));
            }
        }
        for b in quads.remainder() {
            far[0] = far[0].max(a.distance_squared(*b));
        }
    }
    far.iter().fold(0.0f64, |m, &d| m.max(d)).sqrt()
}

/// `DIR/camera.json` (BOP's dataset-level camera, plus `cam_dist`) and
/// `DIR/dataset_info.json` (the manifest, the crate's version, the conventions).
pub(super) fn write_dataset_files(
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
        "renderer": manifest.renderer,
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

#[cfg(test)]
mod tests {
    use glam::DVec3;
    use proptest::prelude::*;

    use super::{diameter, gear_model_mesh};

    /// The largest distance of each pair, one root a pair.
    fn diameter_pairwise(points: &[DVec3]) -> f64 {
        let mut d = 0.0f64;
        for (i, a) in points.iter().enumerate() {
            for b in &points[i + 1..] {
                d = d.max(a.distance(*b));
            }
        }
        d
    }

    proptest! {
        #[test]
        fn diameter_is_the_largest_pairwise_distance(
            points in proptest::collection::vec(
                (-1e3..1e3f64, -1e3..1e3f64, -1e3..1e3f64).prop_map(|(x, y, z)| DVec3::new(x, y, z)),
                0..40,
            )
        ) {
            prop_assert_eq!(diameter(&points).to_bits(), diameter_pairwise(&points).to_bits());
        }
    }

    #[test]
    fn the_gear_models_diameter_is_its_largest_pairwise_distance() {
        let gear = controller::gear::GearGeometry::default();
        let (verts, _, _) = gear_model_mesh(&gear, crate::render::gear::TIRE_SEGMENTS);
        let d = diameter(&verts);
        assert_eq!(d.to_bits(), diameter_pairwise(&verts).to_bits());
        assert!(d > 0.0);
    }
}
