//! A batch's manifest (`batch.json`), its runs read back (each line checked against the
//! manifest), and its folder's lock.

use std::fs;
use std::io::BufRead;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{BatchError, RunLine, io_err, run_seed};

/// The manifest `batch.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Scene name.
    pub scene: String,
    /// [`scene_hash`](super::scene_hash).
    pub scene_hash: String,
    /// Master seed.
    pub master_seed: u64,
    /// Runs of the whole batch.
    pub runs: u64,
    /// Prediction override (`None`: the scene's).
    pub prediction: Option<bool>,
    /// Shard index and count (`[0, 1]`: the whole batch).
    pub shard: [u64; 2],
    /// [`MODEL_VERSION`](super::MODEL_VERSION) of the docksim that ran it (1 when the
    /// manifest has none).
    #[serde(default = "first_model_version")]
    pub model_version: u32,
    /// The adapter that drew the frames ([`crate::render::device::choice::identity`]);
    /// `None` in a manifest written before docksim recorded it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub renderer: Option<String>,
}

impl Manifest {
    /// The two renderers when runs of `self` and of `other` (two shards, or a folder and
    /// a resume) cannot be mixed on their account: both known and not the same (frames of
    /// two rasterizers differ pixel for pixel).
    pub fn renderer_clash(&self, other: &Manifest) -> Option<(String, String)> {
        renderers_clash(self.renderer.as_deref(), other.renderer.as_deref())
    }
}

/// Two recorded renderers (a batch's or a dataset's, and this docksim's), when both are
/// known and not the same: frames of the two cannot be mixed.
pub(crate) fn renderers_clash(old: Option<&str>, new: Option<&str>) -> Option<(String, String)> {
    match (old, new) {
        (Some(a), Some(b)) if a != b => Some((a.to_owned(), b.to_owned())),
        _ => None,
    }
}

fn first_model_version() -> u32 {
    1
}

/// Holds `dir`'s advisory lock until dropped (see [`crate::output::lock_folder`]).
pub(super) fn lock_folder(dir: &Path) -> Result<fs::File, BatchError> {
    Ok(crate::output::lock_folder(dir)?)
}

/// Reads and parses a `batch.json`.
pub(super) fn read_manifest(path: &Path) -> Result<Manifest, BatchError> {
    let bytes =
        crate::input::read_bounded(path, crate::input::MAX_MANIFEST_BYTES, "batch manifest")
            .map_err(|source| BatchError::Read {
                path: path.to_owned(),
                source,
            })?;
    let text = String::from_utf8(bytes).map_err(|_| io_err(path, "not UTF-8 text"))?;
    serde_json::from_str(&text).map_err(|e| io_err(path, format!("not a batch manifest: {e}")))
}

/// Why `r` does not belong to the batch `m` names, if it does not.
fn foreign_line(r: &RunLine, m: &Manifest) -> Option<String> {
    if r.index >= m.runs {
        return Some(format!(
            "run index {} is outside this batch of {} runs (batch.json)",
            r.index, m.runs
        ));
    }
    let want = run_seed(m.master_seed, r.index);
    if r.seed != want {
        return Some(format!(
            "run {} has seed {}, but batch.json's master seed {} gives {want}: the line is another batch's",
            r.index, r.seed, m.master_seed
        ));
    }
    let [i, n] = m.shard;
    if n > 0 && r.index % n != i {
        return Some(format!(
            "run {} is not in shard {i} of {n} (batch.json)",
            r.index
        ));
    }
    None
}

/// The runs of `path`, each checked against the manifest `m`: a line of another batch
/// (a seed, an index or a shard that `m` does not give) is refused, naming its line.
pub(super) fn read_runs(path: &Path, m: &Manifest) -> Result<Vec<RunLine>, BatchError> {
    Ok(read_run_lines(path, m)?
        .into_iter()
        .map(|(r, _)| r)
        .collect())
}

/// [`read_runs`], each run with its line as written (no newline): a merge copies the
/// lines byte for byte, so a merged record equals the run's own (serde_json's default
/// float parsing may move a value by one unit in the last place, which re-serializing
/// would write).
pub(super) fn read_run_lines(
    path: &Path,
    m: &Manifest,
) -> Result<Vec<(RunLine, String)>, BatchError> {
    let Ok(f) = fs::File::open(path) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    for (n, line) in std::io::BufReader::new(f).lines().enumerate() {
        let line = line.map_err(|e| io_err(path, e))?;
        if line.trim().is_empty() {
            continue;
        }
        // A line cut by a crash is skipped (that run is redone).
        if let Ok(r) = serde_json::from_str::<RunLine>(&line) {
            if let Some(why) = foreign_line(&r, m) {
                return Err(io_err(
                    path,
                    format!("line {}: {why}; refusing to adopt it", n + 1),
                ));
            }
            out.push((r, line));
        } else {
            eprintln!(
                "{}: line {} unreadable, its run will be redone",
                path.display(),
                n + 1
            );
        }
    }
    Ok(out)
}
