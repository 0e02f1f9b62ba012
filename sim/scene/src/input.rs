//! Bounded reads of input files: a reader never follows a device, a FIFO or a socket
//! (`/dev/zero`, `/dev/stdin`), never reads more than a stated cap, and never decodes an
//! image before its header says it has the size the scene's camera expects.
//!
//! Peak memory of a read is therefore bounded by the cap (plus, for an image, one decoded
//! frame of the camera's size): [`MAX_SCENE_BYTES`] for a scene, [`MAX_MANIFEST_BYTES`] for
//! a batch, merge or dataset manifest, [`MAX_IMAGE_BYTES`] for a frame's file and
//! `width × height × 4` bytes of camera pixels for its decode (5.2 MB for 1280×1024).

use std::fs;
use std::io::Read;
use std::path::Path;

use image::RgbaImage;

/// Largest scene file read, bytes (4 MiB: the shipped scenes are under 10 KB, and even a
/// scene with every motion at its 64 sinusoids per axis stays under 100 KB).
pub const MAX_SCENE_BYTES: u64 = 4 << 20;

/// Largest manifest or record (`batch.json`, `merge.json`, `dataset.json`) read, bytes.
pub const MAX_MANIFEST_BYTES: u64 = 1 << 20;

/// Largest image file read by `locate`, bytes (64 MiB: an uncompressed 16-bit RGBA PNG of
/// the largest 16384-pixel-wide camera row by 1024 rows is 128 MiB, any real frame of the
/// shipped 1280×1024 camera is under 4 MiB).
pub const MAX_IMAGE_BYTES: u64 = 64 << 20;

/// What `path` is, when it is not a regular file (`None` when it is one).
fn not_regular(m: &fs::Metadata) -> Option<&'static str> {
    (!m.is_file()).then(|| kind(&m.file_type()))
}

/// Human size of a byte cap (`4 MiB`).
fn size(bytes: u64) -> String {
    if bytes >= 1 << 20 {
        format!("{} MiB", bytes >> 20)
    } else {
        format!("{} KiB", bytes >> 10)
    }
}

/// Why a bounded read ([`read_bounded`]) failed. The message leaves the path out (the
/// caller names it); an I/O error is the [`source`](std::error::Error::source), not
/// repeated in the message (an error chain, as `docksim` prints errors, gives it once).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file's metadata or contents could not be read.
    #[error("cannot read the {what}")]
    Io {
        /// The file's role ("scene file").
        what: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Not a regular file: a device, a FIFO, a socket, a folder.
    #[error("is {kind}, not a regular file: refusing to read it as the {what}")]
    NotRegular {
        /// What it is ("a FIFO"; [`kind`]).
        kind: &'static str,
        /// The file's role.
        what: String,
    },
    /// Larger than the cap.
    #[error("is {len} bytes, larger than the {} a {what} may be", size(*.max))]
    TooLarge {
        /// The file's size, bytes.
        len: u64,
        /// The cap, bytes.
        max: u64,
        /// The file's role.
        what: String,
    },
    /// The file grew past the cap while it was read.
    #[error("grew past the {} a {what} may be while it was read", size(*.max))]
    Grew {
        /// The cap, bytes.
        max: u64,
        /// The file's role.
        what: String,
    },
}

/// The bytes of `path`, at most `max` of them; `Err` (without the path) when it is not a
/// regular file, cannot be read, or holds more than `max` bytes. `what` names the file's
/// role in the messages ("scene file").
pub fn read_bounded(path: &Path, max: u64, what: &str) -> Result<Vec<u8>, ReadError> {
    let io = |source| ReadError::Io {
        what: what.to_owned(),
        source,
    };
    let not_a_file = |kind| ReadError::NotRegular {
        kind,
        what: what.to_owned(),
    };
    // Before opening: opening a FIFO for reading would block until a writer comes.
    let m = fs::metadata(path).map_err(io)?;
    if let Some(kind) = not_regular(&m) {
        return Err(not_a_file(kind));
    }
    let f = fs::File::open(path).map_err(io)?;
    // Again on the open file: the path may have been replaced in between.
    let m = f.metadata().map_err(io)?;
    if let Some(kind) = not_regular(&m) {
        return Err(not_a_file(kind));
    }
    if m.len() > max {
        return Err(ReadError::TooLarge {
            len: m.len(),
            max,
            what: what.to_owned(),
        });
    }
    let mut buf = Vec::with_capacity(usize::try_from(m.len()).unwrap_or(0));
    f.take(max + 1).read_to_end(&mut buf).map_err(io)?;
    if buf.len() as u64 > max {
        return Err(ReadError::Grew {
            max,
            what: what.to_owned(),
        });
    }
    Ok(buf)
}

/// Why [`read_frame`] refused a frame; the message leaves the path out (the caller names
/// it).
///
/// Unlike [`ReadError`], each message includes its cause's (`docksim locate` prints this
/// error alone, not as a chain): the cause is also the
/// [`source`](std::error::Error::source), for a caller that wants it typed; print one or
/// the other.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The file could not be read (bounded: [`read_bounded`]).
    #[error("{}", crate::issue::chain(.0))]
    Read(#[from] ReadError),
    /// The file is empty.
    #[error("the file is empty, not an image")]
    Empty,
    /// The image's format could not be guessed.
    #[error("not a PNG or JPEG image: {0}")]
    Guess(#[source] std::io::Error),
    /// An image of another format.
    #[error("not a PNG or JPEG image (the file holds {0:?}, which locate does not read)")]
    OtherFormat(image::ImageFormat),
    /// Not an image format the image crate knows.
    #[error("not a PNG or JPEG image: unknown format")]
    UnknownFormat,
    /// The header could not be read.
    #[error("not a PNG or JPEG image: its header is unreadable: {0}")]
    Header(#[source] image::ImageError),
    /// The header declares another size than the camera's.
    #[error(
        "the frame is {width}×{height} but the camera is {camera_width}×{camera_height} (refused from its header, before decoding)"
    )]
    Size {
        /// The frame's width, pixels.
        width: u32,
        /// The frame's height, pixels.
        height: u32,
        /// The camera's width, pixels.
        camera_width: u32,
        /// The camera's height, pixels.
        camera_height: u32,
    },
    /// The image could not be decoded.
    #[error("not a PNG or JPEG image: {0}")]
    Decode(#[source] image::ImageError),
}

/// A camera frame (PNG or JPEG) of exactly `width × height` pixels, as RGBA: the file is
/// read with [`read_bounded`] ([`MAX_IMAGE_BYTES`]), its header checked against the size
/// before anything is decoded, and the decode held to that size by the image crate's
/// limits. `Err` without the path.
pub fn read_frame(path: &Path, width: u32, height: u32) -> Result<RgbaImage, FrameError> {
    let bytes = read_bounded(path, MAX_IMAGE_BYTES, "image")?;
    if bytes.is_empty() {
        return Err(FrameError::Empty);
    }
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(&bytes[..]))
            .with_guessed_format()
            .map_err(FrameError::Guess)
    };
    let r = reader()?;
    match r.format() {
        Some(image::ImageFormat::Png | image::ImageFormat::Jpeg) => {}
        Some(f) => return Err(FrameError::OtherFormat(f)),
        None => return Err(FrameError::UnknownFormat),
    }
    let (w, h) = r.into_dimensions().map_err(FrameError::Header)?;
    if (w, h) != (width, height) {
        return Err(FrameError::Size {
            width: w,
            height: h,
            camera_width: width,
            camera_height: height,
        });
    }
    let mut r = reader()?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(width);
    limits.max_image_height = Some(height);
    // The decoded frame at up to 16 bits × 4 channels, and its RGBA copy.
    limits.max_alloc = Some(u64::from(width) * u64::from(height) * 8 + (1 << 20));
    r.limits(limits);
    let img = r.decode().map_err(FrameError::Decode)?;
    Ok(img.into_rgba8())
}

/// What a path of this type is, in words ("a FIFO", "a folder").
pub fn kind(ft: &fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() {
            return "a FIFO";
        }
        if ft.is_socket() {
            return "a socket";
        }
        if ft.is_char_device() {
            return "a character device";
        }
        if ft.is_block_device() {
            return "a block device";
        }
    }
    if ft.is_dir() {
        return "a folder";
    }
    if ft.is_file() {
        return "a regular file";
    }
    "not a regular file"
}
