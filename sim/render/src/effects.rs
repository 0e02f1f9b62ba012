//! Camera effects applied to rendered frames on the CPU, each off by default and each
//! random one seeded: motion blur (the mean of sub-frames over the exposure, the
//! caller renders them), Brown-Conrady lens distortion, defocus blur, exposure and gain,
//! and Gaussian pixel noise. Order: sub-frame mean → distortion → defocus → exposure·gain →
//! noise → 8-bit rounding, the order light meets a real camera's lens and sensor.
//!
//! # Noise
//!
//! Pixel i's channel c gets σ·z with z the standard normal sample 3i + c of the frame's
//! counter-based field ([`noise::NoiseField`], seeded by the frame's seed): a pure function
//! of (seed, pixel, channel), independent across pixels and channels, drawn in chunks the
//! compiler vectorises and, for large frames, in parallel on the current rayon pool (a
//! batch's own pool, so it never takes more threads than `--jobs`). It replaced a
//! sequential ChaCha8 stream through `rand_distr`'s ziggurat (same statistics, other
//! values: see the README's performance section).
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
use controller::vision::PixelRect;
use glam::DVec2;
use image::RgbaImage;
use rayon::prelude::*;

pub mod noise;
mod rgb;

use noise::NoiseField;

pub use crate::config::CameraEffects;
pub use rgb::rgb_of;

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

/// A frame through the camera effects: whole (`coverage` `None`) or holding real pixels
/// only inside `coverage` (the rest 0), for a [`controller::vision::Frame::with_coverage`].
#[derive(Debug, Clone)]
pub struct Developed {
    /// The pixels.
    pub image: RgbaImage,
    /// Where they are real; `None`: everywhere.
    pub coverage: Option<Vec<PixelRect>>,
    /// The sub-frames a partial frame came from, to develop the whole frame from later;
    /// `None` for a whole frame. Sub-frames drawn inside the region alone (as
    /// `FrameSource::develop_draws` draws them) hold only the region: the whole frame is
    /// then drawn again from the draw lists.
    pub subframes: Option<Vec<RgbaImage>>,
}

/// Applies [`CameraEffects`] to rendered frames of one camera.
#[derive(Debug, Clone, Default)]
pub struct EffectsProcessor {
    lens: Option<LensMap>,
    /// A partial frame's image handed back ([`Self::recycle`]), every byte 0: the next
    /// partial frame's output.
    spare: Option<RgbaImage>,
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

    /// Takes back the image of a partial frame ([`Developed::coverage`] `rects`), once
    /// read: its pixels inside the rectangles' bounds are set to 0 (those outside are 0
    /// already), and the next partial frame is finished into it, only its region
    /// written (the same image as a fresh one).
    pub fn recycle(&mut self, mut image: RgbaImage, rects: &[PixelRect]) {
        crate::readback::fill_rect(&mut image, Some(PixelRect::bounding(rects)), [0; 4]);
        self.spare = Some(image);
    }

    /// The lens map of `camera`, built once per camera.
    fn lens_for(&mut self, camera: &Camera) -> Result<&LensMap, RenderError> {
        match &mut self.lens {
            Some(l) if l.camera == *camera => {}
            slot => *slot = Some(LensMap::new(camera)?),
        }
        self.lens.as_ref().ok_or(RenderError::NonFinite("lens map"))
    }

    /// [`Self::apply`] taking the sub-frames: with every effect off and no distortion the
    /// single sub-frame is returned as it is, not copied.
    pub fn apply_owned(
        &mut self,
        subframes: Vec<RgbaImage>,
        camera: &Camera,
        effects: &CameraEffects,
        seed: u64,
    ) -> Result<RgbaImage, RenderError> {
        Ok(self
            .apply_owned_in(subframes, camera, effects, seed, None)?
            .image)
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
        Ok(self.develop(subframes, camera, effects, seed, None)?.0)
    }

    /// [`Self::apply_owned`] computing, where it can, only the pixels inside `region`
    /// (a controller's region of interest): each of those exactly as in the whole frame,
    /// the rest 0. Partial where the one-sub-frame, no-lens, no-defocus path applies (a
    /// pixel there depends on its own source pixel alone); else the whole frame. The
    /// coverage says which.
    pub fn apply_owned_in(
        &mut self,
        mut subframes: Vec<RgbaImage>,
        camera: &Camera,
        effects: &CameraEffects,
        seed: u64,
        region: Option<Vec<PixelRect>>,
    ) -> Result<Developed, RenderError> {
        let unchanged = subframes.len() == 1
            && camera.distortion.is_none()
            && effects.is_identity()
            && subframes[0].dimensions() == (camera.width_px, camera.height_px);
        if unchanged {
            return Ok(Developed {
                image: subframes.swap_remove(0),
                coverage: None,
                subframes: None,
            });
        }
        let (image, partial) =
            self.develop(&subframes, camera, effects, seed, region.as_deref())?;
        Ok(if partial {
            Developed {
                image,
                coverage: region,
                subframes: Some(subframes),
            }
        } else {
            Developed {
                image,
                coverage: None,
                subframes: None,
            }
        })
    }

    /// The frame through the effects; `true` when only `region`'s pixels were computed.
    fn develop(
        &mut self,
        subframes: &[RgbaImage],
        camera: &Camera,
        effects: &CameraEffects,
        seed: u64,
        region: Option<&[PixelRect]>,
    ) -> Result<(RgbaImage, bool), RenderError> {
        let (first, w, h) = first_of(subframes, camera)?;
        let distorted = !camera.distortion.is_none();
        if subframes.len() == 1 && !distorted && effects.is_identity() {
            return Ok((first.clone(), false));
        }
        let pixels = w as usize * h as usize;
        let (scale, noise) = finish_params(pixels, effects, seed)?;
        // One sub-frame, no lens and no defocus: exposure·gain, noise and rounding in one
        // pass over the bytes (the same f32 operations, in the same order, as below).
        let defocus = effects.defocus_sigma_px > 0.0;
        if develops_in_part(subframes.len(), camera, effects) {
            let spare = self.spare.take();
            return Ok((
                finish_bytes(first, scale, noise, region, spare),
                region.is_some(),
            ));
        }
        // Mean of the sub-frames.
        let n = subframes.len() as f32;
        let mut p = Planes {
            w: w as usize,
            h: h as usize,
            rgb: vec![[0.0; 3]; pixels],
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
        if defocus {
            gaussian_blur(&mut p, effects.defocus_sigma_px);
        }
        if scale != 1.0 {
            for v in &mut p.rgb {
                for c in v.iter_mut() {
                    *c *= scale;
                }
            }
        }
        if let Some((field, sigma)) = noise {
            add_noise(&mut p.rgb, field, sigma);
        }
        let mut out = RgbaImage::new(w, h);
        for (o, v) in out.pixels_mut().zip(&p.rgb) {
            *o = image::Rgba([to_u8(v[0]), to_u8(v[1]), to_u8(v[2]), 255]);
        }
        Ok((out, false))
    }
}

/// The first of `subframes` and its size, which every sub-frame and the camera's image
/// must have.
fn first_of<'a>(
    subframes: &'a [RgbaImage],
    camera: &Camera,
) -> Result<(&'a RgbaImage, u32, u32), RenderError> {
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
    Ok((first, w, h))
}

/// The 8-bit finish's exposure·gain and noise (its field and σ) for a frame of `pixels`.
fn finish_params(
    pixels: usize,
    effects: &CameraEffects,
    seed: u64,
) -> Result<(f32, Option<(NoiseField, f32)>), RenderError> {
    if 3 * pixels > u32::MAX as usize + 1 {
        return Err(RenderError::NonFinite(
            "frame size (over 2^32 noise samples)",
        ));
    }
    let scale = (effects.exposure * effects.gain) as f32;
    let noise = if effects.pixel_sigma > 0.0 {
        let sigma = effects.pixel_sigma as f32;
        if !sigma.is_finite() {
            return Err(RenderError::NonFinite("pixel noise σ"));
        }
        Some((NoiseField::new(seed), sigma))
    } else {
        None
    };
    Ok((scale, noise))
}

/// Whether [`EffectsProcessor::apply_owned_in`] given a region computes that region's
/// pixels alone, each from its own source pixel: one sub-frame, no lens distortion, no
/// defocus, and some effect on (with none the sub-frame is returned whole, as rendered).
/// Only then is a sub-frame drawn inside the region alone developed as the whole one.
pub fn develops_in_part(subframes: usize, camera: &Camera, effects: &CameraEffects) -> bool {
    let defocus = effects.defocus_sigma_px > 0.0;
    subframes == 1 && camera.distortion.is_none() && !defocus && !effects.is_identity()
}

/// Pixels per chunk of noise: 3 × 512 samples drawn together (6 KB, in L1).
const CHUNK_PX: usize = 512;

/// Chunks of at least this many pixels go to the rayon pool (smaller frames stay on the
/// calling thread).
const PARALLEL_MIN_PX: usize = 1 << 16;

/// `rgb[i][c] += σ·z(3i + c)`.
fn add_noise(rgb: &mut [[f32; 3]], field: NoiseField, sigma: f32) {
    let chunk = |(k, px): (usize, &mut [[f32; 3]])| {
        let mut z = [0.0f32; 3 * CHUNK_PX];
        let z = &mut z[..3 * px.len()];
        field.fill(noise::sample_index(k * CHUNK_PX, 0), z);
        for (v, z) in px.iter_mut().zip(z.chunks_exact(3)) {
            for c in 0..3 {
                v[c] += sigma * z[c];
            }
        }
    };
    if rgb.len() >= PARALLEL_MIN_PX {
        rgb.par_chunks_mut(CHUNK_PX).enumerate().for_each(chunk);
    } else {
        rgb.chunks_mut(CHUNK_PX).enumerate().for_each(chunk);
    }
}

/// Scratch per thread of [`finish_run`]: [`rgb::finish_rgb_run`]'s and a chunk's finished
/// RGB bytes.
type FinishScratch = (rgb::RgbScratch, Vec<u8>);

fn finish_scratch() -> FinishScratch {
    (rgb::rgb_scratch(), vec![0; 3 * CHUNK_PX])
}

/// Pixels `first_px..` (row-major index in the frame) of the finished frame into `o`, from
/// the same pixels `s` of the sub-frame: `to_u8(f32(byte) · scale + σ·z(3i + c))` for the
/// colour channels, alpha 255 (what `to_u8(f32(alpha) · 0 + 255)` is), in chunks of at
/// most [`CHUNK_PX`]: the colour channels finished as RGB bytes in one branch-free loop
/// ([`rgb::finish_rgb_run`], the same operations), then spread to RGBA. A pixel's value
/// depends on its index alone, not on where a run starts.
fn finish_run(
    (sc, t): &mut FinishScratch,
    o: &mut [u8],
    s: &[u8],
    first_px: usize,
    scale: f32,
    noise: Option<(NoiseField, f32)>,
) {
    for (k, (o, s)) in o
        .chunks_mut(4 * CHUNK_PX)
        .zip(s.chunks(4 * CHUNK_PX))
        .enumerate()
    {
        let t = &mut t[..s.len() / 4 * 3];
        rgb::finish_rgb_run(sc, t, s, first_px + k * CHUNK_PX, scale, noise);
        rgb::rgba_of_rgb_into(t, o);
    }
}

/// The 8-bit frame of one sub-frame `src` times `scale` plus the noise (see
/// [`finish_run`]). Multiplying by a scale of 1 and adding no noise leave a value as it
/// is, bit for bit, so this is the planes' path (scale only when not 1, noise only when
/// on) exactly. With `region`, only the pixels inside its rectangles are computed (the
/// rest stay 0), each exactly as in the whole frame. The output is `spare` when given
/// (an image of this size, every byte 0: [`EffectsProcessor::recycle`]).
fn finish_bytes(
    src: &RgbaImage,
    scale: f32,
    noise: Option<(NoiseField, f32)>,
    region: Option<&[PixelRect]>,
    spare: Option<RgbaImage>,
) -> RgbaImage {
    let (w, h) = src.dimensions();
    let mut img = spare
        .filter(|s| s.dimensions() == (w, h))
        .unwrap_or_else(|| RgbaImage::new(w, h));
    let out: &mut [u8] = &mut img;
    let parallel = (w as usize) * (h as usize) >= PARALLEL_MIN_PX;
    let Some(rects) = region else {
        let bytes = 4 * CHUNK_PX;
        let chunk = |sc: &mut FinishScratch, (k, (o, s)): (usize, (&mut [u8], &[u8]))| {
            finish_run(sc, o, s, k * CHUNK_PX, scale, noise);
        };
        if parallel {
            out.par_chunks_mut(bytes)
                .zip(src.as_raw().par_chunks(bytes))
                .enumerate()
                .for_each_init(finish_scratch, chunk);
        } else {
            let mut sc = finish_scratch();
            out.chunks_mut(bytes)
                .zip(src.as_raw().chunks(bytes))
                .enumerate()
                .for_each(|c| chunk(&mut sc, c));
        }
        return img;
    };
    // Row by row, the union of the rectangles' spans on that row.
    let w = w as usize;
    let row = |sc: &mut FinishScratch, (y, (o, s)): (usize, (&mut [u8], &[u8]))| {
        let mut spans: Vec<(usize, usize)> = rects
            .iter()
            .filter(|r| (r.y0 as usize..r.y1 as usize).contains(&y))
            .map(|r| ((r.x0 as usize).min(w), (r.x1 as usize).min(w)))
            .filter(|(a, b)| a < b)
            .collect();
        spans.sort_unstable();
        let mut merged: Vec<(usize, usize)> = Vec::with_capacity(spans.len());
        for (a, b) in spans {
            match merged.last_mut() {
                Some(last) if a <= last.1 => last.1 = last.1.max(b),
                _ => merged.push((a, b)),
            }
        }
        for (a, b) in merged {
            finish_run(
                sc,
                &mut o[4 * a..4 * b],
                &s[4 * a..4 * b],
                y * w + a,
                scale,
                noise,
            );
        }
    };
    let covered: u64 = rects.iter().map(PixelRect::area).sum();
    if parallel && covered >= PARALLEL_MIN_PX as u64 {
        out.par_chunks_mut(4 * w)
            .zip(src.as_raw().par_chunks(4 * w))
            .enumerate()
            .for_each_init(finish_scratch, row);
    } else {
        let mut sc = finish_scratch();
        out.chunks_mut(4 * w)
            .zip(src.as_raw().chunks(4 * w))
            .enumerate()
            .for_each(|r| row(&mut sc, r));
    }
    img
}

/// `x.round().clamp(0.0, 255.0) as u8`, bit for bit, without libm's `roundf` and without
/// branches or saturating casts (a noisy frame's rounding is a coin toss per channel,
/// which a branch mispredicts half the time), so that loops of it vectorise: clamped
/// first (NaN gives 0 both ways: `max` returns the number), then c + 2^23, whose low
/// mantissa bits are c rounded to the nearest integer with ties to even; where that
/// rounded a tie down (c less it is exactly ½) one is added: half away from zero.
#[inline(always)]
#[allow(clippy::manual_clamp)] // `clamp` keeps a NaN, which `max` turns into 0.
fn to_u8(x: f32) -> u8 {
    let c = x.max(0.0).min(255.0);
    let even = ((c + 8_388_608.0).to_bits() & 0x1ff) as i32;
    (even + i32::from(c - even as f32 == 0.5)) as u8
}

impl EffectsProcessor {
    /// [`Self::distort_labels`] taking the pass: without distortion it is returned as it
    /// is, not copied.
    pub fn distort_labels_owned(
        &mut self,
        labels: RgbaImage,
        camera: &Camera,
    ) -> Result<RgbaImage, RenderError> {
        if camera.distortion.is_none() {
            return Ok(labels);
        }
        self.distort_labels(&labels, camera)
    }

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
    use image::GenericImageView;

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
    fn a_region_is_the_whole_frame_there_bit_for_bit_and_left_dark_elsewhere() {
        // Large enough for the parallel paths; rectangles that overlap, touch the border
        // and start at odd pixels; with exposure and noise.
        let (w, h) = (640, 480);
        let img = RgbaImage::from_fn(w, h, |x, y| {
            image::Rgba([
                (x % 251) as u8,
                (y % 253) as u8,
                ((x * 3 + y) % 256) as u8,
                255,
            ])
        });
        let fx = CameraEffects {
            pixel_sigma: 3.0,
            exposure: 1.1,
            ..Default::default()
        };
        let rects = vec![
            PixelRect {
                x0: 3,
                y0: 5,
                x1: 301,
                y1: 400,
            },
            PixelRect {
                x0: 250,
                y0: 100,
                x1: 640,
                y1: 480,
            },
            PixelRect {
                x0: 0,
                y0: 0,
                x1: 1,
                y1: 1,
            },
        ];
        let mut p = EffectsProcessor::new();
        let whole = p
            .apply(std::slice::from_ref(&img), &cam(w, h), &fx, 9)
            .unwrap();
        let part = p
            .apply_owned_in(vec![img.clone()], &cam(w, h), &fx, 9, Some(rects.clone()))
            .unwrap();
        assert_eq!(part.coverage.as_deref(), Some(&rects[..]));
        assert_eq!(part.subframes.as_deref(), Some(std::slice::from_ref(&img)));
        let mut inside = 0;
        for (x, y, px) in part.image.enumerate_pixels() {
            if rects.iter().any(|r| r.contains(x as usize, y as usize)) {
                assert_eq!(px, whole.get_pixel(x, y), "({x}, {y})");
                inside += 1;
            } else {
                assert_eq!(px.0, [0; 4], "({x}, {y})");
            }
        }
        assert!(inside > 100_000);
        // Where a pixel depends on its neighbours (defocus), the frame comes whole.
        let blurred = CameraEffects {
            defocus_sigma_px: 1.0,
            ..fx
        };
        let d = p
            .apply_owned_in(vec![img.clone()], &cam(w, h), &blurred, 9, Some(rects))
            .unwrap();
        assert!(d.coverage.is_none() && d.subframes.is_none());
        let full = p
            .apply(std::slice::from_ref(&img), &cam(w, h), &blurred, 9)
            .unwrap();
        assert_eq!(d.image, full);
    }

    #[test]
    fn noise_is_the_counter_field_in_every_path() {
        // A frame large enough for the parallel path, with exposure: each channel is
        // to_u8(byte · scale + σ·z(3i + c)).
        let (w, h) = (320, 256);
        let img = RgbaImage::from_fn(w, h, |x, y| {
            image::Rgba([(x % 251) as u8, (y % 253) as u8, ((x + y) % 256) as u8, 255])
        });
        let fx = CameraEffects {
            pixel_sigma: 3.5,
            exposure: 0.9,
            ..Default::default()
        };
        let mut p = EffectsProcessor::new();
        let out = p
            .apply(std::slice::from_ref(&img), &cam(w, h), &fx, 99)
            .unwrap();
        let field = NoiseField::new(99);
        for (i, (o, s)) in out.pixels().zip(img.pixels()).enumerate() {
            for c in 0..3 {
                let v = f32::from(s[c]) * 0.9 + 3.5 * field.at(noise::sample_index(i, c));
                assert_eq!(o[c], to_u8(v), "pixel {i} channel {c}");
            }
            assert_eq!(o[3], 255);
        }
        // The sub-frame path (two identical sub-frames: their mean is the frame, bit for
        // bit) gives the same frame.
        let blur = CameraEffects {
            exposure_time_s: 0.01,
            ..fx
        };
        let two = p
            .apply(&[img.clone(), img.clone()], &cam(w, h), &blur, 99)
            .unwrap();
        assert_eq!(two, out);
        // And a small frame (the serial path) is the same field's start.
        let small = img.view(0, 0, w, 8).to_image();
        let out_small = p
            .apply(std::slice::from_ref(&small), &cam(w, 8), &fx, 99)
            .unwrap();
        assert_eq!(out_small.as_raw()[..], out.as_raw()[..small.as_raw().len()]);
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
