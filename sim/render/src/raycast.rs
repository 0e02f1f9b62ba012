//! Exact depth by CPU ray casting (datasets' `depth/` images): the solids of a label pass
//! (every collider and piston rod as the GPU draws it, unit cylinders and cubes under a
//! model → camera transform) intersected analytically with the ray through a pixel.
//!
//! A ray leaves the camera centre along (x, y, 1) in the camera frame (OpenCV axes, mm),
//! (x, y) the pixel's undistorted normalized coordinates, so the ray parameter of a hit
//! is its depth z (BOP's depth: the z coordinate, not the range).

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
        origin.is_finite().then_some(Self {
            shape,
            inv,
            origin,
            model: *model,
            tire,
        })
    }

    /// Depth (mm) where the ray along `dir` (camera frame, z = 1) enters the solid, if it
    /// does in front of the camera.
    pub fn hit(&self, dir: DVec3) -> Option<f64> {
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
    }
}
