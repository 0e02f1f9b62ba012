//! Synthetic camera datasets with labels (`docksim dataset`): frames of the testbed placed
//! at random poses, in BOP's scenewise layout plus a COCO keypoints file.
//!
//! Layout of `DIR` (the conventions are restated in `DIR/README.md`, written with it):
//!
//! ```text
//! DIR/README.md
//! DIR/dataset.json                 the manifest: scene (name, hash), seed, frames, options, split
//! DIR/dataset_info.json            the manifest plus the crate's version and conventions
//! DIR/camera.json                  BOP's dataset camera (fx, fy, cx, cy, size, depth_scale, cam_dist)
//! DIR/labels.jsonl                 one line per complete frame: its BOP and COCO entries
//! DIR/coco_keypoints.json          COCO keypoints + RLE segmentation of the whole dataset
//! DIR/models/obj_000001.ply        the gear's four tires, closed, gear frame O2, mm
//! DIR/models/models_info.json      diameter, extent, symmetries_discrete
//! DIR/SPLIT/000000/rgb/000000.png ...          the frames (PNG, RGB 8 bit)
//! DIR/SPLIT/000000/depth/000000.png ...        depth (PNG 16 bit, × depth_scale = mm)
//! DIR/SPLIT/000000/mask/000000_000000.png ...  the gear's silhouette, unoccluded (0/255)
//! DIR/SPLIT/000000/mask_visib/000000_000000.png  its visible part (0/255)
//! DIR/SPLIT/000000/scene_camera.json     cam_K, depth_scale, cam_dist, docksim_render
//! DIR/SPLIT/000000/scene_gt.json         cam_R_m2c (row-major), cam_t_m2c (mm): gear → camera
//! DIR/SPLIT/000000/scene_gt_info.json    BOP calc_gt_info's boxes, counts and visib_fract
//! DIR/SPLIT/000000/scene_gt_coco.json    the COCO file with paths relative to the scene
//! ```
//!
//! SPLIT is `--split` (default `train_pbr`).
//!
//! Frame k's randomness comes from ChaCha8 seeded with the master seed, stream k: the same
//! seed gives identical files, and any frame can be regenerated alone. Every file is
//! written to a temporary name and renamed (a failed write removes its temporary file).
//!
//! **Interrupted and resumed.** A frame's line is appended to `labels.jsonl`, in one
//! write, once its four PNGs (rgb, depth, mask, mask_visib) are in place: an interrupted dataset's `labels.jsonl` lists exactly
//! its complete frames, each with every label the final files give it. Running the same
//! command (same scene, seed, frames and options: `dataset.json`) into the same folder
//! resumes it, making only the missing frames; the BOP and COCO files are written, from
//! the lines, once every frame is complete, identical to those of an uninterrupted run.
//! Any other non-empty folder (another dataset's, one without `dataset.json`) is refused,
//! one run writes a folder at a time (`.docksim.lock`, held by the `docksim dataset`
//! process; its worker processes write only into the folder it holds locked, and stop
//! when it ends), and the first write error stops the run.
//!
//! **Where the frames are made.** The CLI makes them in one worker process a core
//! (`docksim dataset-worker`, see `workers.rs`), each with its own rasterizer; a library
//! caller, in the threads of its own process ([`DatasetOptions::workers`]). The files are
//! the same, byte for byte.

mod bop;
mod coco;
mod domain;
mod generate;
mod images;
mod labels;
mod manifest;
mod pipeline;
mod readme;
#[cfg(test)]
mod tests;
mod workers;

use std::path::{Path, PathBuf};

use crate::render::RenderError;
use crate::world::testbed::TestbedError;

pub use bop::{SYMMETRY_X180, cam_dist_opencv, cam_k_opencv, frame_labels_json, gear_model_mesh};
pub use coco::{FLIP_PAIRS, KPT_OKS_SIGMAS, coco_rle, coco_rle_within};
pub use domain::{DomainRandomization, MAX_DISTRACTORS};
pub use generate::{LabelPasses, frame_label_passes, frame_label_passes_cropped, generate};
pub use images::{encode_png, encode_rgb_png, write_image_atomic, write_png_atomic};
pub use labels::{
    DEPTH_SCALE, FrameLabels, depth_image, label_frame, tire_ids, tire_ids_cropped, tire_ids_in,
};
pub use manifest::{DatasetManifest, FolderError, LABEL_LINES, MANIFEST, RENDER_VERSION};
pub use pipeline::StageTimes;
pub use workers::{WORKER_COMMAND, serve as serve_worker};

/// BOP object id of the gear.
pub const GEAR_OBJ_ID: u32 = 1;
/// The COCO keypoints, in order.
pub const KEYPOINT_NAMES: [&str; 7] = [
    "A",
    "B",
    "C",
    "tire_front_right",
    "tire_front_left",
    "tire_b",
    "tire_c",
];

/// What `docksim dataset` does. Serialized (for a dataset's worker processes) without
/// `progress` and `workers`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetOptions {
    /// Number of frames.
    pub frames: u32,
    /// Master seed.
    pub seed: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Randomize the light's direction and strengths per frame.
    pub randomize_lighting: bool,
    /// Randomize the pixel noise σ per frame (0..4 grey levels) on top of the scene's.
    pub randomize_noise: bool,
    /// Fraction of frames whose chaser stands raised and level toward the docking pose
    /// without the plan's tilt, its gripper hiding part of the tires.
    pub occluded_fraction: f64,
    /// Where progress goes (nowhere by default).
    #[serde(skip)]
    pub progress: crate::output::ProgressSink,
    /// BOP split folder the scene goes in (`DIR/SPLIT/000000/`); [`DEFAULT_SPLIT`].
    pub split: String,
    /// Domain randomization beyond light and noise (materials, backdrop, distractors).
    pub domain: DomainRandomization,
    /// Where the frames are made: threads of this process (the default), or worker
    /// processes of this executable (`docksim dataset-worker`; the CLI's default), each
    /// with its own rasterizer. The files are the same either way.
    #[serde(skip)]
    pub workers: crate::batch::Workers,
}

/// Most frames in one dataset (`--frames`).
pub const MAX_FRAMES: u32 = 1_000_000;

/// The split a dataset goes in unless `--split` names another: BOP's name for
/// physically-based synthetic training images.
pub const DEFAULT_SPLIT: &str = "train_pbr";

/// What a run produced.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DatasetSummary {
    /// Frames in the dataset.
    pub frames: u32,
    /// Frames already complete in the folder (a resumed dataset), not made again.
    pub resumed: u32,
    /// Wall time, s.
    pub wall_s: f64,
    /// Frames made per second this run, PNG writes included.
    pub frames_per_s: f64,
    /// Median time to place and render one frame (colour with its camera effects, two
    /// label passes, the solids) on a render thread, ms.
    pub median_frame_ms: f64,
    /// The adapter.
    pub adapter: String,
    /// Where the time went, summed over the frames made.
    pub stages: StageTimes,
    /// The worker processes the frames were made in (0: threads of this process).
    pub processes: u32,
}

/// Why a dataset run failed.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The output folder cannot be used.
    #[error("output folder {path}: {reason}")]
    Output {
        /// The folder or file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A bad option.
    #[error("{0}")]
    Option(String),
    /// A dataset worker process failed (its error, as it said it), or broke its
    /// protocol.
    #[error("{0}")]
    Worker(String),
    /// The scene cannot be placed.
    #[error(transparent)]
    Testbed(#[from] TestbedError),
    /// The scene's geometry check failed.
    #[error(transparent)]
    Check(#[from] crate::check::CheckError),
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The run stopped at its first write error.
    #[error(
        "{error}: stopped at this first write error after {rendered} frames rendered this run ({written} written with their labels; run the same command again to resume)"
    )]
    Stopped {
        /// The first error.
        error: Box<DatasetError>,
        /// Frames rendered this run.
        rendered: u32,
        /// Frames written (PNG and label line) this run.
        written: u32,
    },
    /// The output folder cannot take the dataset.
    #[error("output folder {path}")]
    Folder {
        /// The folder (or its lock file).
        path: PathBuf,
        /// Why.
        #[source]
        source: FolderError,
    },
    /// A file of the dataset is taken by something else than a regular file.
    #[error("writing {path}")]
    NotAFile {
        /// The file.
        path: PathBuf,
        /// What it is instead.
        #[source]
        source: crate::output::PathError,
    },
    /// A file of the dataset (the label lines) cannot be read back.
    #[error("writing {path}")]
    ReadBack {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: crate::input::ReadError,
    },
    /// A frame could not be written (the frames before it are complete and labelled).
    #[error("writing {path}: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> DatasetError {
    DatasetError::Write {
        path: path.to_owned(),
        reason: e.to_string(),
    }
}

pub use crate::output::write_atomic;
