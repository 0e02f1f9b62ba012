//! Synthetic tire frames for tests and examples: an anti-aliased CPU ray caster of the four
//! tires (solid cylinders of the gear's radius and width) in front of a bright ceiling.
//! It is not the simulator's renderer (that is wgpu, in `sim`); it exists so that the
//! controller's vision can be checked against exact ground truth without one.

use glam::{DVec2, DVec3};
use image::{Rgba, RgbaImage};

use crate::camera::Camera;
use crate::error::Result;
use crate::gear::{GearGeometry, GearPose};

/// What to draw and how.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticFrame {
    /// Grey level of the ceiling.
    pub background: u8,
    /// Grey level of the rubber.
    pub tire: u8,
    /// Rays per pixel side (the pixel is sampled `n × n` times).
    pub supersample: u32,
}

impl Default for SyntheticFrame {
    fn default() -> Self {
        Self {
            background: 225,
            tire: 35,
            supersample: 4,
        }
    }
}

impl SyntheticFrame {
    /// Draws the gear at `pose` as seen by `camera`.
    ///
    /// Each tire's box of pixels is cast a row of rays at a time: the rays' x terms are
    /// made once a tire and their y terms once a row, and without lens distortion a row's
    /// rays are one loop without branches. Only the boxes' union is covered (not a
    /// coverage value for every pixel of the frame). Each ray is the same IEEE operations
    /// in the same order as one ray alone (`Camera::pixel_to_cam_ray`, the two rotations)
    /// and [`hits_cylinder`] answers as the test with early returns did, so the frame is
    /// the same bit for bit (a test below checks it against the ray-by-ray caster). Four rays in AVX lanes were
    /// no faster on a Zen 2 core (its divider and root take as long a lane), so the loop
    /// is scalar.
    pub fn draw(&self, camera: &Camera, gear: &GearGeometry, pose: &GearPose) -> Result<RgbaImage> {
        let (w, h) = (camera.width_px, camera.height_px);
        let bg = self.background;
        let mut img = RgbaImage::from_pixel(w, h, Rgba([bg, bg, bg, 255]));
        let rot = pose.nav_from_gear();
        let n = self.supersample.max(1);
        // `Camera::pixel_to_nav_ray`'s rotation, made once (its sine and cosine of the
        // elevation), not once a ray: the same rays bit for bit.
        let nav_from_cam = camera.nav_from_cam();
        let inv = rot.transpose();
        let mut boxes = Vec::with_capacity(4);
        for centre in gear.tire_centres() {
            let c = pose.to_nav(centre);
            // Bounding box from the rims' projections.
            let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
            for sign in [-1.0, 1.0] {
                for i in 0..64 {
                    let t = std::f64::consts::TAU * i as f64 / 64.0;
                    let p = c
                        + rot.y_axis * (sign * 0.5 * gear.tire_width_mm)
                        + (rot.x_axis * t.cos() + rot.z_axis * t.sin())
                            * gear.tire_radius_mm
                            * 1.02;
                    let px = camera.project_nav(p)?;
                    lo = lo.min(px);
                    hi = hi.max(px);
                }
            }
            let x0 = (lo.x.floor() as i64 - 2).clamp(0, w as i64) as u32;
            let y0 = (lo.y.floor() as i64 - 2).clamp(0, h as i64) as u32;
            let x1 = (hi.x.ceil() as i64 + 2).clamp(0, w as i64) as u32;
            let y1 = (hi.y.ceil() as i64 + 2).clamp(0, h as i64) as u32;
            // Ray origin (the camera) in the tire's frame: axle along y.
            boxes.push(([x0, y0, x1, y1], inv * (-c)));
        }
        // The coverage of the boxes' union alone (the rest stays background).
        let ux0 = boxes.iter().map(|b| b.0[0]).min().unwrap_or(0);
        let uy0 = boxes.iter().map(|b| b.0[1]).min().unwrap_or(0);
        let ux1 = boxes.iter().map(|b| b.0[2]).max().unwrap_or(0).max(ux0);
        let uy1 = boxes.iter().map(|b| b.0[3]).max().unwrap_or(0).max(uy0);
        let uw = (ux1 - ux0) as usize;
        let mut coverage = vec![0.0f64; uw * (uy1 - uy0) as usize];
        // The sub-pixel offsets, as `(s + 0.5) / n` of each ray.
        let offsets: Vec<f64> = (0..n).map(|s| (s as f64 + 0.5) / n as f64).collect();
        let cyl = Cylinder {
            r: gear.tire_radius_mm,
            half: 0.5 * gear.tire_width_mm,
        };
        let rays = Rays {
            camera,
            nav_from_cam,
            inv,
        };
        let mut pdx = Vec::new();
        let mut pxs = Vec::new();
        let mut hit = Vec::new();
        let mut hits = Vec::new();
        for ([x0, y0, x1, y1], o) in boxes {
            let bw = (x1 - x0) as usize;
            // Each column's ray x term, `Camera::pixel_to_cam_ray`'s (px.x − cx) / fx.
            pdx.clear();
            pxs.clear();
            for x in x0..x1 {
                for off in &offsets {
                    let px = x as f64 + off;
                    if !px.is_finite() {
                        return Err(crate::error::Error::NonFinite("pixel coordinates"));
                    }
                    pxs.push(px);
                    pdx.push((px - camera.cx_px) / camera.fx_px);
                }
            }
            hit.resize(pdx.len(), false);
            for y in y0..y1 {
                hits.clear();
                hits.resize(bw, 0u32);
                for off in &offsets {
                    let py = y as f64 + off;
                    rays.cast_row(&pxs, &pdx, py, o, cyl, &mut hit)?;
                    for (count, row) in hits.iter_mut().zip(hit.chunks_exact(n as usize)) {
                        *count += row.iter().map(|&b| u32::from(b)).sum::<u32>();
                    }
                }
                let at = (y - uy0) as usize * uw + (x0 - ux0) as usize;
                for (cov, &k) in coverage[at..at + bw].iter_mut().zip(&hits) {
                    *cov = (*cov + k as f64 / (n * n) as f64).min(1.0);
                }
            }
        }
        if uw > 0 {
            for (dy, row) in coverage.chunks_exact(uw).enumerate() {
                for (dx, &c) in row.iter().enumerate() {
                    if c > 0.0 {
                        let v = (bg as f64 * (1.0 - c) + self.tire as f64 * c).round() as u8;
                        img.put_pixel(ux0 + dx as u32, uy0 + dy as u32, Rgba([v, v, v, 255]));
                    }
                }
            }
        }
        Ok(img)
    }
}

/// A tire's solid cylinder: x² + z² ≤ r², |y| ≤ half.
#[derive(Debug, Clone, Copy)]
struct Cylinder {
    r: f64,
    half: f64,
}

/// What turns a pixel into a ray in a tire's frame.
struct Rays<'a> {
    camera: &'a Camera,
    nav_from_cam: glam::DMat3,
    inv: glam::DMat3,
}

impl Rays<'_> {
    /// `hit[j]`: whether the ray of the pixel point (`pxs[j]`, `py`), whose x term is
    /// `pdx[j]`, from `o` hits `cyl`.
    #[allow(clippy::too_many_arguments)]
    fn cast_row(
        &self,
        pxs: &[f64],
        pdx: &[f64],
        py: f64,
        o: DVec3,
        cyl: Cylinder,
        hit: &mut [bool],
    ) -> Result<()> {
        let cam = self.camera;
        if !py.is_finite() {
            return Err(crate::error::Error::NonFinite("pixel coordinates"));
        }
        let pdy = (py - cam.cy_px) / cam.fy_px;
        if cam.distortion.is_none() {
            for (b, &x) in hit.iter_mut().zip(pdx) {
                *b = hits_cylinder(o, self.pinhole_ray(x, pdy), cyl.r, cyl.half);
            }
        } else {
            for ((b, &x), &px) in hit.iter_mut().zip(pdx).zip(pxs) {
                let p = cam
                    .distortion
                    .undistort(DVec2::new(x, pdy))
                    .ok_or(crate::error::Error::Undistortion { x: px, y: py })?;
                *b = hits_cylinder(o, self.pinhole_ray(p.x, p.y), cyl.r, cyl.half);
            }
        }
        Ok(())
    }

    /// The ray, tire frame, of the pinhole pixel point whose ray terms are (x, y):
    /// `Camera::pixel_to_cam_ray`'s normalisation, then the two rotations.
    #[inline(always)]
    fn pinhole_ray(&self, x: f64, y: f64) -> DVec3 {
        self.inv * (self.nav_from_cam * DVec3::new(x, y, 1.0).normalize())
    }
}

/// Does the ray `o + t·d`, t > 0, hit the solid cylinder x² + z² ≤ r², |y| ≤ half?
/// Written without branches (5-10 % faster than with early returns in the start frame's
/// bench): every quantity computed, the cases chosen by selects; where a case's quantity
/// is used it is the same value from the same operations as in the branching form the
/// tests keep, so the answer is the same.
#[inline(always)]
fn hits_cylinder(o: DVec3, d: DVec3, r: f64, half: f64) -> bool {
    let a = d.x * d.x + d.z * d.z;
    let b = 2.0 * (o.x * d.x + o.z * d.z);
    let c = o.x * o.x + o.z * o.z - r * r;
    let along = a < 1e-15;
    let disc = b * b - 4.0 * a * c;
    let s = disc.sqrt();
    let t0 = if along {
        f64::NEG_INFINITY
    } else {
        (-b - s) / (2.0 * a)
    };
    let t1 = if along {
        f64::INFINITY
    } else {
        (-b + s) / (2.0 * a)
    };
    let miss_round = if along { c > 0.0 } else { disc < 0.0 };
    let flat = d.y.abs() < 1e-15;
    let p = (-half - o.y) / d.y;
    let q = (half - o.y) / d.y;
    let s0 = if flat { f64::NEG_INFINITY } else { p.min(q) };
    let s1 = if flat { f64::INFINITY } else { p.max(q) };
    let miss_flat = flat & (o.y.abs() > half);
    let (lo, hi) = (t0.max(s0), t1.min(s1));
    !miss_round & !miss_flat & (lo < hi) & (hi > 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Distortion;
    use glam::dvec3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The caster's cylinder test as it was, with early returns: the oracle's. Does the ray `o + t·d`, t > 0, hit the solid cylinder x² + z² ≤ r², |y| ≤ half?
    fn hits_cylinder(o: DVec3, d: DVec3, r: f64, half: f64) -> bool {
        // Interval inside the infinite cylinder.
        let a = d.x * d.x + d.z * d.z;
        let b = 2.0 * (o.x * d.x + o.z * d.z);
        let c = o.x * o.x + o.z * o.z - r * r;
        let (t0, t1) = if a < 1e-15 {
            if c > 0.0 {
                return false;
            }
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            let disc = b * b - 4.0 * a * c;
            if disc < 0.0 {
                return false;
            }
            let s = disc.sqrt();
            ((-b - s) / (2.0 * a), (-b + s) / (2.0 * a))
        };
        // Interval inside the slab |y| ≤ half.
        let (s0, s1) = if d.y.abs() < 1e-15 {
            if o.y.abs() > half {
                return false;
            }
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            let (p, q) = ((-half - o.y) / d.y, (half - o.y) / d.y);
            (p.min(q), p.max(q))
        };
        let (lo, hi) = (t0.max(s0), t1.min(s1));
        lo < hi && hi > 0.0
    }

    /// The caster as it was, one ray at a time through `Camera::pixel_to_cam_ray`: the
    /// oracle of `draw`.
    fn draw_ray_by_ray(
        f: &SyntheticFrame,
        camera: &Camera,
        gear: &GearGeometry,
        pose: &GearPose,
    ) -> RgbaImage {
        let (w, h) = (camera.width_px, camera.height_px);
        let bg = f.background;
        let mut img = RgbaImage::from_pixel(w, h, Rgba([bg, bg, bg, 255]));
        let rot = pose.nav_from_gear();
        let n = f.supersample.max(1);
        let mut coverage = vec![0.0f64; (w * h) as usize];
        for centre in gear.tire_centres() {
            let c = pose.to_nav(centre);
            let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
            for sign in [-1.0, 1.0] {
                for i in 0..64 {
                    let t = std::f64::consts::TAU * i as f64 / 64.0;
                    let p = c
                        + rot.y_axis * (sign * 0.5 * gear.tire_width_mm)
                        + (rot.x_axis * t.cos() + rot.z_axis * t.sin())
                            * gear.tire_radius_mm
                            * 1.02;
                    let px = camera.project_nav(p).unwrap();
                    lo = lo.min(px);
                    hi = hi.max(px);
                }
            }
            let x0 = (lo.x.floor() as i64 - 2).clamp(0, w as i64) as u32;
            let y0 = (lo.y.floor() as i64 - 2).clamp(0, h as i64) as u32;
            let x1 = (hi.x.ceil() as i64 + 2).clamp(0, w as i64) as u32;
            let y1 = (hi.y.ceil() as i64 + 2).clamp(0, h as i64) as u32;
            let inv = rot.transpose();
            let o = inv * (-c);
            for y in y0..y1 {
                for x in x0..x1 {
                    let mut hits = 0u32;
                    for sy in 0..n {
                        for sx in 0..n {
                            let px = DVec2::new(
                                x as f64 + (sx as f64 + 0.5) / n as f64,
                                y as f64 + (sy as f64 + 0.5) / n as f64,
                            );
                            let d = inv * camera.pixel_to_nav_ray(px).unwrap();
                            hits += u32::from(hits_cylinder(
                                o,
                                d,
                                gear.tire_radius_mm,
                                0.5 * gear.tire_width_mm,
                            ));
                        }
                    }
                    let k = (y * w + x) as usize;
                    coverage[k] = (coverage[k] + hits as f64 / (n * n) as f64).min(1.0);
                }
            }
        }
        for (k, p) in img.pixels_mut().enumerate() {
            let c = coverage[k];
            if c > 0.0 {
                let v = (bg as f64 * (1.0 - c) + f.tire as f64 * c).round() as u8;
                *p = Rgba([v, v, v, 255]);
            }
        }
        img
    }

    fn random_pose(rng: &mut ChaCha8Rng) -> GearPose {
        GearPose {
            position_mm: dvec3(
                rng.random_range(300.0..650.0),
                rng.random_range(-120.0..120.0),
                rng.random_range(-200.0..-60.0),
            ),
            roll_deg: rng.random_range(-8.0..8.0),
            pitch_deg: rng.random_range(-8.0..8.0),
            yaw_deg: rng.random_range(-12.0..12.0),
        }
    }

    #[test]
    fn frames_are_the_ray_by_ray_casters_bit_for_bit() {
        let gear = GearGeometry::default();
        let cam = Camera::default();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut tire_pixels = 0usize;
        for k in 0..12 {
            let pose = random_pose(&mut rng);
            let f = SyntheticFrame {
                supersample: 1 + k % 4,
                ..Default::default()
            };
            let fast = f.draw(&cam, &gear, &pose).unwrap();
            let slow = draw_ray_by_ray(&f, &cam, &gear, &pose);
            assert!(
                fast == slow,
                "pose {k} ({pose:?}), supersample {}",
                f.supersample
            );
            tire_pixels += fast.pixels().filter(|p| p.0[0] != f.background).count();
        }
        // The frames show tires (a comparison of two empty frames would prove nothing).
        assert!(tire_pixels > 12 * 4 * 1000, "{tire_pixels} tire pixels");
    }

    #[test]
    fn frames_through_a_lens_and_cut_by_the_border_are_the_ray_by_ray_casters() {
        let gear = GearGeometry::default();
        let lens = Camera {
            distortion: Distortion {
                k1: -0.25,
                k2: 0.05,
                p1: 0.001,
                p2: -0.001,
                k3: 0.0,
            },
            ..Camera::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for k in 0..2 {
            let pose = random_pose(&mut rng);
            let f = SyntheticFrame {
                supersample: 1 + k,
                ..Default::default()
            };
            let fast = f.draw(&lens, &gear, &pose).unwrap();
            assert!(
                fast == draw_ray_by_ray(&f, &lens, &gear, &pose),
                "lens, pose {k}"
            );
        }
        // Gears off to the right and to the top: boxes clipped by the image border.
        let cam = Camera::default();
        let f = SyntheticFrame::default();
        for (position_mm, border) in [
            (dvec3(400.0, 380.0, -111.2), "right"),
            (dvec3(400.0, 0.0, -420.0), "top"),
        ] {
            let pose = GearPose {
                position_mm,
                ..GearPose::default()
            };
            let fast = f.draw(&cam, &gear, &pose).unwrap();
            let on_border = match border {
                "right" => (0..cam.height_px)
                    .filter(|&y| fast.get_pixel(cam.width_px - 1, y).0[0] != f.background)
                    .count(),
                _ => (0..cam.width_px)
                    .filter(|&x| fast.get_pixel(x, 0).0[0] != f.background)
                    .count(),
            };
            assert!(
                on_border > 50,
                "the gear reaches the {border} border on {on_border} px"
            );
            assert!(
                fast == draw_ray_by_ray(&f, &cam, &gear, &pose),
                "{border} border"
            );
        }
    }
}
