//! A frame's images encoded (PNG, JPEG) and written atomically.

use std::path::Path;

use image::RgbaImage;

use super::{DatasetError, write_atomic, write_err};

/// Encodes `img` as an RGB PNG (fast compression), its alpha dropped in one pass.
pub fn encode_png(img: &RgbaImage) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let rgb = rgb_of(img.as_raw());
    let mut out = Vec::with_capacity(rgb.len() / 2);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub).write_image(
        &rgb,
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

/// The RGB bytes of RGBA bytes `rgba` (alpha dropped; a trailing partial pixel ignored).
pub(super) fn rgb_of(rgba: &[u8]) -> Vec<u8> {
    let n = rgba.len() / 4;
    let mut rgb = vec![0u8; 3 * n];
    // Four pixels at a time by one byte shuffle (SSSE3), each group's 16-byte store
    // reaching 4 bytes into the next group's, which that group's store overwrites: the
    // groups whose store ends inside `rgb`, the rest one pixel at a time. On a 1280 × 1024
    // frame about a third of the time of the pixel-by-pixel copy, which is most of what
    // the PNG encoder is given to do for a plain frame.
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
    for (o, p) in rgb[3 * 4 * done..]
        .chunks_exact_mut(3)
        .zip(rgba[4 * 4 * done..].chunks_exact(4))
    {
        o.copy_from_slice(&p[..3]);
    }
    rgb
}

/// Encodes a grey image (8 or 16 bit, native-endian samples) as PNG (fast compression).
pub(super) fn encode_grey_png(
    bytes: &[u8],
    w: u32,
    h: u32,
    colour: image::ExtendedColorType,
) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut out = Vec::with_capacity(bytes.len() / 16);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub)
        .write_image(bytes, w, h, colour)?;
    Ok(out)
}

/// Writes `img` atomically as `format` (PNG, or JPEG at quality 95; RGB either way).
pub fn write_image_atomic(
    path: &Path,
    img: &RgbaImage,
    format: image::ImageFormat,
) -> Result<(), DatasetError> {
    let bytes = match format {
        image::ImageFormat::Jpeg => {
            let rgb = image::DynamicImage::ImageRgba8(img.clone()).into_rgb8();
            let mut out = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 95)
                .encode_image(&rgb)
                .map_err(|e| write_err(path, e))?;
            out
        }
        _ => encode_png(img).map_err(|e| write_err(path, e))?,
    };
    write_atomic(path, &bytes).map_err(|e| write_err(path, e))
}

/// Writes `img` as a PNG atomically.
pub fn write_png_atomic(path: &Path, img: &RgbaImage) -> Result<(), DatasetError> {
    let bytes = encode_png(img).map_err(|e| write_err(path, e))?;
    write_atomic(path, &bytes).map_err(|e| write_err(path, e))
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::rgb_of;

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
        fn rgb_of_drops_alpha_pixel_by_pixel(rgba in proptest::collection::vec(any::<u8>(), 0..400)) {
            prop_assert_eq!(rgb_of(&rgba), rgb_of_each(&rgba));
        }
    }

    #[test]
    fn rgb_of_a_frame_keeps_every_pixel() {
        let rgba: Vec<u8> = (0..1280u32 * 1024 * 4)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        assert_eq!(rgb_of(&rgba), rgb_of_each(&rgba));
    }
}
