//! The dataset's `README.md`.

use super::{DEPTH_SCALE, DatasetOptions, KEYPOINT_NAMES};
use crate::scene::Scene;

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

pub(super) fn dataset_readme(scene: &Scene, opts: &DatasetOptions) -> String {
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
- `dataset.json`: the manifest (resume key; `renderer` names the adapter that drew the
  frames). `dataset_info.json`: the same with the docksim version ({version}), the split,
  `depth_scale`, the keypoint names.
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
