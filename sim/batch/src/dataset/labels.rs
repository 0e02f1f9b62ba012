//! A frame's labels from its two label passes: the gear's pose in the camera, the
//! keypoints with their visibility, BOP's pixel counts and boxes (the silhouette outside
//! the image included), and the depth image.

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose, TireId};
use controller::vision::PixelRect;
use glam::{DVec2, DVec3};
use image::RgbaImage;

use crate::render::raycast::{Culled, Solid, nearest};
use crate::render::testbed::tire_id_of;

/// One frame's labels.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLabels {
    /// The gear's true pose (O2 in O1) in the frame.
    pub gear: GearPose,
    /// Gear → camera rotation, row-major.
    pub cam_r_m2c: [f64; 9],
    /// Gear origin in the camera frame, mm.
    pub cam_t_m2c: [f64; 3],
    /// Keypoints (x, y, visibility 0/1/2) in [`KEYPOINT_NAMES`](super::KEYPOINT_NAMES)
    /// order; continuous pixel coordinates (top-left corner (0, 0), pixel centres at +0.5).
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
    tire_ids_in(img, None)
}

/// [`tire_ids`], reading only `region`'s pixels (`None`: all): every pixel outside it is
/// `None`. Exactly [`tire_ids`] when the region holds every tire pixel of `img`.
pub fn tire_ids_in(img: &RgbaImage, region: Option<PixelRect>) -> Vec<Option<u8>> {
    let (w, h) = img.dimensions();
    let r = PixelRect::within(region, w, h);
    if r.x0 == 0 && r.y0 == 0 && r.x1 == w && r.y1 == h {
        let by_red = ids_by_red();
        return img
            .as_raw()
            .chunks_exact(4)
            .map(|p| id_of(&by_red, p))
            .collect();
    }
    ids_into_image(
        img.as_raw(),
        r.y0 as usize * w as usize + r.x0 as usize,
        w as usize,
        r,
        w,
        h,
    )
}

/// [`tire_ids`] of a label pass of which only the rectangle `at` is given, `crop` (the
/// pass's pixels there, `at`'s size; from
/// [`crate::frames::FrameSource::label_passes_cropped`]), in a `w × h` image: `None`
/// outside `at`. Exactly [`tire_ids_in`] of the whole pass in region `at`.
pub fn tire_ids_cropped(crop: &RgbaImage, at: PixelRect, w: u32, h: u32) -> Vec<Option<u8>> {
    let r = PixelRect::within(Some(at), w, h);
    if crop.dimensions() != (at.x1 - at.x0, at.y1 - at.y0) || r != at {
        // Not a crop of rectangle `at` inside the image: nothing is read.
        return vec![None; w as usize * h as usize];
    }
    ids_into_image(crop.as_raw(), 0, (at.x1 - at.x0) as usize, at, w, h)
}

/// `tire_id_of` of each red level with green and blue 0, looked up.
fn ids_by_red() -> [Option<u8>; 256] {
    std::array::from_fn(|r| tire_id_of(&image::Rgba([r as u8, 0, 0, 255])).map(|k| k as u8))
}

/// The tire id of RGBA pixel `p` from the red levels' table.
#[inline(always)]
fn id_of(by_red: &[Option<u8>; 256], p: &[u8]) -> Option<u8> {
    if p[1] | p[2] == 0 {
        by_red[usize::from(p[0])]
    } else {
        None
    }
}

/// The ids of a `w × h` image whose rectangle `r` (inside it) holds the RGBA pixels of
/// `raw` from pixel `first` on, rows `stride` pixels apart; `None` elsewhere.
fn ids_into_image(
    raw: &[u8],
    first: usize,
    stride: usize,
    r: PixelRect,
    w: u32,
    h: u32,
) -> Vec<Option<u8>> {
    let by_red = ids_by_red();
    let (w, x0) = (w as usize, r.x0 as usize);
    let n = (r.x1 - r.x0) as usize;
    let mut out = vec![None; w * h as usize];
    for (k, y) in (r.y0 as usize..r.y1 as usize).enumerate() {
        let src = first + k * stride;
        let (a, b) = (y * w + x0, y * w + x0 + n);
        for (o, p) in out[a..b]
            .iter_mut()
            .zip(raw[4 * src..4 * (src + n)].chunks_exact(4))
        {
            *o = id_of(&by_red, p);
        }
    }
    out
}

/// Counts and extent of tire pixels in a label pass's ids, all of them inside `region`.
fn count_tires(ids: &[Option<u8>], w: u32, region: Option<PixelRect>) -> ([u64; 4], Extent) {
    let h = (ids.len() / w.max(1) as usize) as u32;
    let r = PixelRect::within(region, w, h);
    let (w, x0) = (w as usize, r.x0 as usize);
    let mut n = [0u64; 4];
    let mut e = None;
    for y in r.y0 as usize..r.y1 as usize {
        let row = &ids[y * w + x0..y * w + r.x1 as usize];
        // The row's first and last tire pixels bound its part of the extent.
        let (mut first, mut last) = (None, 0);
        for (dx, id) in row.iter().enumerate() {
            if let Some(k) = *id {
                n[usize::from(k)] += 1;
                first.get_or_insert(dx);
                last = dx;
            }
        }
        if let Some(first) = first {
            let y = y as i64;
            e = extend(e, (x0 + first) as i64, y);
            e = extend(e, (x0 + last) as i64, y);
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
/// (every tire pixel of both inside `region`; `None`: anywhere) and the pass's solids
/// (for the silhouette outside the image).
#[allow(clippy::too_many_arguments)]
pub fn label_frame(
    camera: &Camera,
    gear: &GearGeometry,
    pose: &GearPose,
    visible_ids: &[Option<u8>],
    unoccluded_ids: &[Option<u8>],
    region: Option<PixelRect>,
    solids: &[Solid],
    occluder: bool,
) -> FrameLabels {
    let n2c = camera.cam_from_nav();
    let r = n2c * pose.nav_from_gear();
    let t = n2c * pose.position_mm;
    let (w, h) = (camera.width_px, camera.height_px);
    let (px_visib, visib_extent) = count_tires(visible_ids, w, region);
    let (px_all, all_extent) = count_tires(unoccluded_ids, w, region);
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
/// 0 elsewhere (and where a depth exceeds the 16-bit range). Every tire pixel of
/// `unoccluded_ids` lies inside `region` (`None`: anywhere).
pub fn depth_image(
    camera: &Camera,
    solids: &[Solid],
    visible_ids: &[Option<u8>],
    unoccluded_ids: &[Option<u8>],
    region: Option<PixelRect>,
) -> Vec<u16> {
    let w = camera.width_px as usize;
    let tires: Vec<Solid> = solids
        .iter()
        .filter(|s| s.tire.is_some())
        .copied()
        .collect();
    let (tires, solids) = (Culled::new(&tires), Culled::new(solids));
    let mut out = vec![0u16; unoccluded_ids.len()];
    let h = (unoccluded_ids.len() / w.max(1)) as u32;
    let r = PixelRect::within(region, w as u32, h);
    // The depth of the nearest surface of `list` for `ray`, whose cast gave `hit`. The
    // (distorted) label pixel shows the ideal pinhole pixel that contains that ray's
    // point, which MSAA counted covered when all its samples are: where the ray itself
    // just misses (an edge through the pixel's corner), the ray through that ideal
    // pixel's centre, inside the convex tire all its samples lie in.
    let depth_of = |list: &Culled, ray: DVec3, hit: Option<f64>| -> u16 {
        let z = hit.or_else(|| {
            let (u, v) = (
                (camera.fx_px * ray.x + camera.cx_px).floor() + 0.5,
                (camera.fy_px * ray.y + camera.cy_px).floor() + 0.5,
            );
            let pinhole = DVec3::new(
                (u - camera.cx_px) / camera.fx_px,
                (v - camera.cy_px) / camera.fy_px,
                1.0,
            );
            list.nearest(pinhole).map(|(z, _)| z)
        });
        let q = z.map_or(0.0, |z| (z / DEPTH_SCALE).round());
        if q >= 1.0 && q <= f64::from(u16::MAX) {
            q as u16
        } else {
            0
        }
    };
    if !camera.distortion.is_none() {
        for y in r.y0 as usize..r.y1 as usize {
            for x in r.x0 as usize..r.x1 as usize {
                let i = y * w + x;
                if unoccluded_ids[i].is_none() {
                    continue;
                }
                let list = if visible_ids[i].is_some() {
                    &tires
                } else {
                    &solids
                };
                // The ray through the pixel's centre.
                if let Some(ray) = pixel_ray(camera, x as f64 + 0.5, y as f64 + 0.5) {
                    out[i] = depth_of(list, ray, list.nearest(ray).map(|(z, _)| z));
                }
            }
        }
        return out;
    }
    // Without a lens distortion the ray through a pixel's centre is (x_c, y_r, 1) from
    // its column and its row, each computed once as `pixel_ray` does; a row's rays can
    // meet only the solids whose boxes hold y_r (`Culled::row`, taken once per row),
    // and its rays to seen tires are cast together (`Culled::nearest_z_of_row`).
    let columns: Vec<f64> = (r.x0..r.x1)
        .map(|x| (f64::from(x) + 0.5 - camera.cx_px) / camera.fx_px)
        .collect();
    let (mut row_tires, mut row_solids) = (Vec::new(), Vec::new());
    let (mut xs, mut at, mut zs) = (Vec::new(), Vec::new(), Vec::new());
    for y in r.y0 as usize..r.y1 as usize {
        let ray_y = (y as f64 + 0.5 - camera.cy_px) / camera.fy_px;
        if !ray_y.is_finite() {
            continue;
        }
        tires.row(ray_y, &mut row_tires);
        solids.row(ray_y, &mut row_solids);
        xs.clear();
        at.clear();
        for x in r.x0 as usize..r.x1 as usize {
            let i = y * w + x;
            let ray_x = columns[x - r.x0 as usize];
            if unoccluded_ids[i].is_none() || !ray_x.is_finite() {
                continue;
            }
            if visible_ids[i].is_some() {
                xs.push(ray_x);
                at.push(i);
                continue;
            }
            // Hidden by another body: cast against every solid.
            let ray = DVec3::new(ray_x, ray_y, 1.0);
            let hit = solids.nearest_of(&row_solids, ray).map(|(z, _)| z);
            out[i] = depth_of(&solids, ray, hit);
        }
        if xs.is_empty() {
            continue;
        }
        zs.resize(xs.len(), 0.0);
        tires.nearest_z_of_row(&row_tires, ray_y, &xs, &mut zs);
        for ((&i, &ray_x), &z) in at.iter().zip(&xs).zip(&zs) {
            let ray = DVec3::new(ray_x, ray_y, 1.0);
            out[i] = depth_of(&tires, ray, z.is_finite().then_some(z));
        }
    }
    out
}
