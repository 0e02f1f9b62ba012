//! Model-based silhouette fit: the pose that puts the four tires' projected outlines on
//! the frame's dark-to-bright edges (RAPID-style edge tracking, as in the model-based
//! trackers of visual servoing, e.g. ViSP's `vpMbEdgeTracker`; written for this model).
//!
//! At a pose, each tire (a solid cylinder of the gear's radius and width, axle along y2)
//! projects to a convex silhouette, the hull of its two rims' images. The outline of the
//! union of the four silhouettes is sampled every `spacing_px` along the hulls; a sample
//! is kept only where it is a visible outer edge: not inside or next to another tire's
//! silhouette (where two tires overlap or touch there is no dark-to-bright edge), not in a
//! region the caller says its own body covers ([`Occluder`]), and inside the image. From
//! each sample the frame is searched along the outline's outward normal for the nearest
//! dark-to-bright crossing of the profile's mid grey level (sub-pixel, by linear
//! interpolation; the level is refined from the grey levels just either side, so
//! vignetting and shading do not bias it). Gauss-Newton with Tukey weights then moves the
//! six pose parameters to bring every sample onto its edge, re-sampling the outline at
//! each step, with a search range that shrinks as the residuals do.
//!
//! The result says how well the model explains the frame: how many samples found their
//! edge within [`INLIER_PX`] (per tire too), the RMS of those residuals, and the pose's
//! standard deviations from the Gauss-Newton normal matrix scaled by the residual
//! variance (samples taken as independent; they are 5 px apart, beyond the renderer's
//! blur, so this holds for the simulator's frames but underestimates for a blurrier lens).

use glam::{DVec2, DVec3};
use serde::Serialize;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::frames::{CamFromGear, CamFromNav};
use crate::gear::{GearGeometry, GearPose};
use crate::vision::{Frame, PixelRect};

/// Points per rim for a tire's silhouette hull.
const RIM_POINTS: usize = 48;

/// A sample counts as explained when its edge lies within this distance of the model's
/// outline, pixels.
pub const INLIER_PX: f64 = 1.5;

/// Samples this close to another tire's silhouette, or to an occluder, are not used:
/// the edge there belongs to both, or to neither, pixels.
const NEIGHBOUR_MARGIN_PX: f64 = 2.0;

/// Largest standard deviation of a position component for a pose to count as fixed by
/// the frame, mm: a third of the paper's 1.5 mm experimental error (Fig. 15).
pub const MAX_STD_MM: f64 = 0.5;

/// Largest standard deviation of an angle, degrees: a third of the paper's 0.5°.
pub const MAX_STD_DEG: f64 = 0.17;

/// The pose's twin under the tire-only model's symmetry: a half turn about x2 (front
/// pair and rear pair swap sides; O2 lies on the axis) gives the same four tires, so R
/// and R·Rx(180°) explain a frame alike.
pub fn twin(pose: &GearPose) -> GearPose {
    GearPose {
        roll_deg: (pose.roll_deg + 360.0).rem_euclid(360.0) - 180.0,
        ..*pose
    }
}

/// The pose, or its [`twin`], with the camera (O1's origin) on the gear's +z2 side:
/// below its plane, as the testbed is built and as the paper's labels assume.
pub fn seen_from_below(pose: &GearPose) -> GearPose {
    if (-pose.position_mm).dot(pose.nav_from_gear().z_axis) < 0.0 {
        twin(pose)
    } else {
        *pose
    }
}

/// The angle between the line of sight to O2 and the gear's plane, degrees (90: seen
/// face-on; 0: edge-on; negative: from above)., degrees (90: seen
/// face-on from below; 0: edge-on).
pub fn view_elevation_deg(pose: &GearPose) -> f64 {
    let to_camera = (-pose.position_mm).normalize_or_zero();
    to_camera
        .dot(pose.nav_from_gear().z_axis)
        .clamp(-1.0, 1.0)
        .asin()
        .to_degrees()
}

/// Search settings of [`fit`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Half-length of the first search along each normal, pixels (how far the start may
    /// be off).
    pub search_px: f64,
    /// Distance between outline samples, pixels.
    pub spacing_px: f64,
    /// Most Gauss-Newton steps.
    pub max_iterations: u32,
    /// Least grey-level step across an edge.
    pub min_contrast: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            search_px: 12.0,
            spacing_px: 5.0,
            max_iterations: 12,
            min_contrast: 40.0,
        }
    }
}

/// An image region the chaser's own body covers (from its encoders and its geometry): a
/// simple polygon in pixels, either orientation.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Occluder {
    /// Vertices, pixels.
    pub polygon_px: Vec<DVec2>,
}

impl Occluder {
    /// The x-intervals of row `y` inside the polygon (even-odd rule), sorted, into `out`.
    pub fn row_spans(&self, y: f64, out: &mut Vec<(f64, f64)>) {
        out.clear();
        let v = &self.polygon_px;
        let mut xs: Vec<f64> = Vec::new();
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            if (a.y > y) != (b.y > y) {
                xs.push(a.x + (y - a.y) / (b.y - a.y) * (b.x - a.x));
            }
        }
        xs.sort_by(f64::total_cmp);
        out.extend(xs.chunks_exact(2).map(|p| (p[0], p[1])));
    }

    /// True when `p` lies inside the polygon or within `margin` of its boundary.
    pub fn covers(&self, p: DVec2, margin: f64) -> bool {
        let v = &self.polygon_px;
        if v.len() < 3 {
            return false;
        }
        // A point beyond the polygon's box by more than the margin is neither inside nor
        // near it; the slack of 1e-6 px lies far above the rounding of the tests below
        // (an edge's crossing is within a few ulps of its ends' span), so this decides as
        // they would. Not used when a vertex is not finite.
        let (lo, hi, finite) = v.iter().fold(
            (DVec2::INFINITY, DVec2::NEG_INFINITY, true),
            |(lo, hi, finite), &q| (lo.min(q), hi.max(q), finite && q.is_finite()),
        );
        let reach = margin.max(0.0) + 1e-6;
        if finite
            && (p.x < lo.x - reach
                || p.x > hi.x + reach
                || p.y < lo.y - reach
                || p.y > hi.y + reach)
        {
            return false;
        }
        let mut inside = false;
        let mut near = false;
        for i in 0..v.len() {
            let (a, b) = (v[i], v[(i + 1) % v.len()]);
            if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
                inside = !inside;
            }
            let ab = b - a;
            let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
            near |= (a + ab * t).distance(p) < margin;
        }
        inside || near
    }
}

/// Standard deviations of a pose's six components.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct PoseStd {
    /// Of x, y, z in O1, mm.
    pub position_mm: [f64; 3],
    /// Of φ2, degrees.
    pub roll_deg: f64,
    /// Of θ2, degrees.
    pub pitch_deg: f64,
    /// Of ψ2, degrees.
    pub yaw_deg: f64,
}

/// The outcome of [`fit`]: the pose and how well it explains the frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseFit {
    /// The fitted pose.
    pub pose: GearPose,
    /// RMS distance of the explained samples from their edges, pixels.
    pub rms_px: f64,
    /// Outline samples that are visible edges at the pose (in the image, not hidden by
    /// another tire or an occluder).
    pub samples: usize,
    /// Samples whose edge was found within [`INLIER_PX`].
    pub inliers: usize,
    /// `samples` per tire, in [`crate::gear::TireId::ALL`] order.
    pub tire_samples: [usize; 4],
    /// `inliers` per tire.
    pub tire_inliers: [usize; 4],
    /// Standard deviations of the pose (residual variance × inverse normal matrix).
    pub std: PoseStd,
    /// Gauss-Newton steps taken.
    pub iterations: u32,
}

impl PoseFit {
    /// Fraction of the visible outline explained.
    pub fn inlier_fraction(&self) -> f64 {
        self.inliers as f64 / self.samples.max(1) as f64
    }

    /// Why the pose does not explain the frame, or `None` when it does: at least 40
    /// samples, 85 % of them explained with an RMS under 0.75 px, every tire with a
    /// visible outline (8 samples or more) at least half explained, and the visible
    /// outline fixing the pose: standard deviations within a third of the paper's
    /// experimental errors (Fig. 15: 1.5 mm, 0.5°), so that 3σ stays inside them.
    pub fn rejection(&self) -> Option<String> {
        if self.samples < 40 {
            return Some(format!(
                "only {} outline samples are visible (need 40)",
                self.samples
            ));
        }
        let frac = self.inlier_fraction();
        if frac < 0.85 {
            return Some(format!(
                "the model explains {:.0} % of the tires' outline (need 85 %)",
                100.0 * frac
            ));
        }
        if self.rms_px > 0.75 {
            return Some(format!(
                "the outline fits with an RMS of {:.2} px (need under 0.75 px)",
                self.rms_px
            ));
        }
        let worst_mm = self.std.position_mm.iter().copied().fold(0.0, f64::max);
        let worst_deg = self
            .std
            .roll_deg
            .max(self.std.pitch_deg)
            .max(self.std.yaw_deg);
        if !(worst_mm <= MAX_STD_MM && worst_deg <= MAX_STD_DEG) {
            return Some(format!(
                "the visible outline does not fix the pose (σ up to {worst_mm:.2} mm, \
                 {worst_deg:.2}°; need {MAX_STD_MM} mm, {MAX_STD_DEG}°)"
            ));
        }
        for (k, (&n, &ok)) in self.tire_samples.iter().zip(&self.tire_inliers).enumerate() {
            if n >= 8 && 2 * ok < n {
                return Some(format!(
                    "tire {:?}'s outline is not where the pose puts it ({ok} of {n} samples)",
                    crate::gear::TireId::ALL[k]
                ));
            }
        }
        None
    }
}

/// One outline sample: the tire, the model point (gear frame), its pixel and the
/// outline's outward normal there.
#[derive(Debug, Clone, Copy)]
struct Sample {
    tire: usize,
    p_gear: DVec3,
    px: DVec2,
    normal: DVec2,
}

/// Pose parameters: x, y, z (mm), roll, pitch, yaw (degrees).
type Params = [f64; 6];

fn params(p: &GearPose) -> Params {
    [
        p.position_mm.x,
        p.position_mm.y,
        p.position_mm.z,
        p.roll_deg,
        p.pitch_deg,
        p.yaw_deg,
    ]
}

fn pose_of(q: &Params) -> GearPose {
    GearPose {
        position_mm: DVec3::new(q[0], q[1], q[2]),
        roll_deg: q[3],
        pitch_deg: q[4],
        yaw_deg: q[5],
    }
}

/// Camera-from-gear rotation and translation at `q`.
fn cam_from_gear(cam_from_nav: &CamFromNav, q: &Params) -> CamFromGear {
    *cam_from_nav * pose_of(q).transform()
}

/// Scratch buffers of a fit, kept between frames.
#[derive(Debug, Default)]
pub struct FitScratch {
    samples: Vec<Sample>,
    rim: Vec<DVec2>,
    order: Vec<usize>,
    hull: Vec<usize>,
    hulls: [Vec<DVec2>; 4],
    hull_ids: [Vec<usize>; 4],
    boxes: [(DVec2, DVec2); 4],
    profile: Vec<f64>,
    /// A read fell outside a partial frame's coverage.
    strayed: bool,
}

/// The convex hull of `pts` as indices, counter-clockwise (positive signed area).
fn hull_indices(pts: &[DVec2], order: &mut Vec<usize>, out: &mut Vec<usize>) {
    order.clear();
    order.extend(0..pts.len());
    order.sort_by(|&a, &b| {
        pts[a]
            .x
            .total_cmp(&pts[b].x)
            .then(pts[a].y.total_cmp(&pts[b].y))
    });
    out.clear();
    for pass in 0..2 {
        let start = out.len();
        let push = |i: usize, out: &mut Vec<usize>| {
            while out.len() >= start + 2 {
                let (a, b) = (pts[out[out.len() - 2]], pts[out[out.len() - 1]]);
                if (b - a).perp_dot(pts[i] - a) <= 0.0 {
                    out.pop();
                } else {
                    break;
                }
            }
            out.push(i);
        };
        if pass == 0 {
            order.iter().for_each(|&i| push(i, out));
        } else {
            order.iter().rev().for_each(|&i| push(i, out));
        }
        out.pop();
    }
}

/// Largest signed distance of `p` outside the edges' lines of a convex CCW polygon
/// (negative inside).
fn outside_distance(poly: &[DVec2], p: DVec2) -> f64 {
    let mut d = f64::NEG_INFINITY;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = b - a;
        let len = e.length();
        if len < 1e-12 {
            continue;
        }
        d = d.max(-e.perp_dot(p - a) / len);
    }
    d
}

/// The visible outline samples at pose `q`, into `s.samples`.
fn outline_samples(
    camera: &Camera,
    gear: &GearGeometry,
    cam_from_nav: &CamFromNav,
    q: &Params,
    spacing_px: f64,
    occluders: &[Occluder],
    s: &mut FitScratch,
) -> Result<()> {
    let cam_from_gear = cam_from_gear(cam_from_nav, q);
    let half = 0.5 * gear.tire_width_mm;
    let r = gear.tire_radius_mm;
    let centres = gear.tire_centres();
    let on_rim = |k: usize, side: usize, (sn, cs): (f64, f64)| -> DVec3 {
        let y = if side == 0 { -half } else { half };
        centres[k] + DVec3::new(cs * r, y, sn * r)
    };
    let rim_point = |k: usize, side: usize, angle: f64| on_rim(k, side, angle.sin_cos());
    let step = std::f64::consts::TAU / RIM_POINTS as f64;
    // The rim points' sines and cosines, once for the eight rims (the same angles).
    let ring: [(f64, f64); RIM_POINTS] = std::array::from_fn(|i| (i as f64 * step).sin_cos());
    for k in 0..4 {
        s.rim.clear();
        for side in 0..2 {
            for &sc in &ring {
                let p = cam_from_gear.point(on_rim(k, side, sc));
                s.rim.push(camera.project_cam(p)?);
            }
        }
        hull_indices(&s.rim, &mut s.order, &mut s.hull);
        s.hulls[k].clear();
        s.hulls[k].extend(s.hull.iter().map(|&i| s.rim[i]));
        s.boxes[k] = s.hulls[k].iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        s.hull_ids[k].clear();
        s.hull_ids[k].extend_from_slice(&s.hull);
    }
    s.samples.clear();
    let (w, h) = (camera.width_px as f64, camera.height_px as f64);
    for k in 0..4 {
        let ids = &s.hull_ids[k];
        let poly = &s.hulls[k];
        for e in 0..ids.len() {
            let (i, j) = (ids[e], ids[(e + 1) % ids.len()]);
            let (a, b) = (poly[e], poly[(e + 1) % poly.len()]);
            let d = b - a;
            let len = d.length();
            if len < 1e-9 {
                continue;
            }
            let normal = DVec2::new(d.y, -d.x) / len;
            let n = (len / spacing_px).floor().max(1.0) as usize;
            let (si, ai) = (i / RIM_POINTS, i % RIM_POINTS);
            let (sj, aj) = (j / RIM_POINTS, j % RIM_POINTS);
            for m in 0..n {
                let f = (m as f64 + 0.5) / n as f64;
                // Between neighbours on one rim: on the rim's circle; otherwise (a side
                // line of the cylinder, straight in 3-D): along the segment.
                let p_gear = if si == sj && (ai + 1) % RIM_POINTS == aj {
                    rim_point(k, si, (ai as f64 + f) * step)
                } else if si == sj && (aj + 1) % RIM_POINTS == ai {
                    rim_point(k, si, (ai as f64 - f) * step)
                } else {
                    on_rim(k, si, ring[ai]).lerp(on_rim(k, sj, ring[aj]), f)
                };
                let px = camera.project_cam(cam_from_gear.point(p_gear))?;
                if px.x < 2.0 || px.y < 2.0 || px.x > w - 2.0 || px.y > h - 2.0 {
                    continue;
                }
                let hidden = (0..4).any(|o| {
                    let (lo, hi) = s.boxes[o];
                    o != k
                        && px.x > lo.x - NEIGHBOUR_MARGIN_PX
                        && px.y > lo.y - NEIGHBOUR_MARGIN_PX
                        && px.x < hi.x + NEIGHBOUR_MARGIN_PX
                        && px.y < hi.y + NEIGHBOUR_MARGIN_PX
                        && outside_distance(&s.hulls[o], px) < NEIGHBOUR_MARGIN_PX
                }) || occluders
                    .iter()
                    .any(|oc| oc.covers(px, NEIGHBOUR_MARGIN_PX));
                if !hidden {
                    s.samples.push(Sample {
                        tire: k,
                        p_gear,
                        px,
                        normal,
                    });
                }
            }
        }
    }
    Ok(())
}

/// Bilinear grey level at `p` (pixel centres at +0.5), `None` outside the frame, and
/// `None` with `strayed` set where a partial frame does not hold the pixels.
#[inline]
fn grey_at(frame: &Frame<'_>, p: DVec2, strayed: &mut bool) -> Option<f64> {
    let (x, y) = (p.x - 0.5, p.y - 0.5);
    let (w, h) = (frame.width() as f64, frame.height() as f64);
    if !(x >= 0.0 && y >= 0.0 && x < w - 1.0 && y < h - 1.0) {
        return None;
    }
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (xi, yi) = (x0 as usize, y0 as usize);
    if !frame.holds(xi, yi, 1, 1) {
        *strayed = true;
        return None;
    }
    let g = |dx: usize, dy: usize| frame.gray(xi + dx, yi + dy) as f64;
    let top = g(0, 0) * (1.0 - fx) + g(1, 0) * fx;
    let bottom = g(0, 1) * (1.0 - fx) + g(1, 1) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// Grey level of the pixel holding `p`, `None` outside the frame, and `None` with
/// `strayed` set where a partial frame does not hold it.
#[inline]
fn grey_nearest(frame: &Frame<'_>, p: DVec2, strayed: &mut bool) -> Option<f64> {
    let (w, h) = (frame.width() as f64, frame.height() as f64);
    if !(p.x >= 0.0 && p.y >= 0.0 && p.x < w && p.y < h) {
        return None;
    }
    let (x, y) = (p.x as usize, p.y as usize);
    if !frame.holds(x, y, 0, 0) {
        *strayed = true;
        return None;
    }
    Some(frame.gray(x, y) as f64)
}

/// Whether [`grey_nearest`] reads every point of the segment from `a` to `b` (points
/// `px + normal·k` for integer k between the ends) inside the frame and held by it: both
/// ends inside the frame and one rectangle of the frame's coverage holding the pixel box
/// between them. Each coordinate of `px + normal·k` is monotone in k (IEEE products and
/// sums round monotonically) and so is its pixel (truncation), so the points' pixels lie
/// in that box. `false` (the careful reading) when either end is outside or not finite.
#[inline]
fn segment_held(frame: &Frame<'_>, a: DVec2, b: DVec2) -> bool {
    let (w, h) = (frame.width() as f64, frame.height() as f64);
    let inside = |p: DVec2| p.x >= 0.0 && p.y >= 0.0 && p.x < w && p.y < h;
    if !(inside(a) && inside(b)) {
        return false;
    }
    let (ax, ay, bx, by) = (a.x as usize, a.y as usize, b.x as usize, b.y as usize);
    let (x0, y0) = (ax.min(bx), ay.min(by));
    frame.holds(x0, y0, ax.max(bx) - x0, ay.max(by) - y0)
}

/// Signed distance along `normal` from `px` to the nearest dark-to-bright edge within
/// `search` pixels, or `None`. The profile is read a pixel at a time (nearest pixel);
/// the crossing found is then measured on bilinear samples around it, against the level
/// halfway between the grey just inside and just outside it.
fn find_edge(
    frame: &Frame<'_>,
    px: DVec2,
    normal: DVec2,
    search: f64,
    min_contrast: f64,
    profile: &mut Vec<f64>,
    strayed: &mut bool,
) -> Option<f64> {
    let m = search.ceil().max(2.0) as i64;
    profile.clear();
    if segment_held(frame, px + normal * -m as f64, px + normal * m as f64) {
        // Every pixel between two held ends is held: read them without the checks.
        for k in -m..=m {
            let p = px + normal * k as f64;
            profile.push(frame.gray(p.x as usize, p.y as usize) as f64);
        }
    } else {
        for k in -m..=m {
            profile.push(grey_nearest(frame, px + normal * k as f64, strayed)?);
        }
    }
    find_edge_from_profile(frame, px, normal, m, min_contrast, profile, strayed)
}

/// [`find_edge`] once its profile (the nearest pixels' grey at `px + normal·k`,
/// k = −m..=m) is read.
fn find_edge_from_profile(
    frame: &Frame<'_>,
    px: DVec2,
    normal: DVec2,
    m: i64,
    min_contrast: f64,
    profile: &[f64],
    strayed: &mut bool,
) -> Option<f64> {
    let g = profile;
    let (lo, hi) = g
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    if hi - lo < min_contrast {
        return None;
    }
    let level = 0.5 * (lo + hi);
    let mut best: Option<usize> = None;
    for k in 0..g.len() - 1 {
        if g[k] < level
            && g[k + 1] >= level
            && best.is_none_or(|b| (k as i64 - m).abs() < (b as i64 - m).abs())
        {
            best = Some(k);
        }
    }
    let k = best?;
    // The grey just either side of this edge sets its level.
    let (a, b) = (k.saturating_sub(3), (k + 5).min(g.len()));
    let dark = g[a..=k].iter().copied().fold(f64::INFINITY, f64::min);
    let bright = g[k + 1..b]
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    if bright - dark < 0.5 * min_contrast {
        return None;
    }
    let level = 0.5 * (dark + bright);
    // Bilinear samples at k - 1 .. k + 2 (offsets from px, pixels).
    let t0 = (k as i64 - m - 1) as f64;
    let mut fine = [0.0; 4];
    for (j, v) in fine.iter_mut().enumerate() {
        *v = grey_at(frame, px + normal * (t0 + j as f64), strayed)?;
    }
    let mut found: Option<f64> = None;
    for j in 0..3 {
        if fine[j] < level && fine[j + 1] >= level {
            let t = t0 + j as f64 + (level - fine[j]) / (fine[j + 1] - fine[j]);
            if found.is_none_or(|f: f64| (t - (t0 + 1.5)).abs() < (f - (t0 + 1.5)).abs()) {
                found = Some(t);
            }
        }
    }
    found
}

/// Solves the symmetric positive system `a·x = b` (6×6) by Gaussian elimination with
/// partial pivoting; `None` when singular.
fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Option<[f64; 6]> {
    for c in 0..6 {
        let p = (c..6).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        let pivot = a[c];
        for r in c + 1..6 {
            let f = a[r][c] / pivot[c];
            for (v, p) in a[r].iter_mut().zip(&pivot).skip(c) {
                *v -= f * p;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 6];
    for c in (0..6).rev() {
        let s: f64 = (c + 1..6).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Finite-difference steps of the parameters (mm, degrees).
const H: [f64; 6] = [1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3];

/// Residuals (signed, pixels; `None` where no edge) and the Jacobian rows of the samples.
fn measure(
    frame: &Frame<'_>,
    camera: &Camera,
    cam_from_nav: &CamFromNav,
    q: &Params,
    (search, min_contrast): (f64, f64),
    s: &mut FitScratch,
    rows: &mut Vec<(Option<f64>, [f64; 6])>,
) -> Result<()> {
    let perturbed: [CamFromGear; 6] = std::array::from_fn(|j| {
        let mut qj = *q;
        qj[j] += H[j];
        cam_from_gear(cam_from_nav, &qj)
    });
    rows.clear();
    for smp in &s.samples {
        // The edge lies at px + r·n: residual r = -(distance found).
        let found = find_edge(
            frame,
            smp.px,
            smp.normal,
            search,
            min_contrast,
            &mut s.profile,
            &mut s.strayed,
        );
        let mut moved = [0.0; 6];
        for (j, cam_from_gear) in perturbed.iter().enumerate() {
            let pj = camera.project_cam(cam_from_gear.point(smp.p_gear))?;
            moved[j] = smp.normal.dot(pj - smp.px);
        }
        // The six divisions apart from the projections: vector divisions.
        let jac: [f64; 6] = std::array::from_fn(|j| moved[j] / H[j]);
        rows.push((found.map(|d| -d), jac));
    }
    if s.strayed {
        // A partial frame lacks pixels this pose's outline needs.
        return Err(Error::FrameIncomplete);
    }
    Ok(())
}

/// The pixels [`fit`] from `start` with a first search of `search_px` reads while its
/// outline moves less than `slack_px` on the image: each tire's silhouette box at `start`,
/// grown by the search, the bilinear reach around an edge (3 px) and the slack, clipped to
/// the image. A fit that moves further reads outside them, which a partial frame
/// covering only these reports ([`Error::FrameIncomplete`]); so the region is a guess that
/// saves work, never one that changes a result.
pub fn read_region(
    camera: &Camera,
    gear: &GearGeometry,
    start: &GearPose,
    search_px: f64,
    slack_px: f64,
) -> Result<Vec<PixelRect>> {
    if !start.is_finite() {
        return Err(Error::NonFinite("the starting pose"));
    }
    let mut s = FitScratch::default();
    let cam_from_nav = camera.cam_from_nav_transform();
    outline_samples(
        camera,
        gear,
        &cam_from_nav,
        &params(start),
        5.0,
        &[],
        &mut s,
    )?;
    let margin = search_px.ceil().max(2.0) + 3.0 + slack_px.max(0.0);
    Ok(s.boxes
        .iter()
        .filter_map(|(lo, hi)| {
            PixelRect::around(
                lo.to_array(),
                hi.to_array(),
                margin,
                camera.width_px,
                camera.height_px,
            )
        })
        .collect())
}

/// Fits the pose to the frame's tire outlines, starting from `start`.
pub fn fit(
    frame: &Frame<'_>,
    camera: &Camera,
    gear: &GearGeometry,
    start: &GearPose,
    occluders: &[Occluder],
    opts: &FitOptions,
    s: &mut FitScratch,
) -> Result<PoseFit> {
    if !start.is_finite() {
        return Err(Error::NonFinite("the starting pose"));
    }
    let cam_from_nav = camera.cam_from_nav_transform();
    let mut q = params(start);
    let mut search = opts.search_px.max(2.0);
    s.strayed = false;
    let mut rows = Vec::new();
    let mut iterations = 0;
    for _ in 0..opts.max_iterations {
        outline_samples(
            camera,
            gear,
            &cam_from_nav,
            &q,
            opts.spacing_px,
            occluders,
            s,
        )?;
        measure(
            frame,
            camera,
            &cam_from_nav,
            &q,
            (search, opts.min_contrast),
            s,
            &mut rows,
        )?;
        let mut found: Vec<f64> = rows.iter().filter_map(|r| r.0.map(f64::abs)).collect();
        if found.len() < 12 {
            break;
        }
        found.sort_by(f64::total_cmp);
        let sigma = (1.4826 * found[found.len() / 2]).clamp(0.3, search);
        // Tukey's constant, at least 4 px: the many samples that already sit on their
        // edges must not make the few that carry a direction's error (the tire sides for
        // Y and yaw) look like outliers.
        let c = (4.685 * sigma).max(4.0);
        let mut a = [[0.0; 6]; 6];
        let mut b = [0.0; 6];
        for (r, jac) in &rows {
            let Some(r) = *r else { continue };
            let u = r / c;
            if u.abs() >= 1.0 {
                continue;
            }
            let w = (1.0 - u * u).powi(2);
            for i in 0..6 {
                b[i] -= w * jac[i] * r;
                for j in 0..6 {
                    a[i][j] += w * jac[i] * jac[j];
                }
            }
        }
        for (i, row) in a.iter_mut().enumerate() {
            row[i] += 1e-9 * row[i].max(1e-6);
        }
        let Some(dq) = solve6(a, b) else { break };
        // No step beyond the search range's worth of motion.
        for (v, d) in q.iter_mut().zip(dq) {
            *v += d.clamp(-20.0, 20.0);
        }
        iterations += 1;
        // Shrink the search only once nearly every sample finds its edge: a side whose
        // edge lies beyond the range finds nothing, and the rest would fit without it.
        let found_fraction = found.len() as f64 / rows.len().max(1) as f64;
        if found_fraction > 0.9 {
            search = (4.0 * sigma + 3.0).clamp(4.0_f64.min(search), search);
        }
        // Converged once a step moves the pose by less than a hundredth of a millimetre
        // and of a degree.
        let small =
            dq[..3].iter().all(|d| d.abs() < 1e-2) && dq[3..].iter().all(|d| d.abs() < 1e-2);
        if small {
            break;
        }
    }
    // The verdict at the final pose, on a short search.
    outline_samples(
        camera,
        gear,
        &cam_from_nav,
        &q,
        opts.spacing_px,
        occluders,
        s,
    )?;
    measure(
        frame,
        camera,
        &cam_from_nav,
        &q,
        (INLIER_PX.max(3.0), opts.min_contrast),
        s,
        &mut rows,
    )?;
    let mut tire_samples = [0usize; 4];
    let mut tire_inliers = [0usize; 4];
    let (mut sum2, mut inliers) = (0.0, 0usize);
    let mut a = [[0.0; 6]; 6];
    for (smp, (r, jac)) in s.samples.iter().zip(&rows) {
        tire_samples[smp.tire] += 1;
        let Some(r) = *r else { continue };
        if r.abs() > INLIER_PX {
            continue;
        }
        tire_inliers[smp.tire] += 1;
        inliers += 1;
        sum2 += r * r;
        for i in 0..6 {
            for j in 0..6 {
                a[i][j] += jac[i] * jac[j];
            }
        }
    }
    let rms = if inliers > 0 {
        (sum2 / inliers as f64).sqrt()
    } else {
        f64::INFINITY
    };
    let var = if inliers > 6 {
        sum2 / (inliers - 6) as f64
    } else {
        f64::INFINITY
    };
    let diag: [f64; 6] = std::array::from_fn(|j| {
        let mut e = [0.0; 6];
        e[j] = 1.0;
        solve6(a, e).map_or(f64::INFINITY, |x| (var * x[j]).max(0.0).sqrt())
    });
    let pose = pose_of(&q);
    Ok(PoseFit {
        pose,
        rms_px: rms,
        samples: s.samples.len(),
        inliers,
        tire_samples,
        tire_inliers,
        std: PoseStd {
            position_mm: [diag[0], diag[1], diag[2]],
            roll_deg: diag[3],
            pitch_deg: diag[4],
            yaw_deg: diag[5],
        },
        iterations,
    })
}

#[cfg(test)]
mod tests;
