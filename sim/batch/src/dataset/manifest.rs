//! The dataset's manifest (`dataset.json`) and resuming: which folder can take a
//! dataset, the complete frames `labels.jsonl` lists, the frames' files.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::{DatasetError, DomainRandomization, write_err};

/// The dataset's manifest, `DIR/dataset.json`: which dataset the folder holds. A run
/// resumes a folder whose manifest equals its own and refuses any other.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetManifest {
    /// Scene name.
    pub scene: String,
    /// [`crate::batch::scene_hash`] of the scene.
    pub scene_hash: String,
    /// Master seed.
    pub seed: u64,
    /// Frames of the whole dataset.
    pub frames: u32,
    /// `--randomize-lighting`.
    pub randomize_lighting: bool,
    /// `--randomize-noise`.
    pub randomize_noise: bool,
    /// `--occluded-fraction`.
    pub occluded_fraction: f64,
    /// `--split`.
    pub split: String,
    /// [`RENDER_VERSION`] of the docksim that made it (1 when the manifest has none:
    /// datasets from before the gear's struts and belly).
    #[serde(default = "first_render_version")]
    pub render_version: u32,
    /// `--randomize-materials`, `--randomize-backdrop`, `--distractors`.
    #[serde(default)]
    pub domain: DomainRandomization,
    /// The adapter that drew the frames ([`crate::render::device::choice::identity`]);
    /// `None` in a manifest written before docksim recorded it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub renderer: Option<String>,
}

/// What the frames look like, bumped whenever the same scene, seed and options would
/// render different pixels or labels (so a dataset never resumes into frames of another
/// look): 2 added the gear's struts, axles and belly, the camera bracket, and the light's
/// colour under `--randomize-lighting`.
pub const RENDER_VERSION: u32 = 2;

fn first_render_version() -> u32 {
    1
}

/// The manifest's file name.
pub const MANIFEST: &str = "dataset.json";

/// The per-frame label lines, `DIR/labels.jsonl`: one JSON object per complete frame,
/// appended in one write once the frame's PNG is in place.
pub const LABEL_LINES: &str = "labels.jsonl";

/// Longest label line read back, bytes (a line is 2-40 KB, most of it the RLE mask).
pub(super) const MAX_LABEL_LINE_BYTES: u64 = 1 << 20;

/// Why a folder cannot take a dataset; the message leaves the folder out (the caller,
/// [`DatasetError::Folder`], names it) and an underlying error (I/O, JSON) is the source.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    /// The folder's path holds something else than a folder.
    #[error(transparent)]
    Kind(#[from] crate::output::PathError),
    /// The folder's lock cannot be taken.
    #[error(transparent)]
    Lock(#[from] crate::output::LockError),
    /// The folder holds a dataset's files but no `dataset.json`.
    #[error(
        "holds a dataset without a dataset.json (written before datasets had one, or by another tool) ({}): refusing to mix a dataset into it; use a new or empty folder",
        listing(.names, *.count)
    )]
    Unlabelled {
        /// Its first four entries, sorted.
        names: Vec<String>,
        /// How many entries it holds.
        count: usize,
    },
    /// The folder holds other files and no `dataset.json`.
    #[error(
        "is not empty and holds no dataset.json ({}): refusing to mix a dataset into it; use a new or empty folder",
        listing(.names, *.count)
    )]
    NotEmpty {
        /// Its first four entries, sorted.
        names: Vec<String>,
        /// How many entries it holds.
        count: usize,
    },
    /// Its `dataset.json` cannot be read.
    #[error("{path}")]
    Unreadable {
        /// The manifest.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::input::ReadError,
    },
    /// Its `dataset.json` is not a dataset manifest.
    #[error("{path}: not a dataset manifest, refusing to mix a dataset into the folder")]
    NotAManifest {
        /// The manifest.
        path: PathBuf,
        /// The JSON error.
        #[source]
        source: serde_json::Error,
    },
    /// It holds a dataset of another split.
    #[error(
        "holds another dataset (split {}); this one is split {}: use another --out",
        crate::scene::printable(.old),
        crate::scene::printable(.new)
    )]
    OtherSplit {
        /// The folder's split.
        old: String,
        /// This dataset's.
        new: String,
    },
    /// It holds a dataset of another [`RENDER_VERSION`].
    #[error(
        "holds a dataset rendered by another docksim (render version {old}; this one renders version {new}, see `RENDER_VERSION`): its frames would not match; use another --out"
    )]
    OtherRenderVersion {
        /// The folder's render version.
        old: u32,
        /// This docksim's.
        new: u32,
    },
    /// It holds frames drawn on another adapter (another rasterizer, or another version
    /// of its driver): they differ pixel for pixel.
    #[error(
        "holds frames drawn on {}; this docksim would draw on {}: frames of two rasterizers differ pixel for pixel, so one dataset would mix them; resume on that adapter (`docksim adapters`, `WGPU_ADAPTER_NAME`, `WGPU_BACKEND`) or use another --out",
        crate::scene::printable(.old),
        crate::scene::printable(.new)
    )]
    OtherRenderer {
        /// The folder's.
        old: String,
        /// This docksim's.
        new: String,
    },
    /// It holds a dataset of another domain randomization.
    #[error(
        "holds another dataset (domain randomization {old:?}); this one is {new:?}: use another --out"
    )]
    OtherDomain {
        /// The folder's.
        old: DomainRandomization,
        /// This dataset's.
        new: DomainRandomization,
    },
    /// It holds another dataset (scene, seed, frames or options).
    #[error(
        "holds another dataset ({}); this one is {}: use another --out",
        describe(.old),
        describe(.new)
    )]
    Other {
        /// The folder's manifest.
        old: Box<DatasetManifest>,
        /// This dataset's.
        new: Box<DatasetManifest>,
    },
}

/// A folder's first entries for a message: "a, b, c, d, ..." (made printable).
fn listing(names: &[String], count: usize) -> String {
    format!(
        "{}{}",
        crate::scene::printable(&names.join(", ")),
        if count > 4 { ", ..." } else { "" }
    )
}

/// A manifest for a message: its scene, seed, frames and options.
fn describe(m: &DatasetManifest) -> String {
    format!(
        "scene {} {}, seed {}, {} frames, lighting {}, noise {}, occluded {}",
        crate::scene::printable(&m.scene),
        m.scene_hash,
        m.seed,
        m.frames,
        m.randomize_lighting,
        m.randomize_noise,
        m.occluded_fraction
    )
}

/// Whether `out` can take the dataset `m`: `Ok(false)` for a new (or empty) folder,
/// `Ok(true)` for this same dataset to resume, `Err` for anything else.
pub(super) fn dataset_folder(out: &Path, m: &DatasetManifest) -> Result<bool, FolderError> {
    let Ok(entries) = fs::read_dir(out) else {
        return Ok(false);
    };
    let mut names: Vec<String> = entries
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != crate::output::LOCK_FILE)
        .collect();
    if names.is_empty() {
        return Ok(false);
    }
    let mpath = out.join(MANIFEST);
    if fs::symlink_metadata(&mpath).is_err() {
        names.sort();
        let count = names.len();
        let unlabelled = names
            .iter()
            .any(|n| n == "coco_keypoints.json" || n == "000000");
        names.truncate(4);
        return Err(if unlabelled {
            FolderError::Unlabelled { names, count }
        } else {
            FolderError::NotEmpty { names, count }
        });
    }
    let bytes =
        crate::input::read_bounded(&mpath, crate::input::MAX_MANIFEST_BYTES, "dataset manifest")
            .map_err(|source| FolderError::Unreadable {
                path: mpath.clone(),
                source,
            })?;
    let old: DatasetManifest =
        serde_json::from_slice(&bytes).map_err(|source| FolderError::NotAManifest {
            path: mpath.clone(),
            source,
        })?;
    let clash = crate::batch::renderers_clash(old.renderer.as_deref(), m.renderer.as_deref());
    // Compared but for the renderer (a manifest from before it was recorded has none:
    // its frames are adopted).
    let old = DatasetManifest {
        renderer: m.renderer.clone(),
        ..old
    };
    if old != *m && old.split != m.split {
        return Err(FolderError::OtherSplit {
            old: old.split,
            new: m.split.clone(),
        });
    }
    if old != *m && old.render_version != m.render_version {
        return Err(FolderError::OtherRenderVersion {
            old: old.render_version,
            new: m.render_version,
        });
    }
    if old != *m && old.domain != m.domain {
        return Err(FolderError::OtherDomain {
            old: old.domain,
            new: m.domain,
        });
    }
    if old != *m {
        return Err(FolderError::Other {
            old: Box::new(old),
            new: Box::new(m.clone()),
        });
    }
    if let Some((old, new)) = clash {
        return Err(FolderError::OtherRenderer { old, new });
    }
    Ok(true)
}

/// The complete frames of `DIR/labels.jsonl` (by frame index): a line whose frame is
/// outside the dataset is refused; a line cut by a crash, or whose PNG is missing, is
/// skipped (that frame is made again).
pub(super) fn read_label_lines(
    path: &Path,
    scene_dir: &Path,
    frames: u32,
) -> Result<BTreeMap<u32, Value>, DatasetError> {
    let mut out = BTreeMap::new();
    if fs::symlink_metadata(path).is_err() {
        return Ok(out);
    }
    let max = (u64::from(frames) + 16) * MAX_LABEL_LINE_BYTES;
    let bytes = crate::input::read_bounded(path, max, "label file").map_err(|source| {
        DatasetError::ReadBack {
            path: path.to_owned(),
            source,
        }
    })?;
    for (n, line) in bytes.split(|&b| b == b'\n').enumerate() {
        if line.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        let Ok(v) = serde_json::from_slice::<Value>(line) else {
            eprintln!(
                "{}: line {} unreadable (cut by a crash?), its frame will be made again",
                path.display(),
                n + 1
            );
            continue;
        };
        let Some(k) = v["frame"].as_u64().and_then(|k| u32::try_from(k).ok()) else {
            return Err(write_err(
                path,
                format!("line {}: no frame index: not this dataset's", n + 1),
            ));
        };
        if k >= frames {
            return Err(write_err(
                path,
                format!(
                    "line {}: frame {k} is outside this dataset of {frames} frames: refusing to adopt it",
                    n + 1
                ),
            ));
        }
        if frame_paths(scene_dir, k).iter().all(|p| p.is_file()) {
            out.entry(k).or_insert(v);
        }
    }
    Ok(out)
}

/// Frame `k`'s PNG, in `000000/rgb/`.
pub(super) fn frame_file(k: u32) -> String {
    format!("{k:06}.png")
}

/// The image folders of a scene, in [`frame_paths`] order.
pub(super) const IMAGE_DIRS: [&str; 4] = ["rgb", "depth", "mask", "mask_visib"];

/// Frame `k`'s files: rgb, depth, then the mask and visible mask of its one object
/// instance (gt id 0, BOP's `{im_id:06d}_{gt_id:06d}.png`).
pub(super) fn frame_paths(scene_dir: &Path, k: u32) -> [PathBuf; 4] {
    [
        scene_dir.join("rgb").join(frame_file(k)),
        scene_dir.join("depth").join(frame_file(k)),
        scene_dir.join("mask").join(format!("{k:06}_000000.png")),
        scene_dir
            .join("mask_visib")
            .join(format!("{k:06}_000000.png")),
    ]
}

/// Checks a split name: a plain folder name.
pub(super) fn check_split(split: &str) -> Result<(), DatasetError> {
    let ok = !split.is_empty()
        && split.len() <= 64
        && split
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
        && split != "models";
    if ok {
        Ok(())
    } else {
        Err(DatasetError::Option(format!(
            "--split {}: must be 1-64 letters, digits, '_' or '-' (and not `models`)",
            crate::scene::printable(split)
        )))
    }
}
