//! The one readback helper (one place for it): it owns the padded-row arithmetic
//! of texture → buffer copies and waits on the submission with a timeout, since a
//! software rasterizer can be slow.
//!
//! The target is `Rgba8Unorm` (not sRGB), so the bytes read back are the shader's linear
//! outputs × 255, rounded; no transfer curve is applied.

use std::sync::mpsc;
use std::time::{Duration, Instant};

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
    padded_row: u32,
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
            padded_row,
        }
    }

    /// Appends the copy of `texture` (RGBA8, this size) to `encoder`, submits it, waits at
    /// most `timeout` for the GPU and the mapping, and returns the image without padding.
    pub fn read(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        mut encoder: wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        timeout: Duration,
    ) -> Result<RgbaImage, RenderError> {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        let index = queue.submit(Some(encoder.finish()));
        let slice = self.buffer.slice(..);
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
        let row = (self.width * BYTES_PER_TEXEL) as usize;
        let mut pixels = Vec::with_capacity(row * self.height as usize);
        let copied = match slice.get_mapped_range() {
            Ok(mapped) => {
                for r in mapped.chunks_exact(self.padded_row as usize) {
                    pixels.extend_from_slice(&r[..row]);
                }
                Ok(())
            }
            Err(e) => Err(RenderError::Map(e.to_string())),
        };
        self.buffer.unmap();
        copied?;
        RgbaImage::from_raw(self.width, self.height, pixels)
            .ok_or_else(|| RenderError::Map("the buffer is smaller than the image".into()))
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
