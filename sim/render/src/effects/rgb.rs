//! The camera's frame as RGB bytes, alpha dropped, as image files hold it (a dataset's
//! `rgb/`): [`EffectsProcessor::apply_owned_rgb`] gives the values of
//! [`EffectsProcessor::apply_owned`]'s RGBA frame, channel for channel, bit for bit. On the
//! one-pass path (one sub-frame, no lens, no defocus) it finishes the three colour
//! channels alone, from a chunk's source pixels dropped to RGB first, in one loop over
//! the bytes: no alpha lanes, no spreading of the noise to the RGBA layout, and no second
//! pass over the frame to drop the alpha.

use controller::camera::Camera;
use image::{RgbImage, RgbaImage};
use rayon::prelude::*;

use super::noise::{self, NoiseField, NoiseScratch};
use super::{
    CHUNK_PX, CameraEffects, EffectsProcessor, PARALLEL_MIN_PX, develops_in_part, finish_params,
    first_of, to_u8,
};
use crate::error::RenderError;

/// The RGB bytes of RGBA bytes `rgba` (alpha dropped; a trailing partial pixel ignored).
pub fn rgb_of(rgba: &[u8]) -> Vec<u8> {
    let mut rgb = vec![0u8; rgba.len() / 4 * 3];
    rgb_of_into(rgba, &mut rgb);
    rgb
}

/// [`rgb_of`] into `rgb`: its pixels from the first of `rgba`'s, as many as both hold.
fn rgb_of_into(rgba: &[u8], rgb: &mut [u8]) {
    let n = (rgba.len() / 4).min(rgb.len() / 3);
    let rgb = &mut rgb[..3 * n];
    // Four pixels at a time by one byte shuffle (SSSE3), each group's 16-byte store
    // reaching 4 bytes into the next group's, which that group's store overwrites: the
    // groups whose store ends inside `rgb`, the rest one pixel at a time. On a 1280 × 1024
    // frame about a third of the time of the pixel-by-pixel copy.
    #[cfg(all(target_arch = "x86_64", target_feature = "ssse3"))]
    let done = {
        use safe_arch::{
            load_unaligned_m128i, m128i, shuffle_av_i8z_all_m128i, store_unaligned_m128i,
        };
        // Byte k of the result is source byte order[k] (0x80: zero).
        let order = m128i::from([
            0u8, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, 0x80, 0x80, 0x80, 0x80,
        ]);
        // Group g stores bytes 12g..12g + 16: these groups' stores end inside `rgb`.
        let groups = n.saturating_sub(2) / 4;
        for (g, src) in rgba.as_chunks::<16>().0.iter().take(groups).enumerate() {
            if let Some(dst) = rgb[12 * g..].first_chunk_mut::<16>() {
                let v = shuffle_av_i8z_all_m128i(load_unaligned_m128i(src), order);
                store_unaligned_m128i(dst, v);
            }
        }
        groups
    };
    #[cfg(not(all(target_arch = "x86_64", target_feature = "ssse3")))]
    let done = 0;
    for (o, p) in rgb[12 * done..]
        .chunks_exact_mut(3)
        .zip(rgba[16 * done..].chunks_exact(4))
    {
        o.copy_from_slice(&p[..3]);
    }
}

/// RGB bytes `rgb` as RGBA pixels into `rgba`, alpha 255: as many pixels as both hold.
pub(super) fn rgba_of_rgb_into(rgb: &[u8], rgba: &mut [u8]) {
    let n = (rgb.len() / 3).min(rgba.len() / 4);
    let rgba = &mut rgba[..4 * n];
    // Four pixels at a time by one byte shuffle (SSSE3) and an OR of the alpha: the groups
    // whose 16-byte load ends inside `rgb`, the rest one pixel at a time.
    #[cfg(all(target_arch = "x86_64", target_feature = "ssse3"))]
    let done = {
        use safe_arch::{
            bitor_m128i, load_unaligned_m128i, m128i, shuffle_av_i8z_all_m128i,
            store_unaligned_m128i,
        };
        // Byte k of the result is source byte order[k] (0x80: zero, then the alpha).
        let order = m128i::from([
            0u8, 1, 2, 0x80, 3, 4, 5, 0x80, 6, 7, 8, 0x80, 9, 10, 11, 0x80,
        ]);
        let alpha = m128i::from([0u8, 0, 0, 255, 0, 0, 0, 255, 0, 0, 0, 255, 0, 0, 0, 255]);
        // Group g loads bytes 12g..12g + 16: these groups' loads end inside `rgb`.
        let groups = n.saturating_sub(2) / 4;
        for (g, dst) in rgba
            .as_chunks_mut::<16>()
            .0
            .iter_mut()
            .take(groups)
            .enumerate()
        {
            if let Some(src) = rgb[12 * g..].first_chunk::<16>() {
                let v = shuffle_av_i8z_all_m128i(load_unaligned_m128i(src), order);
                store_unaligned_m128i(dst, bitor_m128i(v, alpha));
            }
        }
        groups
    };
    #[cfg(not(all(target_arch = "x86_64", target_feature = "ssse3")))]
    let done = 0;
    for (o, p) in rgba[16 * done..]
        .chunks_exact_mut(4)
        .zip(rgb[12 * done..].chunks_exact(3))
    {
        o.copy_from_slice(&[p[0], p[1], p[2], 255]);
    }
}

impl EffectsProcessor {
    /// [`Self::apply_owned`]'s frame as RGB bytes (its alpha dropped): the same values.
    pub fn apply_owned_rgb(
        &mut self,
        subframes: Vec<RgbaImage>,
        camera: &Camera,
        effects: &CameraEffects,
        seed: u64,
    ) -> Result<RgbImage, RenderError> {
        let as_rgb = |w: u32, h: u32, bytes: Vec<u8>| {
            RgbImage::from_raw(w, h, bytes).ok_or(RenderError::NonFinite("frame size"))
        };
        if develops_in_part(subframes.len(), camera, effects) {
            let (first, w, h) = first_of(&subframes, camera)?;
            let (scale, noise) = finish_params(w as usize * h as usize, effects, seed)?;
            return as_rgb(w, h, finish_rgb(first, scale, noise));
        }
        let img = self.apply_owned(subframes, camera, effects, seed)?;
        as_rgb(img.width(), img.height(), rgb_of(img.as_raw()))
    }
}

/// Scratch per thread of [`finish_rgb_run`]: a chunk's samples, its source pixels as RGB
/// and the noise field's working memory.
pub(super) type RgbScratch = (Vec<f32>, Vec<u8>, Box<NoiseScratch>);

pub(super) fn rgb_scratch() -> RgbScratch {
    (
        vec![0.0; 3 * CHUNK_PX],
        vec![0; 3 * CHUNK_PX],
        Box::default(),
    )
}

/// The RGB bytes of `super::finish_bytes(src, scale, noise, None, None)` (the whole frame).
fn finish_rgb(src: &RgbaImage, scale: f32, noise: Option<(NoiseField, f32)>) -> Vec<u8> {
    let raw = src.as_raw();
    let pixels = raw.len() / 4;
    let mut out = vec![0u8; 3 * pixels];
    let chunk = |sc: &mut RgbScratch, (k, (o, s)): (usize, (&mut [u8], &[u8]))| {
        finish_rgb_run(sc, o, s, k * CHUNK_PX, scale, noise);
    };
    if pixels >= PARALLEL_MIN_PX {
        out.par_chunks_mut(3 * CHUNK_PX)
            .zip(raw.par_chunks(4 * CHUNK_PX))
            .enumerate()
            .for_each_init(rgb_scratch, chunk);
    } else {
        let mut sc = rgb_scratch();
        out.chunks_mut(3 * CHUNK_PX)
            .zip(raw.chunks(4 * CHUNK_PX))
            .enumerate()
            .for_each(|c| chunk(&mut sc, c));
    }
    out
}

/// Pixels `first_px..` (at most [`CHUNK_PX`]) of the finished frame's RGB bytes into `o`
/// from their RGBA source pixels `s`: byte j is `to_u8(f32(its source byte) · scale +
/// σ·z(3·first_px + j))` (with no noise, `+ 0`), the same f32 operations in the same
/// order as `super::finish_run`'s for that channel.
pub(super) fn finish_rgb_run(
    (z, s3, scratch): &mut RgbScratch,
    o: &mut [u8],
    s: &[u8],
    first_px: usize,
    scale: f32,
    noise: Option<(NoiseField, f32)>,
) {
    let n = o.len().min(s.len() / 4 * 3);
    let (o, s3) = (&mut o[..n], &mut s3[..n]);
    rgb_of_into(s, s3);
    match noise {
        Some((field, sigma)) => {
            let z = &mut z[..n];
            field.fill_with(noise::sample_index(first_px, 0), z, scratch);
            for ((o, &v), &z) in o.iter_mut().zip(s3.iter()).zip(z.iter()) {
                *o = to_u8(f32::from(v) * scale + sigma * z);
            }
        }
        None => {
            for (o, &v) in o.iter_mut().zip(s3.iter()) {
                *o = to_u8(f32::from(v) * scale + 0.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    /// The pixel-by-pixel copy `rgb_of` must equal.
    fn rgb_of_each(rgba: &[u8]) -> Vec<u8> {
        rgba.chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect()
    }

    proptest! {
        // Every length (the shuffled groups and the pixels after them; a partial pixel
        // at the end) and every byte value.
        #[test]
        fn rgb_of_drops_alpha_pixel_by_pixel(
            rgba in proptest::collection::vec(any::<u8>(), 0..400)
        ) {
            prop_assert_eq!(rgb_of(&rgba), rgb_of_each(&rgba));
        }

        // Every length, output buffers shorter, as long and longer than the pixels.
        #[test]
        fn rgba_of_rgb_adds_an_opaque_alpha_pixel_by_pixel(
            rgb in proptest::collection::vec(any::<u8>(), 0..400),
            spare in 0usize..3,
            short in 0usize..8,
        ) {
            let px = rgb.len() / 3;
            let len = (4 * (px + spare)).saturating_sub(4 * short);
            let mut rgba = vec![7u8; len];
            rgba_of_rgb_into(&rgb, &mut rgba);
            let n = px.min(len / 4);
            let want: Vec<u8> = rgb.chunks_exact(3).take(n).flat_map(|p| [p[0], p[1], p[2], 255]).collect();
            prop_assert_eq!(&rgba[..4 * n], &want[..]);
            prop_assert!(rgba[4 * n..].iter().all(|&b| b == 7));
        }
    }

    #[test]
    fn rgb_of_a_frame_keeps_every_pixel() {
        let rgba: Vec<u8> = (0..1280u32 * 1024 * 4)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        assert_eq!(rgb_of(&rgba), rgb_of_each(&rgba));
    }

    /// A frame of `w × h` with every byte value in it.
    fn frame(w: u32, h: u32) -> RgbaImage {
        RgbaImage::from_fn(w, h, |x, y| {
            let v = x.wrapping_mul(7).wrapping_add(y.wrapping_mul(13));
            image::Rgba([v as u8, (v >> 3) as u8, (v >> 5) as u8 ^ 0x5a, 255])
        })
    }

    /// The RGB frame equals the RGBA frame less its alpha, on the one-pass path (noise
    /// on or off, exposure, frames with and without a partial last chunk, small and
    /// large enough for the parallel loop) and on the general one (motion blur's two
    /// sub-frames, a lens).
    #[test]
    fn the_rgb_frame_is_the_rgba_frame_less_alpha() {
        for (w, h, k1) in [(37, 11, 0.0), (640, 480, 0.0), (64, 48, -0.1)] {
            let camera = Camera {
                width_px: w,
                height_px: h,
                cx_px: f64::from(w) / 2.0,
                cy_px: f64::from(h) / 2.0,
                distortion: controller::camera::Distortion {
                    k1,
                    ..Default::default()
                },
                ..Camera::default()
            };
            let mut effects = CameraEffects::default();
            for (sigma, exposure) in [(1.5, 1.0), (0.0, 1.3), (4.0, 0.8)] {
                effects.pixel_sigma = sigma;
                effects.exposure = exposure;
                let mut p = EffectsProcessor::new();
                let f = frame(w, h);
                let rgba = p
                    .apply_owned(vec![f.clone()], &camera, &effects, 9)
                    .unwrap_or_else(|e| panic!("{e}"));
                let rgb = p
                    .apply_owned_rgb(vec![f.clone()], &camera, &effects, 9)
                    .unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(
                    rgb.as_raw(),
                    &rgb_of_each(rgba.as_raw()),
                    "{w}×{h} σ {sigma}"
                );
                let two = vec![f.clone(), frame(w, h)];
                let rgba = p
                    .apply_owned(two.clone(), &camera, &effects, 9)
                    .unwrap_or_else(|e| panic!("{e}"));
                let rgb = p
                    .apply_owned_rgb(two, &camera, &effects, 9)
                    .unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(rgb.as_raw(), &rgb_of_each(rgba.as_raw()));
            }
        }
    }
}
