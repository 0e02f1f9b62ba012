//! The one readback helper (one place for it): it owns the padded-row arithmetic
//! of texture → buffer copies and waits on the submission with a timeout, since a
//! software rasterizer can be slow.
//!
//! The target is `Rgba8Unorm` (not sRGB), so the bytes read back are the shader's linear
//! outputs × 255, rounded; no transfer curve is applied.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use controller::vision::PixelRect;
use image::RgbaImage;

use super::error::RenderError;

/// Bytes per RGBA8 texel.
const BYTES_PER_TEXEL: u32 = 4;

/// A mappable buffer sized for one `width × height` RGBA8 texture, rows padded to
/// [`wgpu::COPY_BYTES_PER_ROW_ALIGNMENT`].
#[derive(Debug)]
pub struct Readback {
    buffer: wgpu::Buffer,
    width: u32,
    height: u32,
}

/// Row pitch of a copy of `width` RGBA8 texels: the unpadded bytes rounded up to
/// [`wgpu::COPY_BYTES_PER_ROW_ALIGNMENT`].
pub fn padded_bytes_per_row(width: u32) -> u32 {
    let unpadded = width * BYTES_PER_TEXEL;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    unpadded.div_ceil(align) * align
}

impl Readback {
    /// The buffer for a `width × height` texture.
    pub fn new(device: &wgpu::Device, width: u32, height: u32) -> Self {
        let padded_row = padded_bytes_per_row(width);
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Self {
            buffer,
            width,
            height,
        }
    }

    /// Appends the copy of `texture` (RGBA8, this size) to `encoder`, submits it, waits at
    /// most `timeout` for the GPU and the mapping, and returns the image without padding.
    pub fn read(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        timeout: Duration,
    ) -> Result<RgbaImage, RenderError> {
        self.read_in(device, queue, encoder, texture, None, [0; 4], timeout)
    }

    /// As [`Self::read`], copying only `region`'s texels (`None`: all; a rectangle
    /// reaching past the texture is clipped to it): the image is the texture's size,
    /// `fill` outside the region.
    #[allow(clippy::too_many_arguments)]
    pub fn read_in(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        mut encoder: wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        region: Option<PixelRect>,
        fill: [u8; 4],
        timeout: Duration,
    ) -> Result<RgbaImage, RenderError> {
        let r = match region {
            None => PixelRect {
                x0: 0,
                y0: 0,
                x1: self.width,
                y1: self.height,
            },
            Some(r) => PixelRect {
                x0: r.x0.min(self.width),
                y0: r.y0.min(self.height),
                x1: r.x1.min(self.width),
                y1: r.y1.min(self.height),
            },
        };
        let (rw, rh) = (r.x1.saturating_sub(r.x0), r.y1.saturating_sub(r.y0));
        let whole = (rw, rh) == (self.width, self.height);
        let fill_image = || {
            let mut img = RgbaImage::new(self.width, self.height);
            if fill != [0; 4] {
                for p in img.pixels_mut() {
                    p.0 = fill;
                }
            }
            img
        };
        if rw == 0 || rh == 0 {
            // Nothing to copy; the work already in `encoder` still runs.
            let index = queue.submit(Some(encoder.finish()));
            device
                .poll(wgpu::PollType::Wait {
                    submission_index: Some(index),
                    timeout: Some(timeout),
                })
                .map_err(|e| RenderError::Poll(e.to_string()))?;
            return Ok(fill_image());
        }
        let padded_row = padded_bytes_per_row(rw);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d {
                    x: r.x0,
                    y: r.y0,
                    z: 0,
                },
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded_row),
                    rows_per_image: Some(rh),
                },
            },
            wgpu::Extent3d {
                width: rw,
                height: rh,
                depth_or_array_layers: 1,
            },
        );
        let index = queue.submit(Some(encoder.finish()));
        let slice = self.buffer.slice(..u64::from(padded_row) * u64::from(rh));
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            // The receiver may be gone after a timeout; nothing to do then.
            let _ = tx.send(r);
        });
        let deadline = Instant::now() + timeout;
        loop {
            match rx.try_recv() {
                Ok(Ok(())) => break,
                Ok(Err(e)) => return Err(RenderError::Map(e.to_string())),
                Err(mpsc::TryRecvError::Disconnected) => {
                    return Err(RenderError::Map("the map callback was dropped".into()));
                }
                Err(mpsc::TryRecvError::Empty) => {}
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(RenderError::Timeout(timeout));
            }
            let step = (deadline - now).min(Duration::from_millis(100));
            match device.poll(wgpu::PollType::Wait {
                submission_index: Some(index.clone()),
                timeout: Some(step),
            }) {
                Ok(_) | Err(wgpu::PollError::Timeout) => {}
                Err(e) => return Err(RenderError::Poll(e.to_string())),
            }
        }
        let row = (rw * BYTES_PER_TEXEL) as usize;
        let copied = match slice.get_mapped_range() {
            Ok(mapped) if whole => {
                let mut pixels = Vec::with_capacity(row * rh as usize);
                for src in mapped.chunks_exact(padded_row as usize) {
                    pixels.extend_from_slice(&src[..row]);
                }
                RgbaImage::from_raw(self.width, self.height, pixels)
                    .ok_or_else(|| RenderError::Map("the buffer is smaller than the image".into()))
            }
            Ok(mapped) => {
                let mut img = fill_image();
                let stride = (self.width * BYTES_PER_TEXEL) as usize;
                let at = (r.x0 * BYTES_PER_TEXEL) as usize;
                let out: &mut [u8] = &mut img;
                for (y, src) in mapped.chunks_exact(padded_row as usize).enumerate() {
                    let o = (r.y0 as usize + y) * stride + at;
                    out[o..o + row].copy_from_slice(&src[..row]);
                }
                Ok(img)
            }
            Err(e) => Err(RenderError::Map(e.to_string())),
        };
        self.buffer.unmap();
        copied
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_padded_to_the_copy_alignment() {
        assert_eq!(padded_bytes_per_row(64), 256);
        assert_eq!(padded_bytes_per_row(65), 512);
        assert_eq!(padded_bytes_per_row(1280), 5120);
        assert_eq!(padded_bytes_per_row(1), 256);
    }
}
