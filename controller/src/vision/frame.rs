//! A borrowed camera frame: tightly packed 8-bit rows in one of three layouts, whole or
//! partial. A partial frame holds real pixels only inside its coverage (a list of
//! rectangles, the region of interest a camera reads out when the controller asks for
//! one, e.g. an industrial camera's AOI readout); readers that need more must ask for the
//! whole frame ([`crate::Error::FrameIncomplete`]), never read what is not there.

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

/// A rectangle of pixels, columns `x0..x1` and rows `y0..y1` (half-open).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PixelRect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

impl PixelRect {
    /// The pixels of `(x0, y0)..(x1, y1)` (real pixel coordinates, pixel centres at
    /// +0.5) grown by `margin_px` and clipped to a `width × height` image; `None` when
    /// nothing of it is in the image or a value is not finite.
    pub fn around(
        lo: [f64; 2],
        hi: [f64; 2],
        margin_px: f64,
        width: u32,
        height: u32,
    ) -> Option<Self> {
        let clip = |v: f64, n: u32| v.clamp(0.0, f64::from(n)) as u32;
        if !(lo.iter().chain(&hi).all(|v| v.is_finite()) && margin_px.is_finite()) {
            return None;
        }
        let r = Self {
            x0: clip((lo[0] - margin_px).floor(), width),
            y0: clip((lo[1] - margin_px).floor(), height),
            x1: clip((hi[0] + margin_px).ceil() + 1.0, width),
            y1: clip((hi[1] + margin_px).ceil() + 1.0, height),
        };
        (r.x0 < r.x1 && r.y0 < r.y1).then_some(r)
    }

    /// `region` clipped to a `width × height` image (`None`: the whole image); it may hold
    /// no pixels (then `x0 == x1` or `y0 == y1`).
    pub fn within(region: Option<Self>, width: u32, height: u32) -> Self {
        match region {
            None => Self {
                x0: 0,
                y0: 0,
                x1: width,
                y1: height,
            },
            Some(r) => {
                let (x1, y1) = (r.x1.min(width), r.y1.min(height));
                Self {
                    x0: r.x0.min(x1),
                    y0: r.y0.min(y1),
                    x1,
                    y1,
                }
            }
        }
    }

    /// Whether pixel `(x, y)` lies inside.
    #[inline(always)]
    pub fn contains(&self, x: usize, y: usize) -> bool {
        x >= self.x0 as usize
            && x < self.x1 as usize
            && y >= self.y0 as usize
            && y < self.y1 as usize
    }

    /// Pixels inside.
    pub fn area(&self) -> u64 {
        u64::from(self.x1 - self.x0) * u64::from(self.y1 - self.y0)
    }

    /// The smallest rectangle holding every one of `rects` that holds pixels (one of no
    /// pixels when none does).
    pub fn bounding(rects: &[Self]) -> Self {
        let mut it = rects.iter().filter(|r| r.x1 > r.x0 && r.y1 > r.y0);
        let Some(&first) = it.next() else {
            return Self {
                x0: 0,
                y0: 0,
                x1: 0,
                y1: 0,
            };
        };
        it.fold(first, |b, r| Self {
            x0: b.x0.min(r.x0),
            y0: b.y0.min(r.y0),
            x1: b.x1.max(r.x1),
            y1: b.y1.max(r.y1),
        })
    }
}

/// A camera frame borrowed from its owner (an `image` buffer, a renderer's readback).
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    width: u32,
    height: u32,
    format: PixelFormat,
    data: &'a [u8],
    /// `None`: every pixel is real; else only those inside one of these rectangles.
    coverage: Option<&'a [PixelRect]>,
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
            coverage: None,
        })
    }

    /// The same frame, holding real pixels only inside `rects` (the rest of its buffer
    /// is not to be read).
    pub fn with_coverage(self, rects: &'a [PixelRect]) -> Self {
        Self {
            coverage: Some(rects),
            ..self
        }
    }

    /// Whether every pixel is real.
    pub fn is_complete(&self) -> bool {
        self.coverage.is_none()
    }

    /// The rectangles holding real pixels (`None`: all of them).
    pub fn coverage(&self) -> Option<&'a [PixelRect]> {
        self.coverage
    }

    /// Whether pixels `(x, y)` and `(x + dx, y + dy)` and the rectangle between them are
    /// real (inside one rectangle of the coverage, or the frame is complete); the
    /// caller keeps them inside the image.
    #[inline(always)]
    pub fn holds(&self, x: usize, y: usize, dx: usize, dy: usize) -> bool {
        match self.coverage {
            None => true,
            Some(rects) => rects
                .iter()
                .any(|r| r.contains(x, y) && r.contains(x + dx, y + dy)),
        }
    }

    /// An `image::RgbaImage` as a frame.
    pub fn from_rgba(img: &'a image::RgbaImage) -> Self {
        Self {
            width: img.width(),
            height: img.height(),
            format: PixelFormat::Rgba8,
            data: img,
            coverage: None,
        }
    }

    /// An `image::RgbImage` as a frame.
    pub fn from_rgb(img: &'a image::RgbImage) -> Self {
        Self {
            width: img.width(),
            height: img.height(),
            format: PixelFormat::Rgb8,
            data: img,
            coverage: None,
        }
    }

    /// An `image::GrayImage` as a frame.
    pub fn from_gray(img: &'a image::GrayImage) -> Self {
        Self {
            width: img.width(),
            height: img.height(),
            format: PixelFormat::Gray8,
            data: img,
            coverage: None,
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
        // Each format's pixels as fixed-size chunks into a sized row: a loop the compiler
        // vectorises (a chunk size known only at run time kept it one pixel at a time).
        let n = x1.saturating_sub(x0);
        match self.format {
            PixelFormat::Gray8 => out.extend_from_slice(row),
            PixelFormat::Rgb8 => luma_into(row.as_chunks::<3>().0, n, out),
            PixelFormat::Rgba8 => luma_into(row.as_chunks::<4>().0, n, out),
        }
    }
}

/// `out` = the grey levels of the first `n` of `pixels`.
#[inline(always)]
fn luma_into<const C: usize>(pixels: &[[u8; C]], n: usize, out: &mut Vec<u8>) {
    out.resize(n, 0);
    for (o, p) in out.iter_mut().zip(pixels) {
        *o = luma(p);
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

    #[test]
    fn coverage_says_which_pixels_are_real() {
        let px = [0u8; 4 * 6 * 5];
        let f = Frame::new(6, 5, PixelFormat::Rgba8, &px).unwrap();
        assert!(f.is_complete() && f.holds(5, 4, 0, 0));
        let rects = [
            PixelRect {
                x0: 1,
                y0: 1,
                x1: 3,
                y1: 3,
            },
            PixelRect {
                x0: 4,
                y0: 0,
                x1: 6,
                y1: 5,
            },
        ];
        let p = f.with_coverage(&rects);
        assert!(!p.is_complete());
        assert!(p.holds(1, 1, 1, 1) && p.holds(4, 3, 1, 1));
        // A 2×2 read straddling two rectangles, or one outside both, is not held.
        assert!(!p.holds(2, 1, 1, 0) && !p.holds(3, 0, 0, 0) && !p.holds(0, 0, 0, 0));
    }

    #[test]
    fn a_rect_around_a_box_is_grown_and_clipped() {
        let r = PixelRect::around([10.2, 20.7], [30.0, 40.5], 5.0, 100, 42).unwrap();
        assert_eq!(
            r,
            PixelRect {
                x0: 5,
                y0: 15,
                x1: 36,
                y1: 42
            }
        );
        assert_eq!(r.area(), 31 * 27);
        assert!(PixelRect::around([200.0, 0.0], [300.0, 10.0], 5.0, 100, 42).is_none());
        assert!(PixelRect::around([f64::NAN, 0.0], [3.0, 1.0], 5.0, 100, 42).is_none());
    }
}
