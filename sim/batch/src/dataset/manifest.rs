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
const MAX_LABEL_LINE_BYTES: u64 = 1 << 20;

/// Whether `out` can take the dataset `m`: `Ok(false)` for a new (or empty) folder,
/// `Ok(true)` for this same dataset to resume, `Err(why)` for anything else.
pub(super) fn dataset_folder(out: &Path, m: &DatasetManifest) -> Result<bool, String> {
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
        let shown = names.iter().take(4).cloned().collect::<Vec<_>>().join(", ");
        let what = if names
            .iter()
            .any(|n| n == "coco_keypoints.json" || n == "000000")
        {
            "holds a dataset without a dataset.json (written before datasets had one, or by another tool)"
        } else {
            "is not empty and holds no dataset.json"
        };
        return Err(format!(
            "{what} ({}{}): refusing to mix a dataset into it; use a new or empty folder",
            crate::scene::printable(&shown),
            if names.len() > 4 { ", ..." } else { "" }
        ));
    }
    let bytes =
        crate::input::read_bounded(&mpath, crate::input::MAX_MANIFEST_BYTES, "dataset manifest")
            .map_err(|why| format!("{}: {why}", mpath.display()))?;
    let old: DatasetManifest = serde_json::from_slice(&bytes).map_err(|e| {
        format!(
            "{}: not a dataset manifest ({e}): refusing to mix a dataset into the folder",
            mpath.display()
        )
    })?;
    if old != *m && old.split != m.split {
        return Err(format!(
            "holds another dataset (split {}); this one is split {}: use another --out",
            crate::scene::printable(&old.split),
            crate::scene::printable(&m.split)
        ));
    }
    if old != *m && old.render_version != m.render_version {
        return Err(format!(
            "holds a dataset rendered by another docksim (render version {}; this one renders \
             version {}, see `RENDER_VERSION`): its frames would not match; use another --out",
            old.render_version, m.render_version
        ));
    }
    if old != *m && old.domain != m.domain {
        return Err(format!(
            "holds another dataset (domain randomization {:?}); this one is {:?}: use another --out",
            old.domain, m.domain
        ));
    }
    if old != *m {
        return Err(format!(
            "holds another dataset (scene {} {}, seed {}, {} frames, lighting {}, noise {}, occluded {}); \
             this one is scene {} {}, seed {}, {} frames, lighting {}, noise {}, occluded {}: use another --out",
            crate::scene::printable(&old.scene),
            old.scene_hash,
            old.seed,
            old.frames,
            old.randomize_lighting,
            old.randomize_noise,
            old.occluded_fraction,
            crate::scene::printable(&m.scene),
            m.scene_hash,
            m.seed,
            m.frames,
            m.randomize_lighting,
            m.randomize_noise,
            m.occluded_fraction
        ));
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
    let bytes =
        crate::input::read_bounded(path, max, "label file").map_err(|why| write_err(path, why))?;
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
