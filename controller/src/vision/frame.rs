//! A borrowed camera frame: tightly packed 8-bit rows in one of three layouts.

use crate::error::{Error, Result};

/// Pixel layout of a [`Frame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelFormat {
    /// One byte per pixel, grey.
    Gray8,
    /// Three bytes per pixel, R G B.
    Rgb8,
    /// Four bytes per pixel, R G B A (alpha ignored).
    Rgba8,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn channels(self) -> usize {
        match self {
            Self::Gray8 => 1,
            Self::Rgb8 => 3,
            Self::Rgba8 => 4,
        }
    }
}

/// A camera frame borrowed from its owner (an `image` buffer, a renderer's readback).
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    width: u32,
    height: u32,
    format: PixelFormat,
    data: &'a [u8],
}

impl<'a> Frame<'a> {
    /// Wraps `data`; fails when its length is not `width × height × channels`.
    pub fn new(width: u32, height: u32, format: PixelFormat, data: &'a [u8]) -> Result<Self> {
        let expected = width as usize * height as usize * format.channels();
        if data.len() != expected {
            return Err(Error::BadFrame(format!(
                "{width}×{height} {format:?} needs {expected} bytes, got {}",
                data.len()
            )));
        }
        Ok(Self {
            width,
            height,
            format,
            data,
        })
    }

    /// An `image::RgbaImage` as a frame.
    pub fn from_rgba(img: &'a image::RgbaImage) -> Self {
        Self {
            width: img.width(),
            height: img.height(),
            format: PixelFormat::Rgba8,
            data: img,
        }
    }

    /// An `image::RgbImage` as a frame.
    pub fn from_rgb(img: &'a image::RgbImage) -> Self {
        Self {
            width: img.width(),
            height: img.height(),
            format: PixelFormat::Rgb8,
            data: img,
        }
    }

    /// An `image::GrayImage` as a frame.
    pub fn from_gray(img: &'a image::GrayImage) -> Self {
        Self {
            width: img.width(),
            height: img.height(),
            format: PixelFormat::Gray8,
            data: img,
        }
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Pixel layout.
    pub fn format(&self) -> PixelFormat {
        self.format
    }

    /// The pixel bytes, rows tightly packed.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }

    /// Grey level of a pixel (ITU-R BT.601 luma, integer weights 77/150/29 of 256).
    #[inline(always)]
    pub fn gray(&self, x: usize, y: usize) -> u8 {
        let i = y * self.width as usize + x;
        match self.format {
            PixelFormat::Gray8 => self.data[i],
            PixelFormat::Rgb8 => luma(&self.data[3 * i..3 * i + 3]),
            PixelFormat::Rgba8 => luma(&self.data[4 * i..4 * i + 3]),
        }
    }

    /// Grey levels of row `y`, columns `x0..x1`, into `out`.
    pub fn gray_row(&self, y: usize, x0: usize, x1: usize, out: &mut Vec<u8>) {
        out.clear();
        let w = self.width as usize;
        let c = self.format.channels();
        let row = &self.data[(y * w + x0) * c..(y * w + x1) * c];
        match self.format {
            PixelFormat::Gray8 => out.extend_from_slice(row),
            _ => out.extend(row.chunks_exact(c).map(luma)),
        }
    }
}

#[inline(always)]
fn luma(p: &[u8]) -> u8 {
    ((77 * p[0] as u32 + 150 * p[1] as u32 + 29 * p[2] as u32 + 128) >> 8) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn size_mismatch_is_an_error() {
        assert!(Frame::new(4, 4, PixelFormat::Rgb8, &[0; 47]).is_err());
        assert!(Frame::new(4, 4, PixelFormat::Rgb8, &[0; 48]).is_ok());
    }

    #[test]
    fn luma_of_white_and_primaries() {
        let px = [255u8, 255, 255, 255, 255, 0, 0, 255];
        let f = Frame::new(2, 1, PixelFormat::Rgba8, &px).unwrap();
        assert_eq!(f.gray(0, 0), 255);
        assert_eq!(f.gray(1, 0), 77);
        let mut row = Vec::new();
        f.gray_row(0, 0, 2, &mut row);
        assert_eq!(row, vec![255, 77]);
    }
}
