//! Camera effects applied to rendered frames on the CPU, each off by default and each
//! random one seeded (ChaCha8): motion blur (the mean of sub-frames over the exposure, the
//! caller renders them), Brown-Conrady lens distortion, defocus blur, exposure and gain,
//! and Gaussian pixel noise. Order: sub-frame mean → distortion → defocus → exposure·gain →
//! noise → 8-bit rounding, the order light meets a real camera's lens and sensor.
//!
//! # Distortion
//!
//! The GPU renders the ideal pinhole image. The distorted frame's pixel p_d shows what the
//! ideal image holds at p_u = K·undistort(K⁻¹·p_d) (bilinear), with the controller's own
//! [`controller::camera::Distortion::undistort`]; so a point whose ideal projection is p_u
//! appears at K·distort(K⁻¹·p_u), which is exactly [`Camera::project_cam`], and the
//! controller's undistortion inverts it. The map is computed once per camera. Pixels whose
//! source lies outside the ideal image (barrel distortion's corners) take the nearest
//! edge pixel, i.e. the background.

use controller::camera::Camera;
use glam::DVec2;
use image::RgbaImage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

pub use crate::config::CameraEffects;

use super::error::RenderError;

/// The lens map of one camera: for each output pixel, its source in the ideal image.
#[derive(Debug, Clone)]
struct LensMap {
    camera: Camera,
    /// Source (x, y) in ideal-image pixel coordinates (pixel centres at +0.5), per pixel.
    source: Vec<[f32; 2]>,
}

impl LensMap {
    fn new(camera: &Camera) -> Result<Self, RenderError> {
        let (w, h) = (camera.width_px, camera.height_px);
        let mut source = Vec::with_capacity(w as usize * h as usize);
        for j in 0..h {
            for i in 0..w {
                let pd = DVec2::new(
                    (f64::from(i) + 0.5 - camera.cx_px) / camera.fx_px,
                    (f64::from(j) + 0.5 - camera.cy_px) / camera.fy_px,
                );
                let pu = camera
                    .distortion
                    .undistort(pd)
                    .ok_or_else(|| RenderError::BadEffect {
                        field: "camera.distortion".into(),
                        reason: format!(
                            "not invertible at pixel ({i}, {j}): the coefficients fold the image"
                        ),
                    })?;
                source.push([
                    (camera.fx_px * pu.x + camera.cx_px) as f32,
                    (camera.fy_px * pu.y + camera.cy_px) as f32,
                ]);
            }
        }
        Ok(Self {
            camera: *camera,
            source,
        })
    }
}

/// Applies [`CameraEffects`] to rendered frames of one camera.
#[derive(Debug, Clone, Default)]
pub struct EffectsProcessor {
    lens: Option<LensMap>,
}

/// A linear RGB float image, row-major.
struct Planes {
    w: usize,
    h: usize,
    rgb: Vec<[f32; 3]>,
}

impl EffectsProcessor {
    /// A processor (its lens map is built on the first distorted frame).
    pub fn new() -> Self {
        Self::default()
    }

    /// The lens map of `camera`, built once per camera.
    fn lens_for(&mut self, camera: &Camera) -> Result<&LensMap, RenderError> {
        match &mut self.lens {
            Some(l) if l.camera == *camera => {}
            slot => *slot = Some(LensMap::new(camera)?),
        }
        self.lens.as_ref().ok_or(RenderError::NonFinite("lens map"))
    }

    /// The frame `camera` takes: the mean of `subframes` (ideal pinhole renders, the
    /// same size), through the effects, with noise drawn from `seed`. With every effect off
    /// and no distortion a single sub-frame is returned unchanged.
    pub fn apply(
        &mut self,
        subframes: &[RgbaImage],
        camera: &Camera,
        effects: &CameraEffects,
        seed: u64,
    ) -> Result<RgbaImage, RenderError> {
        let first = subframes
            .first()
            .ok_or(RenderError::NonFinite("frame list (empty)"))?;
        let (w, h) = first.dimensions();
        if (w, h) != (camera.width_px, camera.height_px)
            || subframes.iter().any(|f| f.dimensions() != (w, h))
        {
            return Err(RenderError::SizeMismatch {
                camera_w: camera.width_px,
                camera_h: camera.height_px,
                target_w: w,
                target_h: h,
            });
        }
        let distorted = !camera.distortion.is_none();
        if subframes.len() == 1 && !distorted && effects.is_identity() {
            return Ok(first.clone());
        }
        // Mean of the sub-frames.
        let n = subframes.len() as f32;
        let mut p = Planes {
            w: w as usize,
            h: h as usize,
            rgb: vec![[0.0; 3]; w as usize * h as usize],
        };
        if subframes.len() == 1 {
            // One sub-frame: its values as they are (x / 1 is x, bit for bit).
            for (acc, px) in p.rgb.iter_mut().zip(first.pixels()) {
                *acc = [f32::from(px[0]), f32::from(px[1]), f32::from(px[2])];
            }
        } else {
            for f in subframes {
                for (acc, px) in p.rgb.iter_mut().zip(f.pixels()) {
                    for c in 0..3 {
                        acc[c] += f32::from(px[c]) / n;
                    }
                }
            }
        }
        if distorted {
            p = remap(&p, &self.lens_for(camera)?.source);
        }
        if effects.defocus_sigma_px > 0.0 {
            gaussian_blur(&mut p, effects.defocus_sigma_px);
        }
        let scale = (effects.exposure * effects.gain) as f32;
        if scale != 1.0 {
            for v in &mut p.rgb {
                for c in v.iter_mut() {
                    *c *= scale;
                }
            }
        }
        if effects.pixel_sigma > 0.0 {
            let normal = Normal::new(0.0, effects.pixel_sigma)
                .map_err(|_| RenderError::NonFinite("pixel noise σ"))?;
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            for v in &mut p.rgb {
                for c in v.iter_mut() {
                    *c += normal.sample(&mut rng) as f32;
                }
            }
        }
        let mut out = RgbaImage::new(w, h);
        for (o, v) in out.pixels_mut().zip(&p.rgb) {
            *o = image::Rgba([to_u8(v[0]), to_u8(v[1]), to_u8(v[2]), 255]);
        }
        Ok(out)
    }
}

/// `x.round().clamp(0.0, 255.0) as u8`, bit for bit, without libm's `roundf` (a call
/// per channel that was 8 % of a randomized batch's time): truncation, then the half
/// away from zero. Exact for every f32: beyond ±2^31 the cast saturates, as the clamp
/// would; NaN gives 0 both ways.
#[inline(always)]
fn to_u8(x: f32) -> u8 {
    let t = x as i32;
    let frac = x - t as f32;
    let r = if frac >= 0.5 {
        t.saturating_add(1)
    } else if frac <= -0.5 {
        t.saturating_sub(1)
    } else {
        t
    };
    r.clamp(0, 255) as u8
}

impl EffectsProcessor {
    /// `labels` (an ideal pinhole label pass) through `camera`'s lens distortion, each
    /// pixel taking its source's nearest pixel (labels are never blended).
    pub fn distort_labels(
        &mut self,
        labels: &RgbaImage,
        camera: &Camera,
    ) -> Result<RgbaImage, RenderError> {
        if camera.distortion.is_none() {
            return Ok(labels.clone());
        }
        let lens = self.lens_for(camera)?;
        let (w, h) = labels.dimensions();
        let mut out = RgbaImage::new(w, h);
        for (o, s) in out.pixels_mut().zip(&lens.source) {
            let x = (s[0] - 0.5).round().clamp(0.0, (w - 1) as f32) as u32;
            let y = (s[1] - 0.5).round().clamp(0.0, (h - 1) as f32) as u32;
            *o = *labels.get_pixel(x, y);
        }
        Ok(out)
    }
}

/// Bilinear resampling at `source` (pixel-centre coordinates), clamped to the edges.
fn remap(p: &Planes, source: &[[f32; 2]]) -> Planes {
    let (w, h) = (p.w, p.h);
    let at = |x: usize, y: usize| p.rgb[y * w + x];
    let rgb = source
        .iter()
        .map(|s| {
            let x = (s[0] - 0.5).clamp(0.0, (w - 1) as f32);
            let y = (s[1] - 0.5).clamp(0.0, (h - 1) as f32);
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = (x - x0 as f32, y - y0 as f32);
            let (a, b, c, d) = (at(x0, y0), at(x1, y0), at(x0, y1), at(x1, y1));
            std::array::from_fn(|k| {
                (a[k] * (1.0 - fx) + b[k] * fx) * (1.0 - fy) + (c[k] * (1.0 - fx) + d[k] * fx) * fy
            })
        })
        .collect();
    Planes { w, h, rgb }
}

/// Separable Gaussian blur of σ pixels (kernel ±3σ), edges clamped.
fn gaussian_blur(p: &mut Planes, sigma: f64) {
    let r = (3.0 * sigma).ceil().max(1.0) as isize;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32)
        .collect();
    let sum: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= sum);
    let (w, h) = (p.w as isize, p.h as isize);
    let pass = |src: &[[f32; 3]], horizontal: bool| -> Vec<[f32; 3]> {
        let mut dst = vec![[0.0f32; 3]; src.len()];
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0.0f32; 3];
                for (t, &kv) in k.iter().enumerate() {
                    let o = t as isize - r;
                    let (sx, sy) = if horizontal {
                        ((x + o).clamp(0, w - 1), y)
                    } else {
                        (x, (y + o).clamp(0, h - 1))
                    };
                    let s = src[(sy * w + sx) as usize];
                    for c in 0..3 {
                        acc[c] += kv * s[c];
                    }
                }
                dst[(y * w + x) as usize] = acc;
            }
        }
        dst
    };
    let tmp = pass(&p.rgb, true);
    p.rgb = pass(&tmp, false);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn to_u8_is_round_then_clamp_bit_for_bit() {
        let reference = |x: f32| x.round().clamp(0.0, 255.0) as u8;
        let mut specials = vec![
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN,
            -0.0,
            0.0,
            0.5,
            -0.5,
            0.49999997,
            254.5,
            255.49998,
            255.5,
            2147483600.0,
            -2147483600.0,
            3.0e9,
        ];
        // Every f32 from -300 to 600 in steps of 1/64 (ties included), and a sweep of
        // bit patterns over the whole range.
        specials.extend((-19_200..38_400).map(|k| k as f32 / 64.0));
        specials.extend((0..200_000u32).map(|k| f32::from_bits(k.wrapping_mul(21_475))));
        for x in specials {
            assert_eq!(to_u8(x), reference(x), "{x:e} ({:#x})", x.to_bits());
        }
    }
    use controller::camera::Distortion;

    fn cam(w: u32, h: u32) -> Camera {
        Camera {
            width_px: w,
            height_px: h,
            fx_px: 100.0,
            fy_px: 100.0,
            cx_px: f64::from(w) / 2.0,
            cy_px: f64::from(h) / 2.0,
            ..Camera::default()
        }
    }

    fn grey(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> RgbaImage {
        RgbaImage::from_fn(w, h, |x, y| {
            let g = f(x, y);
            image::Rgba([g, g, g, 255])
        })
    }

    #[test]
    fn all_off_is_the_identity() {
        let img = grey(16, 12, |x, y| (x * 7 + y * 3) as u8);
        let out = EffectsProcessor::new()
            .apply(
                std::slice::from_ref(&img),
                &cam(16, 12),
                &CameraEffects::default(),
                1,
            )
            .unwrap();
        assert_eq!(out, img);
    }

    #[test]
    fn noise_is_seeded_and_has_its_sigma() {
        let img = grey(200, 100, |_, _| 128);
        let fx = CameraEffects {
            pixel_sigma: 5.0,
            ..Default::default()
        };
        let mut p = EffectsProcessor::new();
        let a = p
            .apply(std::slice::from_ref(&img), &cam(200, 100), &fx, 7)
            .unwrap();
        let b = p
            .apply(std::slice::from_ref(&img), &cam(200, 100), &fx, 7)
            .unwrap();
        let c = p
            .apply(std::slice::from_ref(&img), &cam(200, 100), &fx, 8)
            .unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let vals: Vec<f64> = a.pixels().map(|p| f64::from(p[0]) - 128.0).collect();
        let mean = vals.iter().sum::<f64>() / vals.len() as f64;
        let sd = (vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vals.len() as f64).sqrt();
        assert!(mean.abs() < 0.2, "mean {mean}");
        assert!((sd - 5.0).abs() < 0.2, "σ {sd}");
    }

    #[test]
    fn exposure_and_gain_scale_and_clip() {
        let img = grey(8, 8, |x, _| if x < 4 { 100 } else { 200 });
        let fx = CameraEffects {
            exposure: 1.5,
            gain: 1.0,
            ..Default::default()
        };
        let out = EffectsProcessor::new()
            .apply(std::slice::from_ref(&img), &cam(8, 8), &fx, 1)
            .unwrap();
        assert_eq!(out.get_pixel(0, 0)[0], 150);
        assert_eq!(out.get_pixel(7, 0)[0], 255);
    }

    #[test]
    fn defocus_keeps_the_mean_and_spreads_an_edge() {
        let img = grey(64, 8, |x, _| if x < 32 { 0 } else { 240 });
        let fx = CameraEffects {
            defocus_sigma_px: 2.0,
            ..Default::default()
        };
        let out = EffectsProcessor::new()
            .apply(std::slice::from_ref(&img), &cam(64, 8), &fx, 1)
            .unwrap();
        let row: Vec<u8> = (0..64).map(|x| out.get_pixel(x, 4)[0]).collect();
        assert_eq!(row[0], 0);
        assert_eq!(row[63], 240);
        assert!(row[30] > 10 && row[30] < 120, "{row:?}");
        assert!(row[33] > 120 && row[33] < 230, "{row:?}");
        let mean_in: f64 = img.pixels().map(|p| f64::from(p[0])).sum::<f64>();
        let mean_out: f64 = out.pixels().map(|p| f64::from(p[0])).sum::<f64>();
        assert!((mean_in - mean_out).abs() / mean_in < 0.01);
    }

    #[test]
    fn motion_blur_is_the_mean_of_subframes() {
        let a = grey(4, 4, |_, _| 0);
        let b = grey(4, 4, |_, _| 200);
        let fx = CameraEffects {
            exposure_time_s: 0.01,
            ..Default::default()
        };
        assert_eq!(fx.subframe_offsets_s().len(), 5);
        let out = EffectsProcessor::new()
            .apply(&[a, b], &cam(4, 4), &fx, 1)
            .unwrap();
        assert_eq!(out.get_pixel(1, 1)[0], 100);
    }

    #[test]
    fn distortion_moves_a_dot_to_where_the_camera_model_projects_it() {
        // A dark dot at the ideal projection of a point; after distortion, its centroid
        // must be where `project_cam` (with distortion) puts the point.
        let mut c = cam(240, 200);
        c.distortion = Distortion {
            k1: -0.25,
            k2: 0.05,
            p1: 0.002,
            p2: -0.001,
            k3: 0.0,
        };
        let ideal_cam = Camera {
            distortion: Distortion::default(),
            ..c
        };
        let p = glam::DVec3::new(0.6, -0.45, 1.0);
        let u = ideal_cam.project_cam(p).unwrap();
        let img = grey(240, 200, |x, y| {
            let d = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5) - u;
            if d.length() < 4.0 { 0 } else { 255 }
        });
        let out = EffectsProcessor::new()
            .apply(std::slice::from_ref(&img), &c, &CameraEffects::default(), 1)
            .unwrap();
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for (x, y, px) in out.enumerate_pixels() {
            let wgt = 255.0 - f64::from(px[0]);
            sx += wgt * (f64::from(x) + 0.5);
            sy += wgt * (f64::from(y) + 0.5);
            sw += wgt;
        }
        let centroid = DVec2::new(sx / sw, sy / sw);
        let expected = c.project_cam(p).unwrap();
        assert!(
            (centroid - expected).length() < 0.25,
            "dot at {centroid:?}, model {expected:?}, ideal {u:?}"
        );
        assert!(
            (expected - u).length() > 5.0,
            "the test needs a visible shift"
        );
    }

    #[test]
    fn bad_values_are_named() {
        let e = CameraEffects {
            gain: -1.0,
            ..Default::default()
        }
        .validate("noise")
        .unwrap_err();
        assert!(e.to_string().contains("noise.gain"), "{e}");
    }
}
