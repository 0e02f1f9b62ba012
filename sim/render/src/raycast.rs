//! Exact depth by CPU ray casting (datasets' `depth/` images): the solids of a label pass
//! (every collider and piston rod as the GPU draws it, unit cylinders and cubes under a
//! model → camera transform) intersected analytically with the ray through a pixel.
//!
//! A ray leaves the camera centre along (x, y, 1) in the camera frame (OpenCV axes, mm),
//! (x, y) the pixel's undistorted normalized coordinates, so the ray parameter of a hit
//! is its depth z (BOP's depth: the z coordinate, not the range).

use controller::camera::Camera;
use controller::vision::PixelRect;
use glam::{DMat3, DMat4, DVec3};

/// The unit shape of a [`Solid`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolidShape {
    /// Radius 1 about the local y axis, y ∈ [−½, ½].
    Cylinder,
    /// |x|, |y|, |z| ≤ ½.
    Cube,
}

/// One solid of a label pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solid {
    /// The unit shape.
    pub shape: SolidShape,
    /// Camera frame → unit-shape frame (the inverse of the model matrix's linear part).
    inv: DMat3,
    /// The camera centre in the unit-shape frame.
    origin: DVec3,
    /// Model → camera frame.
    pub model: DMat4,
    /// The tire (`TireId::ALL` order) this solid is, if any.
    pub tire: Option<usize>,
    /// The centre of a sphere holding the solid, camera frame, mm.
    centre: DVec3,
    /// That sphere's radius squared, mm² (a ray missing the sphere misses the solid).
    radius_sq: f64,
}

impl Solid {
    /// A solid from its model → camera transform; `None` when the transform is singular.
    pub fn new(shape: SolidShape, model: &DMat4, tire: Option<usize>) -> Option<Self> {
        let a = DMat3::from_mat4(*model);
        if a.determinant().abs() < 1e-12 {
            return None;
        }
        let inv = a.inverse();
        let origin = -(inv * model.w_axis.truncate());
        // Every point of the unit shape is Σ u_i·column_i with |u_x|, |u_z| ≤ ½ (cube) or
        // u_x² + u_z² ≤ 1 (cylinder) and |u_y| ≤ ½: its distance from the centre is at
        // most the sum of the columns' lengths so weighted; when the columns are
        // orthogonal (a rotation and a scale, as every model here), its square is at most
        // Σ u_i²·|column_i|², the corner's (cube) or the rim's (cylinder).
        let (cx, cy, cz) = (a.x_axis.length(), a.y_axis.length(), a.z_axis.length());
        let orthogonal = [
            (a.x_axis, a.y_axis, cx * cy),
            (a.y_axis, a.z_axis, cy * cz),
            (a.x_axis, a.z_axis, cx * cz),
        ]
        .iter()
        .all(|(u, v, n)| u.dot(*v).abs() <= 1e-12 * n);
        let radius = match (shape, orthogonal) {
            (SolidShape::Cube, false) => 0.5 * (cx + cy + cz),
            (SolidShape::Cylinder, false) => cx + 0.5 * cy + cz,
            (SolidShape::Cube, true) => 0.5 * (cx * cx + cy * cy + cz * cz).sqrt(),
            (SolidShape::Cylinder, true) => (cx.max(cz).powi(2) + 0.25 * cy * cy).sqrt(),
        } * (1.0 + 1e-6);
        origin.is_finite().then_some(Self {
            shape,
            inv,
            origin,
            model: *model,
            tire,
            centre: model.w_axis.truncate(),
            radius_sq: radius * radius,
        })
    }

    /// Whether the ray along `dir` passes within the solid's bounding sphere.
    fn may_hit(&self, dir: DVec3) -> bool {
        let c = self.centre;
        let along = c.dot(dir);
        let dd = dir.length_squared();
        // The sphere wholly behind the camera.
        if along < 0.0 && c.length_squared() > self.radius_sq {
            return false;
        }
        // Squared distance from the centre to the ray's line.
        c.length_squared() - along * along / dd <= self.radius_sq
    }

    /// Depth (mm) where the ray along `dir` (camera frame, z = 1) enters the solid, if it
    /// does in front of the camera.
    pub fn hit(&self, dir: DVec3) -> Option<f64> {
        if !self.may_hit(dir) {
            return None;
        }
        self.hit_exact(dir)
    }

    /// [`Self::hit`] of the ray along (x, y, 1) for a cylinder, as a value (+∞: no hit)
    /// computed without a branch, so that a loop of it over many rays vectorises: the
    /// same IEEE operations on the same values as [`Self::may_hit`] and
    /// [`Self::hit_exact`] (every outcome they return early on is computed and selected
    /// instead), hence the same depth bit for bit.
    #[inline(always)]
    fn cylinder_hit_z1(&self, x: f64, y: f64) -> f64 {
        let dir = DVec3::new(x, y, 1.0);
        // `may_hit`.
        let c = self.centre;
        let along = c.dot(dir);
        let dd = dir.length_squared();
        let behind = along < 0.0 && c.length_squared() > self.radius_sq;
        let near = c.length_squared() - along * along / dd <= self.radius_sq;
        // `hit_exact`: the slab in y, then the side.
        let d = self.inv * dir;
        let o = self.origin;
        let flat_y = d.y.abs() < 1e-300;
        let (sa, sb) = ((-0.5 - o.y) / d.y, (0.5 - o.y) / d.y);
        let slab = !flat_y || o.y.abs() <= 0.5;
        let lo = if flat_y {
            f64::NEG_INFINITY
        } else {
            f64::NEG_INFINITY.max(sa.min(sb))
        };
        let hi = if flat_y {
            f64::INFINITY
        } else {
            f64::INFINITY.min(sa.max(sb))
        };
        let a = d.x * d.x + d.z * d.z;
        let b = o.x * d.x + o.z * d.z;
        let cc = o.x * o.x + o.z * o.z - 1.0;
        let axial = a < 1e-300;
        let disc = b * b - a * cc;
        let q = disc.sqrt();
        let side = if axial {
            cc <= 0.0 || cc.is_nan()
        } else {
            disc >= 0.0 || disc.is_nan()
        };
        let (lo, hi) = if axial {
            (lo, hi)
        } else {
            (lo.max((-b - q) / a), hi.min((-b + q) / a))
        };
        let hit = !behind && near && slab && side && lo <= hi && lo > 0.0 && lo.is_finite();
        if hit { lo } else { f64::INFINITY }
    }

    /// [`Self::hit`] without the bounding-sphere test.
    fn hit_exact(&self, dir: DVec3) -> Option<f64> {
        let d = self.inv * dir;
        let o = self.origin;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut slab = |o: f64, d: f64| -> bool {
            if d.abs() < 1e-300 {
                return o.abs() <= 0.5;
            }
            let (a, b) = ((-0.5 - o) / d, (0.5 - o) / d);
            lo = lo.max(a.min(b));
            hi = hi.min(a.max(b));
            true
        };
        match self.shape {
            SolidShape::Cube => {
                if !(slab(o.x, d.x) && slab(o.y, d.y) && slab(o.z, d.z)) {
                    return None;
                }
            }
            SolidShape::Cylinder => {
                if !slab(o.y, d.y) {
                    return None;
                }
                // (ox + s dx)² + (oz + s dz)² = 1.
                let a = d.x * d.x + d.z * d.z;
                let b = o.x * d.x + o.z * d.z;
                let c = o.x * o.x + o.z * o.z - 1.0;
                if a < 1e-300 {
                    if c > 0.0 {
                        return None;
                    }
                } else {
                    let disc = b * b - a * c;
                    if disc < 0.0 {
                        return None;
                    }
                    let q = disc.sqrt();
                    lo = lo.max((-b - q) / a);
                    hi = hi.min((-b + q) / a);
                }
            }
        }
        (lo <= hi && lo > 0.0 && lo.is_finite()).then_some(lo)
    }
}

/// Solids with, for each, the directions (x, y, 1) whose rays can meet it: a box in x
/// and y holding every line through the camera centre that meets the solid's bounding
/// sphere (unbounded when the sphere reaches the camera's z = 0 plane). [`Self::nearest`]
/// casts only against the solids whose box holds the ray and is [`nearest`] exactly: a
/// ray outside a box misses the sphere, which [`Solid::hit`] tests first.
#[derive(Debug, Clone)]
pub struct Culled<'a> {
    solids: &'a [Solid],
    /// [x_lo, x_hi, y_lo, y_hi] per solid.
    boxes: Vec<[f64; 4]>,
}

impl<'a> Culled<'a> {
    /// The boxes of `solids`.
    pub fn new(solids: &'a [Solid]) -> Self {
        let boxes = solids
            .iter()
            .map(|s| {
                let r2 = s.radius_sq;
                let c = s.centre;
                // Lines x = t·z (y free) meeting the disc of the sphere's shadow in the
                // x-z plane: (c_x − t c_z)² ≤ r² (1 + t²); likewise in y.
                let range = |a: f64| -> [f64; 2] {
                    let den = c.z * c.z - r2;
                    let disc = a * a + c.z * c.z - r2;
                    if c.z <= 0.0 || den <= 0.0 || disc < 0.0 {
                        return [f64::NEG_INFINITY, f64::INFINITY];
                    }
                    let (mid, half) = (a * c.z / den, r2.sqrt() * disc.sqrt() / den);
                    let slack = 1e-9 * (1.0 + mid.abs() + half);
                    [mid - half - slack, mid + half + slack]
                };
                let (x, y) = (range(c.x), range(c.y));
                let sphere = if [x, y].iter().flatten().all(|v| !v.is_nan()) {
                    [x[0], x[1], y[0], y[1]]
                } else {
                    [
                        f64::NEG_INFINITY,
                        f64::INFINITY,
                        f64::NEG_INFINITY,
                        f64::INFINITY,
                    ]
                };
                // Both boxes hold every direction meeting the solid: their overlap does.
                match shape_box(s) {
                    Some(b) => [
                        sphere[0].max(b[0]),
                        sphere[1].min(b[1]),
                        sphere[2].max(b[2]),
                        sphere[3].min(b[3]),
                    ],
                    None => sphere,
                }
            })
            .collect();
        Self { solids, boxes }
    }

    /// [`nearest`] among the solids for the ray along `dir` (z = 1).
    pub fn nearest(&self, dir: DVec3) -> Option<(f64, Option<usize>)> {
        self.nearest_among(0..self.solids.len(), dir)
    }

    /// Into `out`, in order, the solids whose box holds the rays (x, y, 1) of this `y`
    /// (any x): [`Self::nearest_of`] them is [`Self::nearest`] for such a ray, as a ray
    /// outside a solid's box does not meet it.
    pub fn row(&self, y: f64, out: &mut Vec<usize>) {
        out.clear();
        out.extend(
            self.boxes
                .iter()
                .enumerate()
                .filter(|(_, b)| y >= b[2] && y <= b[3])
                .map(|(k, _)| k),
        );
    }

    /// Into `zs`, for each x of `xs`, the depth of [`Self::nearest_of`] `candidates` for
    /// the ray (x, y, 1), bit for bit (+∞ where it is `None`): the rays of one image row
    /// of a pinhole camera, cast together (over the cylinders in loops that vectorise).
    pub fn nearest_z_of_row(&self, candidates: &[usize], y: f64, xs: &[f64], zs: &mut [f64]) {
        let zs = &mut zs[..xs.len()];
        zs.fill(f64::INFINITY);
        for &k in candidates {
            let (s, b) = (&self.solids[k], self.boxes[k]);
            if !(y >= b[2] && y <= b[3]) {
                continue;
            }
            match s.shape {
                SolidShape::Cylinder => {
                    for (z, &x) in zs.iter_mut().zip(xs) {
                        let h = s.cylinder_hit_z1(x, y);
                        let inside = x >= b[0] && x <= b[1];
                        *z = if inside && h < *z { h } else { *z };
                    }
                }
                SolidShape::Cube => {
                    for (z, &x) in zs.iter_mut().zip(xs) {
                        if x >= b[0]
                            && x <= b[1]
                            && let Some(h) = s.hit(DVec3::new(x, y, 1.0))
                            && h < *z
                        {
                            *z = h;
                        }
                    }
                }
            }
        }
    }

    /// [`Self::nearest`] among the solids `candidates` (indices, in order) alone.
    #[inline]
    pub fn nearest_of(&self, candidates: &[usize], dir: DVec3) -> Option<(f64, Option<usize>)> {
        self.nearest_among(candidates.iter().copied(), dir)
    }

    #[inline]
    fn nearest_among(
        &self,
        candidates: impl Iterator<Item = usize>,
        dir: DVec3,
    ) -> Option<(f64, Option<usize>)> {
        let (x, y) = (dir.x / dir.z, dir.y / dir.z);
        let mut best: Option<(f64, Option<usize>)> = None;
        for k in candidates {
            let (s, b) = (&self.solids[k], &self.boxes[k]);
            if !(x >= b[0] && x <= b[1] && y >= b[2] && y <= b[3]) {
                continue;
            }
            if let Some(z) = s.hit(dir)
                && best.is_none_or(|(b, _)| z < b)
            {
                best = Some((z, s.tire));
            }
        }
        best
    }
}

/// The box [x_lo, x_hi, y_lo, y_hi] of the directions (x, y, 1) of the rays meeting
/// solid `s`, from its shape: a cube's is its corners' projections', a cylinder's its
/// two rims' (each an ellipse in the image, whose extremes are solved for; the
/// cylinder's silhouette is their hull), with a relative slack of 10⁻⁹ for rounding.
/// `None` (no bound) when part of the solid lies at or behind the camera's z = 0 plane.
fn shape_box(s: &Solid) -> Option<[f64; 4]> {
    let m = s.model;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let mut add = |p: DVec3| {
        let (x, y) = (p.x / p.z, p.y / p.z);
        lo = [lo[0].min(x), lo[1].min(y)];
        hi = [hi[0].max(x), hi[1].max(y)];
    };
    match s.shape {
        SolidShape::Cube => {
            for k in 0..8 {
                let u = DVec3::new(
                    if k & 1 == 0 { -0.5 } else { 0.5 },
                    if k & 2 == 0 { -0.5 } else { 0.5 },
                    if k & 4 == 0 { -0.5 } else { 0.5 },
                );
                let p = m.transform_point3(u);
                if p.z.is_nan() || p.z <= 0.0 {
                    return None;
                }
                add(p);
            }
        }
        SolidShape::Cylinder => {
            let (u, v) = (m.x_axis.truncate(), m.z_axis.truncate());
            for y in [-0.5, 0.5] {
                let c = m.transform_point3(DVec3::new(0.0, y, 0.0));
                let near = c.z - u.z.hypot(v.z);
                if near.is_nan() || near <= 0.0 {
                    return None;
                }
                let at = |t: f64| c + u * t.cos() + v * t.sin();
                // d/dθ of (P_a / P_z) is 0 where A cos θ + B sin θ + D = 0 (a = x, y).
                for (ca, ua, va) in [(c.x, u.x, v.x), (c.y, u.y, v.y)] {
                    let a = va * c.z - ca * v.z;
                    let b = ca * u.z - ua * c.z;
                    let d = va * u.z - ua * v.z;
                    let r = a.hypot(b);
                    if r.is_nan() || r <= 0.0 {
                        return None;
                    }
                    let (t0, dt) = (b.atan2(a), (-d / r).clamp(-1.0, 1.0).acos());
                    add(at(t0 + dt));
                    add(at(t0 - dt));
                }
                // The ends of the rim's axes too (inside the true extremes).
                for t in [0.0, 1.0, 2.0, 3.0] {
                    add(at(t * std::f64::consts::FRAC_PI_2));
                }
            }
        }
    }
    let slack = |v: f64| 1e-9 * (1.0 + v.abs());
    let b = [
        lo[0] - slack(lo[0]),
        hi[0] + slack(hi[0]),
        lo[1] - slack(lo[1]),
        hi[1] + slack(hi[1]),
    ];
    b.iter().all(|v| v.is_finite()).then_some(b)
}

/// Rim samples per tire in [`tire_region`].
const RIM_SAMPLES: u32 = 128;

/// The pixels of `camera`'s pinhole image (its intrinsics, no lens distortion: what the
/// renderer draws) where a tire among `solids` can be drawn: the box of the projections
/// of the tires' rims (a cylinder's silhouette is the hull of its two rims), grown by
/// 3 px and 0.2 % of its size (the rim's samples are a polygon inside the projected
/// circle, which bulges past a chord by far less than that), clipped to the image. A rectangle
/// of no pixels when no tire is in view; `None` (the whole frame) when a tire reaches
/// within the near plane `near_mm` or a projection is not finite.
pub fn tire_region(solids: &[Solid], camera: &Camera, near_mm: f64) -> Option<PixelRect> {
    let (w, h) = (camera.width_px, camera.height_px);
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for s in solids.iter().filter(|s| s.tire.is_some()) {
        for i in 0..RIM_SAMPLES {
            let (sn, cs) =
                (std::f64::consts::TAU * f64::from(i) / f64::from(RIM_SAMPLES)).sin_cos();
            for y in [-0.5, 0.5] {
                let p = s.model.transform_point3(DVec3::new(cs, y, sn));
                if !(p.is_finite() && p.z >= near_mm) {
                    return None;
                }
                let u = camera.fx_px * p.x / p.z + camera.cx_px;
                let v = camera.fy_px * p.y / p.z + camera.cy_px;
                if !(u.is_finite() && v.is_finite()) {
                    return None;
                }
                lo = [lo[0].min(u), lo[1].min(v)];
                hi = [hi[0].max(u), hi[1].max(v)];
            }
        }
    }
    let none = PixelRect {
        x0: 0,
        y0: 0,
        x1: 0,
        y1: 0,
    };
    if lo[0] > hi[0] {
        return Some(none);
    }
    let margin = 3.0 + 0.002 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
    // The box is in continuous coordinates (pixel centres at +0.5): pixel x holds
    // x..x + 1.
    Some(PixelRect::around(lo, hi, margin, w, h).unwrap_or(none))
}

/// The nearest hit of the ray along `dir` among `solids`: (depth mm, the solid's tire).
pub fn nearest(solids: &[Solid], dir: DVec3) -> Option<(f64, Option<usize>)> {
    let mut best: Option<(f64, Option<usize>)> = None;
    for s in solids {
        if let Some(z) = s.hit(dir)
            && best.is_none_or(|(b, _)| z < b)
        {
            best = Some((z, s.tire));
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bounding-sphere test never drops a hit: over rotated, scaled, offset solids and
    /// rays across the view, `hit` equals the exact intersection bit for bit.
    #[test]
    fn the_bounding_sphere_never_drops_a_hit() {
        let mut hits = 0;
        for k in 0..200u32 {
            let f = f64::from(k);
            let rot = glam::DQuat::from_euler(
                glam::EulerRot::ZYX,
                0.37 * f,
                0.21 * f + 0.1,
                0.13 * f - 0.4,
            );
            let scale = DVec3::new(
                5.0 + (f * 0.7) % 60.0,
                3.0 + (f * 1.3) % 90.0,
                4.0 + (f * 0.9) % 40.0,
            );
            let at = DVec3::new(
                (f * 7.0) % 200.0 - 100.0,
                (f * 11.0) % 160.0 - 80.0,
                150.0 + (f * 13.0) % 600.0,
            );
            let m = DMat4::from_scale_rotation_translation(scale, rot, at);
            for shape in [SolidShape::Cube, SolidShape::Cylinder] {
                let solid = Solid::new(shape, &m, None).expect("solid");
                for i in -20..=20 {
                    for j in -20..=20 {
                        let dir = DVec3::new(f64::from(i) * 0.02, f64::from(j) * 0.02, 1.0);
                        let exact = solid.hit_exact(dir);
                        assert_eq!(solid.hit(dir), exact, "solid {k} {shape:?} ray {dir}");
                        hits += usize::from(exact.is_some());
                    }
                }
            }
        }
        assert!(
            hits > 10_000,
            "{hits} hits: the test should meet the solids"
        );
    }

    /// Casting only against the solids whose direction box holds the ray gives the
    /// nearest hit of all, bit for bit: solids in front, beside, behind and around the
    /// camera, rays across and beyond the view.
    #[test]
    fn culling_by_direction_boxes_changes_no_hit() {
        let mut solids = Vec::new();
        for k in 0..60u32 {
            let f = f64::from(k);
            let rot = glam::DQuat::from_euler(glam::EulerRot::ZYX, 0.7 * f, 0.3 * f, 0.11 * f);
            let scale = DVec3::new(
                5.0 + (f * 3.7) % 80.0,
                3.0 + (f * 1.9) % 60.0,
                4.0 + (f * 2.3) % 70.0,
            );
            // Some straddle or lie behind the camera's plane, one holds the camera.
            let at = DVec3::new(
                (f * 37.0) % 600.0 - 300.0,
                (f * 23.0) % 500.0 - 250.0,
                (f * 41.0) % 900.0 - 150.0,
            );
            let at = if k == 7 { DVec3::ZERO } else { at };
            let m = DMat4::from_scale_rotation_translation(scale, rot, at);
            let shape = if k % 2 == 0 {
                SolidShape::Cube
            } else {
                SolidShape::Cylinder
            };
            solids.push(
                Solid::new(shape, &m, (k % 5 == 0).then_some(k as usize % 4)).expect("solid"),
            );
        }
        let culled = Culled::new(&solids);
        // Rays grazing each solid: through points of its rims or corners, nudged in and
        // out by a part in 10⁸.
        for s in &solids {
            for k in 0..64 {
                let t = std::f64::consts::TAU * f64::from(k) / 64.0;
                for y in [-0.5, 0.5] {
                    let p = match s.shape {
                        SolidShape::Cylinder => {
                            s.model.transform_point3(DVec3::new(t.cos(), y, t.sin()))
                        }
                        SolidShape::Cube => s.model.transform_point3(DVec3::new(
                            0.5 * t.cos().signum(),
                            y,
                            0.5 * t.sin().signum(),
                        )),
                    };
                    if p.z <= 0.0 {
                        continue;
                    }
                    let centre = s.model.w_axis.truncate();
                    for nudge in [-1e-8, 0.0, 1e-8] {
                        let q = p + (p - centre) * nudge;
                        let dir = DVec3::new(q.x / q.z, q.y / q.z, 1.0);
                        assert_eq!(
                            culled.nearest(dir),
                            nearest(&solids, dir),
                            "grazing ray {dir}"
                        );
                        // The branch-free cylinder hit, bit for bit.
                        if s.shape == SolidShape::Cylinder {
                            for t in &solids {
                                let one = t.hit(dir).unwrap_or(f64::INFINITY);
                                if t.shape == SolidShape::Cylinder {
                                    assert_eq!(
                                        t.cylinder_hit_z1(dir.x, dir.y).to_bits(),
                                        one.to_bits(),
                                        "grazing ray {dir}, branch-free"
                                    );
                                }
                            }
                        }
                        // Among the solids of the ray's row alone, likewise.
                        let mut row = Vec::new();
                        culled.row(dir.y, &mut row);
                        assert_eq!(
                            culled.nearest_of(&row, dir),
                            nearest(&solids, dir),
                            "grazing ray {dir} among its row's solids"
                        );
                    }
                }
            }
        }
        let mut hits = 0;
        let mut row = Vec::new();
        let xs: Vec<f64> = (-60..=60).map(|i| f64::from(i) * 0.021).collect();
        let mut zs = vec![0.0; xs.len()];
        for j in -50..=50 {
            let y = f64::from(j) * 0.019;
            culled.row(y, &mut row);
            assert!(row.len() < solids.len(), "a row leaves solids out");
            // The row's rays cast together: the same depths, bit for bit.
            culled.nearest_z_of_row(&row, y, &xs, &mut zs);
            for (&x, &z) in xs.iter().zip(&zs) {
                let one = nearest(&solids, DVec3::new(x, y, 1.0)).map(|(z, _)| z);
                assert_eq!(
                    z.to_bits(),
                    one.unwrap_or(f64::INFINITY).to_bits(),
                    "ray ({x}, {y}, 1) cast with its row"
                );
            }
            for i in -60..=60 {
                let dir = DVec3::new(f64::from(i) * 0.021, y, 1.0);
                let all = nearest(&solids, dir);
                assert_eq!(culled.nearest(dir), all, "ray {dir}");
                assert_eq!(culled.nearest_of(&row, dir), all, "ray {dir} of its row");
                hits += usize::from(all.is_some());
            }
        }
        assert!(
            hits > 2000,
            "{hits} rays hit: the test should meet the solids"
        );
    }

    #[test]
    fn hits_a_cylinder_side_and_cap_and_a_cube() {
        // A cylinder of radius 30 and width 20 along the camera's x axis at z = 500: the
        // axis ray meets its side at z = 470.
        let scale = DMat3::from_diagonal(DVec3::new(30.0, 20.0, 30.0));
        let rot = DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
        let m = DMat4::from_cols(
            (rot * scale).x_axis.extend(0.0),
            (rot * scale).y_axis.extend(0.0),
            (rot * scale).z_axis.extend(0.0),
            DVec3::new(0.0, 0.0, 500.0).extend(1.0),
        );
        let c = Solid::new(SolidShape::Cylinder, &m, Some(2)).expect("solid");
        let z = c.hit(DVec3::new(0.0, 0.0, 1.0)).expect("hit");
        assert!((z - 470.0).abs() < 1e-9, "{z}");
        // Off the axis by y = 15 mm at the surface: z = 500 − √(30² − 15²).
        let z = c.hit(DVec3::new(0.0, 15.0 / 474.0, 1.0)).expect("hit");
        let y = 15.0 / 474.0 * z;
        assert!((y * y + (z - 500.0).powi(2) - 900.0).abs() < 1e-6);
        assert!(c.hit(DVec3::new(0.0, 0.1, 1.0)).is_none());
        // A cylinder looked at along its axis: the cap at z = 490.
        let m2 = DMat4::from_cols(
            DVec3::new(30.0, 0.0, 0.0).extend(0.0),
            DVec3::new(0.0, 0.0, 20.0).extend(0.0),
            DVec3::new(0.0, -30.0, 0.0).extend(0.0),
            DVec3::new(0.0, 0.0, 500.0).extend(1.0),
        );
        let cap = Solid::new(SolidShape::Cylinder, &m2, None).expect("solid");
        let z = cap.hit(DVec3::new(0.01, 0.0, 1.0)).expect("hit");
        assert!((z - 490.0).abs() < 1e-9, "{z}");
        let cube = Solid::new(
            SolidShape::Cube,
            &DMat4::from_scale_rotation_translation(
                glam::DVec3::splat(100.0),
                glam::DQuat::IDENTITY,
                DVec3::new(0.0, 0.0, 300.0),
            ),
            None,
        )
        .expect("solid");
        let (z, tire) = nearest(&[c, cube], DVec3::new(0.0, 0.0, 1.0)).expect("hit");
        assert!((z - 250.0).abs() < 1e-9 && tire.is_none());
        // The branch-free cast gives the same, bit for bit, on the rays above, along the
        // cap's axis (no side term: a = 0), across the first cylinder's axis (its slab
        // term 0: d_y = 0), and on misses.
        for solid in [c, cap] {
            for (x, y) in [
                (0.0, 0.0),
                (0.0, 15.0 / 474.0),
                (0.0, 0.1),
                (0.01, 0.0),
                (0.05, 0.0),
                (0.5, 0.0),
                (-0.02, 0.03),
            ] {
                let one = solid.hit(DVec3::new(x, y, 1.0)).unwrap_or(f64::INFINITY);
                assert_eq!(
                    solid.cylinder_hit_z1(x, y).to_bits(),
                    one.to_bits(),
                    "ray ({x}, {y}, 1)"
                );
            }
        }
    }
}
