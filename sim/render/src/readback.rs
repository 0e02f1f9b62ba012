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
    /// An image handed back for the next frame ([`Self::recycle`]).
    spare: Option<Spare>,
}

/// An image of the readback's size whose every pixel is `fill`.
#[derive(Debug)]
struct Spare {
    image: RgbaImage,
    fill: [u8; 4],
}

/// Row pitch of a copy of `width` RGBA8 texels: the unpadded bytes rounded up to
/// [`wgpu::COPY_BYTES_PER_ROW_ALIGNMENT`].
pub fn padded_bytes_per_row(width: u32) -> u32 {
    let unpadded = width * BYTES_PER_TEXEL;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    unpadded.div_ceil(align) * align
}

/// Sets every pixel of `image` inside `region` (`None`: all of it; clipped to the image)
/// to `pixel`, a row's span at a time.
pub(crate) fn fill_rect(image: &mut RgbaImage, region: Option<PixelRect>, pixel: [u8; 4]) {
    let (w, h) = image.dimensions();
    let r = PixelRect::within(region, w, h);
    let stride = (w * BYTES_PER_TEXEL) as usize;
    let (a, b) = (
        (r.x0 * BYTES_PER_TEXEL) as usize,
        (r.x1 * BYTES_PER_TEXEL) as usize,
    );
    let span: Vec<u8> = pixel.repeat((r.x1 - r.x0) as usize);
    for row in image
        .chunks_exact_mut(stride)
        .take(r.y1 as usize)
        .skip(r.y0 as usize)
    {
        row[a..b].copy_from_slice(&span);
    }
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
            spare: None,
        }
    }

    /// Takes back an image [`Self::read_in`] made with `fill` for `region` (`None`: the
    /// whole texture): its pixels inside the region are set to `fill` (those outside are
    /// `fill` already), and the next image read with the same fill is read into it, only
    /// its region written. An image of another size is dropped.
    pub fn recycle(&mut self, mut image: RgbaImage, fill: [u8; 4], region: Option<PixelRect>) {
        if image.dimensions() != (self.width, self.height) {
            return;
        }
        fill_rect(&mut image, region, fill);
        self.spare = Some(Spare { image, fill });
    }

    /// Appends the copy of `texture` (RGBA8, this size) to `encoder`, submits it, waits at
    /// most `timeout` for the GPU and the mapping, and returns the image without padding.
    pub fn read(
        &mut self,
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
    /// `fill` outside the region. Read into the image last handed back
    /// ([`Self::recycle`]) when that was made with this `fill`: the same pixels, only the
    /// region's written.
    #[allow(clippy::too_many_arguments)]
    pub fn read_in(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        encoder: wgpu::CommandEncoder,
        texture: &wgpu::Texture,
        region: Option<PixelRect>,
        fill: [u8; 4],
        timeout: Duration,
    ) -> Result<RgbaImage, RenderError> {
        let spare = match &self.spare {
            Some(s) if s.fill == fill => self.spare.take().map(|s| s.image),
            _ => None,
        };
        let ([img], _) = read_all_as(
            device,
            queue,
            encoder,
            [(&*self, texture)],
            region,
            fill,
            timeout,
            false,
            [spare],
        )?;
        Ok(img)
    }

    /// An image of this size in `fill`.
    fn fill_image(&self, fill: [u8; 4]) -> RgbaImage {
        let mut img = RgbaImage::new(self.width, self.height);
        if fill != [0; 4] {
            for p in img.pixels_mut() {
                p.0 = fill;
            }
        }
        img
    }

    /// The image of rectangle `r` alone from a buffer holding its rows (`padded_row`
    /// bytes apart).
    fn crop_of(mapped: &[u8], r: PixelRect, padded_row: u32) -> Result<RgbaImage, RenderError> {
        let (rw, rh) = (r.x1 - r.x0, r.y1 - r.y0);
        let row = (rw * BYTES_PER_TEXEL) as usize;
        let mut pixels = Vec::with_capacity(row * rh as usize);
        for src in mapped.chunks_exact(padded_row as usize).take(rh as usize) {
            pixels.extend_from_slice(&src[..row]);
        }
        RgbaImage::from_raw(rw, rh, pixels)
            .ok_or_else(|| RenderError::Map("the buffer is smaller than the region".into()))
    }

    /// The mapped copy of rectangle `r` (`padded_row` bytes a row) as an image of this
    /// size, `fill` outside it: written into `spare` when given (an image of this size,
    /// `fill` everywhere), its region's rows alone.
    fn image_of(
        &self,
        mapped: &[u8],
        r: PixelRect,
        padded_row: u32,
        fill: [u8; 4],
        spare: Option<RgbaImage>,
    ) -> Result<RgbaImage, RenderError> {
        let (rw, rh) = (r.x1 - r.x0, r.y1 - r.y0);
        let row = (rw * BYTES_PER_TEXEL) as usize;
        if let Some(mut img) = spare.filter(|s| s.dimensions() == (self.width, self.height)) {
            let stride = (self.width * BYTES_PER_TEXEL) as usize;
            let at = (r.x0 * BYTES_PER_TEXEL) as usize;
            let rows = img.chunks_exact_mut(stride).skip(r.y0 as usize);
            for (dst, src) in rows.zip(mapped.chunks_exact(padded_row as usize).take(rh as usize)) {
                dst[at..at + row].copy_from_slice(&src[..row]);
            }
            return Ok(img);
        }
        if (rw, rh) == (self.width, self.height) {
            return Self::crop_of(mapped, r, padded_row);
        }
        // Each byte written once, in order: the background rows above, the region's rows
        // between their background margins, the background rows below.
        let stride = (self.width * BYTES_PER_TEXEL) as usize;
        let at = (r.x0 * BYTES_PER_TEXEL) as usize;
        let background: Vec<u8> = fill.repeat(self.width as usize);
        let mut pixels = Vec::with_capacity(stride * self.height as usize);
        for _ in 0..r.y0 {
            pixels.extend_from_slice(&background);
        }
        for src in mapped.chunks_exact(padded_row as usize).take(rh as usize) {
            pixels.extend_from_slice(&background[..at]);
            pixels.extend_from_slice(&src[..row]);
            pixels.extend_from_slice(&background[at + row..]);
        }
        for _ in r.y0 + rh..self.height {
            pixels.extend_from_slice(&background);
        }
        RgbaImage::from_raw(self.width, self.height, pixels)
            .ok_or_else(|| RenderError::Map("the buffer is smaller than the region".into()))
    }
}

/// [`Readback::read_in`] of several textures (each into its own readback, all of the same
/// size) after one submission of `encoder`: the images in order.
pub fn read_all_in<const N: usize>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    encoder: wgpu::CommandEncoder,
    targets: [(&Readback, &wgpu::Texture); N],
    region: Option<PixelRect>,
    fill: [u8; 4],
    timeout: Duration,
) -> Result<[RgbaImage; N], RenderError> {
    read_all_as(
        device,
        queue,
        encoder,
        targets,
        region,
        fill,
        timeout,
        false,
        std::array::from_fn(|_| None),
    )
    .map(|(images, _)| images)
}

/// As [`read_all_in`], each image only `region` clipped to the target (`None`: all of
/// it), as large as that rectangle, which comes with them: the pixels [`read_all_in`] gives
/// inside it, none of the fill outside it.
pub fn read_all_cropped<const N: usize>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    encoder: wgpu::CommandEncoder,
    targets: [(&Readback, &wgpu::Texture); N],
    region: Option<PixelRect>,
    timeout: Duration,
) -> Result<([RgbaImage; N], PixelRect), RenderError> {
    read_all_as(
        device,
        queue,
        encoder,
        targets,
        region,
        [0; 4],
        timeout,
        true,
        std::array::from_fn(|_| None),
    )
}

/// [`read_all_in`]'s images (`crop` false) or [`read_all_cropped`]'s (`crop` true), with
/// the rectangle read (`region` clipped to the targets); an uncropped image is read into
/// its target's `spares` entry when there is one (see [`Readback::image_of`]).
#[allow(clippy::too_many_arguments)]
fn read_all_as<const N: usize>(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    mut encoder: wgpu::CommandEncoder,
    targets: [(&Readback, &wgpu::Texture); N],
    region: Option<PixelRect>,
    fill: [u8; 4],
    timeout: Duration,
    crop: bool,
    spares: [Option<RgbaImage>; N],
) -> Result<([RgbaImage; N], PixelRect), RenderError> {
    let first = targets[0].0;
    if targets
        .iter()
        .any(|(rb, _)| (rb.width, rb.height) != (first.width, first.height))
    {
        return Err(RenderError::Map("readbacks of different sizes".into()));
    }
    let r = PixelRect::within(region, first.width, first.height);
    let (rw, rh) = (r.x1 - r.x0, r.y1 - r.y0);
    if rw == 0 || rh == 0 {
        // Nothing to copy; the work already in `encoder` still runs.
        let index = queue.submit(Some(encoder.finish()));
        device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: Some(timeout),
            })
            .map_err(|e| RenderError::Poll(e.to_string()))?;
        let mut spares = spares;
        let mut k = 0;
        let images = targets.map(|(rb, _)| {
            let spare = spares[k].take();
            k += 1;
            if crop {
                RgbaImage::new(rw, rh)
            } else {
                spare
                    .filter(|s| s.dimensions() == (rb.width, rb.height))
                    .unwrap_or_else(|| rb.fill_image(fill))
            }
        });
        return Ok((images, r));
    }
    let padded_row = padded_bytes_per_row(rw);
    for (rb, texture) in &targets {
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
                buffer: &rb.buffer,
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
    }
    let index = queue.submit(Some(encoder.finish()));
    let bytes = u64::from(padded_row) * u64::from(rh);
    let (tx, rx) = mpsc::channel();
    for (k, (rb, _)) in targets.iter().enumerate() {
        let tx = tx.clone();
        rb.buffer
            .slice(..bytes)
            .map_async(wgpu::MapMode::Read, move |r| {
                // The receiver may be gone after a timeout; nothing to do then.
                let _ = tx.send((k, r));
            });
    }
    drop(tx);
    let deadline = Instant::now() + timeout;
    let mut mapped = 0;
    while mapped < N {
        match rx.try_recv() {
            Ok((_, Ok(()))) => {
                mapped += 1;
                continue;
            }
            Ok((_, Err(e))) => {
                return Err(RenderError::Map(e.to_string()));
            }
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
            Err(e) => {
                return Err(RenderError::Poll(e.to_string()));
            }
        }
    }
    let mut images = Vec::with_capacity(N);
    let mut failed = None;
    for ((rb, _), spare) in targets.iter().zip(spares) {
        let img = match rb.buffer.slice(..bytes).get_mapped_range() {
            Ok(m) if crop => Readback::crop_of(&m, r, padded_row),
            Ok(m) => rb.image_of(&m, r, padded_row, fill, spare),
            Err(e) => Err(RenderError::Map(e.to_string())),
        };
        rb.buffer.unmap();
        match img {
            Ok(i) => images.push(i),
            Err(e) => failed = failed.or(Some(e)),
        }
    }
    if let Some(e) = failed {
        return Err(e);
    }
    let images = images
        .try_into()
        .map_err(|_| RenderError::Map("an image was not read back".into()))?;
    Ok((images, r))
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
