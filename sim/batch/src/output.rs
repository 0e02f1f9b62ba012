//! Checks on output paths before anything is written: a writer never replaces a device,
//! a FIFO, a socket or a folder with a regular file, and a folder output is a folder.

use std::fs;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// The lock file of a batch, merge or dataset folder: one writer per folder.
pub const LOCK_FILE: &str = ".docksim.lock";

/// Why a folder's lock ([`lock_folder`]) cannot be taken. The message leaves the path
/// out ([`LockError::path`] gives it: the lock file, or the folder when another process
/// holds it); an I/O error is the source, not repeated in the message.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// The lock file's path is taken by something else than a regular file.
    #[error("cannot use the lock file")]
    NotAFile {
        /// The lock file.
        path: PathBuf,
        /// What it is instead.
        #[source]
        source: PathError,
    },
    /// The lock file cannot be opened.
    #[error("cannot open the lock file")]
    Open {
        /// The lock file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Another process holds the lock.
    #[error(
        "folder in use by {by}: one batch, merge or dataset per folder at a time (lock {}); wait for it or use another --out",
        lock.display()
    )]
    InUse {
        /// The folder.
        dir: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// Who holds it ("another docksim (PID 4242)").
        by: String,
    },
    /// Locking failed.
    #[error("cannot lock the folder")]
    Lock {
        /// The lock file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl LockError {
    /// The path the error is about: the lock file, or the folder when another process
    /// holds it.
    pub fn path(&self) -> &Path {
        match self {
            Self::NotAFile { path, .. } | Self::Open { path, .. } | Self::Lock { path, .. } => path,
            Self::InUse { dir, .. } => dir,
        }
    }
}

/// Holds `dir`'s advisory lock (the file [`LOCK_FILE`], holding the holder's PID) until
/// dropped; refused when another process holds it.
pub fn lock_folder(dir: &Path) -> Result<fs::File, LockError> {
    let path = dir.join(LOCK_FILE);
    check_file(&path).map_err(|source| LockError::NotAFile {
        path: path.clone(),
        source,
    })?;
    let mut f = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|source| LockError::Open {
            path: path.clone(),
            source,
        })?;
    match f.try_lock() {
        Ok(()) => {}
        Err(fs::TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = (&mut f).take(64).read_to_string(&mut pid);
            let pid = pid.trim();
            let by = if pid.is_empty() || pid.len() > 20 {
                "another docksim".to_owned()
            } else {
                format!("another docksim (PID {})", crate::scene::printable(pid))
            };
            return Err(LockError::InUse {
                dir: dir.to_owned(),
                lock: path,
                by,
            });
        }
        Err(fs::TryLockError::Error(source)) => {
            return Err(LockError::Lock { path, source });
        }
    }
    let _ = f.set_len(0);
    let _ = f.write_all(format!("{}\n", std::process::id()).as_bytes());
    Ok(f)
}

/// Why a path cannot take an output ([`check_file`], [`check_dir`]): something else is
/// there. The message leaves the path out (the caller names it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PathError {
    /// A folder is meant, and something else is there.
    #[error("exists and is {kind}, not a folder: refusing to write into it")]
    NotAFolder {
        /// What is there ("a FIFO"; [`crate::input::kind`]).
        kind: &'static str,
    },
    /// A regular file is meant, and something else is there.
    #[error("exists and is {kind}, not a regular file: refusing to replace it")]
    NotAFile {
        /// What is there ("a folder", "a character device").
        kind: &'static str,
    },
}

/// `Err` when `path` exists and is not a regular file (a symbolic link is followed: one
/// to a device is refused too).
pub fn check_file(path: &Path) -> Result<(), PathError> {
    check_is(path, false)
}

/// `Err` when `path` exists and is not a folder.
pub fn check_dir(path: &Path) -> Result<(), PathError> {
    check_is(path, true)
}

fn check_is(path: &Path, folder: bool) -> Result<(), PathError> {
    let Ok(m) = fs::metadata(path) else {
        return Ok(());
    };
    let kind = crate::input::kind(&m.file_type());
    match (folder, m.is_dir(), m.is_file()) {
        (true, true, _) | (false, _, true) => Ok(()),
        (true, ..) => Err(PathError::NotAFolder { kind }),
        (false, ..) => Err(PathError::NotAFile { kind }),
    }
}

/// Why a file name does not name an image format ([`image_format_of`]); the message
/// leaves the path out.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageFormatError {
    /// An extension that is not an image format's.
    #[error("unknown image extension `.{}`: use .png or .jpg/.jpeg", .0.escape_default())]
    Unknown(String),
    /// No extension (or one that is not UTF-8).
    #[error("has no extension: use .png or .jpg/.jpeg")]
    Missing,
}

/// The image format `path`'s extension names: PNG for `.png`, JPEG for `.jpg` and
/// `.jpeg` (any case); `Err` for any other extension or none, so that a file never holds
/// another format than its name says.
pub fn image_format_of(path: &Path) -> Result<image::ImageFormat, ImageFormatError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => Ok(image::ImageFormat::Png),
        Some("jpg" | "jpeg") => Ok(image::ImageFormat::Jpeg),
        Some(other) => Err(ImageFormatError::Unknown(other.to_owned())),
        None => Err(ImageFormatError::Missing),
    }
}

/// Where long work (a batch, a dataset) reports how far it is: the CLI draws a progress
/// bar on a terminal; a library user may count, log, or ignore it. Every method has a
/// default that does nothing.
pub trait Progress: Send + Sync {
    /// The work begins: `total` items of `unit` ("runs", "frames").
    fn start(&self, _unit: &str, _total: u64) {}
    /// `n` more items are done; `message` says something about the last (an outcome).
    fn advance(&self, _n: u64, _message: &str) {}
    /// The work ended (done or stopped).
    fn finish(&self) {}
}

/// An optional [`Progress`] in options structs (none by default). Two sinks always
/// compare equal: where progress goes is not part of what is computed.
#[derive(Clone, Default)]
pub struct ProgressSink(Option<std::sync::Arc<dyn Progress>>);

impl ProgressSink {
    /// Reports to `p`.
    pub fn new(p: std::sync::Arc<dyn Progress>) -> Self {
        Self(Some(p))
    }

    /// See [`Progress::start`].
    pub fn start(&self, unit: &str, total: u64) {
        if let Some(p) = &self.0 {
            p.start(unit, total);
        }
    }

    /// See [`Progress::advance`].
    pub fn advance(&self, n: u64, message: &str) {
        if let Some(p) = &self.0 {
            p.advance(n, message);
        }
    }

    /// See [`Progress::finish`].
    pub fn finish(&self) {
        if let Some(p) = &self.0 {
            p.finish();
        }
    }
}

impl std::fmt::Debug for ProgressSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "ProgressSink(some)"
        } else {
            "ProgressSink(none)"
        })
    }
}

impl PartialEq for ProgressSink {
    fn eq(&self, _other: &Self) -> bool {
        true
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
/// A target that exists and is not a regular file (a device, a FIFO, a folder) is refused.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    check_file(path).map_err(std::io::Error::other)?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if written.is_err() {
        // A write that failed (a full disk) leaves no `.partial` behind.
        let _ = fs::remove_file(&tmp);
    }
    written
}
