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
    pub fn draw(&self, camera: &Camera, gear: &GearGeometry, pose: &GearPose) -> Result<RgbaImage> {
        let (w, h) = (camera.width_px, camera.height_px);
        let bg = self.background;
        let mut img = RgbaImage::from_pixel(w, h, Rgba([bg, bg, bg, 255]));
        let rot = pose.nav_from_gear();
        let n = self.supersample.max(1);
        let mut coverage = vec![0.0f64; (w * h) as usize];
        // `Camera::pixel_to_nav_ray`'s rotation, made once (its sine and cosine of the
        // elevation), not once a ray: the same rays bit for bit.
        let nav_from_cam = camera.nav_from_cam();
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
                            let d = inv * (nav_from_cam * camera.pixel_to_cam_ray(px)?);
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
                let v = (bg as f64 * (1.0 - c) + self.tire as f64 * c).round() as u8;
                *p = Rgba([v, v, v, 255]);
            }
        }
        Ok(img)
    }
}

/// Does the ray `o + t·d`, t > 0, hit the solid cylinder x² + z² ≤ r², |y| ≤ half?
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
