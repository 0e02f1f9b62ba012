//! A frame's images encoded (PNG, JPEG) and written atomically.

use std::path::Path;

use image::{RgbImage, RgbaImage};

use crate::render::effects::rgb_of;

use super::{DatasetError, write_atomic, write_err};

/// Encodes `img` as an RGB PNG (fast compression), its alpha dropped in one pass.
pub fn encode_png(img: &RgbaImage) -> Result<Vec<u8>, image::ImageError> {
    encode_rgb_bytes(&rgb_of(img.as_raw()), img.width(), img.height())
}

/// Encodes `img` as an RGB PNG (fast compression).
pub fn encode_rgb_png(img: &RgbImage) -> Result<Vec<u8>, image::ImageError> {
    encode_rgb_bytes(img.as_raw(), img.width(), img.height())
}

fn encode_rgb_bytes(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, image::ImageError> {
    use image::ImageEncoder;
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut out = Vec::with_capacity(rgb.len() / 2);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub).write_image(
        rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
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
