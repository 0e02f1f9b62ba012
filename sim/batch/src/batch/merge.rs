//! Merging shard folders into the batch one machine gives, lines copied byte for byte.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use super::manifest::{lock_folder, read_manifest, read_run_lines};
use super::stats::write_summary;
use super::{BatchError, LOCK_FILE, MERGE_RECORD, Manifest, RunLine, Summary, io_err, path_err};
use crate::output::write_atomic;

/// Merges shard folders into `out`: the same runs and summary one machine gives. Refuses
/// a merge that covers fewer than the planned runs; see [`merge_with`].
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Summary, BatchError> {
    merge_with(dirs, out, false)
}

/// `p` made absolute with its links resolved, though it may not exist yet: the longest
/// existing ancestor canonicalized, the rest appended (`None` when that fails, or the
/// rest holds `..`).
fn resolved(p: &Path) -> Option<PathBuf> {
    let abs = if p.is_absolute() {
        p.to_owned()
    } else {
        std::env::current_dir().ok()?.join(p)
    };
    let mut existing = abs.as_path();
    let mut rest = Vec::new();
    loop {
        if let Ok(c) = fs::canonicalize(existing) {
            let mut out = c;
            out.extend(rest.iter().rev());
            return Some(out);
        }
        rest.push(existing.file_name()?);
        existing = existing.parent()?;
    }
}

/// Why `out` cannot take this merge (of the batch `m`), if it cannot: it must be new,
/// empty, or the output of a merge of the same batch (its [`MERGE_RECORD`] says so).
fn merge_target_refusal(out: &Path, m: &Manifest) -> Option<String> {
    let entries: Vec<String> = fs::read_dir(out)
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != LOCK_FILE)
        .collect();
    if entries.is_empty() {
        return None;
    }
    let record = out.join(MERGE_RECORD);
    let previous =
        crate::input::read_bounded(&record, crate::input::MAX_MANIFEST_BYTES, "merge record")
            .ok()
            .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
            .and_then(|v| serde_json::from_value::<Manifest>(v.get("merge_of")?.clone()).ok());
    // Compared but for the renderer (a record from before it was recorded names none).
    let same_batch = |p: &Manifest| {
        Manifest {
            renderer: m.renderer.clone(),
            ..p.clone()
        } == *m
    };
    match previous {
        Some(p) if same_batch(&p) => p.renderer_clash(m).map(|(was, now)| {
            format!(
                "holds a merge of this batch's runs drawn on {was}; these shards were drawn on {now}: merge into a new or empty folder"
            )
        }),
        Some(p) => Some(format!(
            "holds the merge of another batch (scene {} {}, seed {}, {} runs): merge into a new or empty folder",
            p.scene, p.scene_hash, p.master_seed, p.runs
        )),
        None => {
            let mut names = entries;
            names.sort();
            let shown = names.iter().take(4).cloned().collect::<Vec<_>>().join(", ");
            let what = if names.iter().any(|n| n == "batch.json") {
                "holds a batch that no merge wrote"
            } else {
                "is not empty"
            };
            Some(format!(
                "{what} ({shown}{}): refusing to overwrite it; merge into a new or empty folder",
                if names.len() > 4 { ", ..." } else { "" }
            ))
        }
    }
}

/// [`merge`]; with `partial`, a merge covering fewer than the planned runs is written too
/// (the summary's `runs` and `runs_planned` say how many of how many).
pub fn merge_with(dirs: &[PathBuf], out: &Path, partial: bool) -> Result<Summary, BatchError> {
    crate::output::check_dir(out).map_err(|e| path_err(out, e))?;
    if let Some(out_c) = resolved(out) {
        for d in dirs {
            let Ok(c) = fs::canonicalize(d) else { continue };
            let why = if c == out_c {
                "is one of the merge's inputs"
            } else if out_c.starts_with(&c) {
                "is inside one of the merge's inputs"
            } else if c.starts_with(&out_c) {
                "holds one of the merge's inputs"
            } else {
                continue;
            };
            return Err(io_err(
                out,
                format!(
                    "{why} ({}): merging there would write into a shard's folder; merge into a new or empty folder beside them",
                    d.display()
                ),
            ));
        }
    }
    let mut manifest: Option<Manifest> = None;
    // Each run with its line as its shard wrote it.
    let mut runs: BTreeMap<u64, (RunLine, String)> = BTreeMap::new();
    for d in dirs {
        let mpath = d.join("batch.json");
        let m = read_manifest(&mpath)?;
        if let Some(first) = &manifest {
            let same = (
                first.scene_hash.as_str(),
                first.master_seed,
                first.runs,
                first.prediction,
            ) == (m.scene_hash.as_str(), m.master_seed, m.runs, m.prediction);
            if first.model_version != m.model_version {
                return Err(BatchError::Merge(format!(
                    "{} holds runs of docksim model version {}, {} of version {} (`MODEL_VERSION`): their runs are not one batch",
                    dirs[0].display(),
                    first.model_version,
                    d.display(),
                    m.model_version
                )));
            }
            if let Some((a, b)) = first.renderer_clash(&m) {
                return Err(BatchError::Merge(format!(
                    "{}'s runs were drawn on {a}, {}'s on {b}: frames of two rasterizers differ pixel for pixel, so their runs are not one batch",
                    dirs[0].display(),
                    d.display()
                )));
            }
            if !same {
                return Err(BatchError::Merge(format!(
                    "{} is scene {} {} seed {} ({} runs), {} is scene {} {} seed {} ({} runs)",
                    dirs[0].display(),
                    first.scene,
                    first.scene_hash,
                    first.master_seed,
                    first.runs,
                    d.display(),
                    m.scene,
                    m.scene_hash,
                    m.master_seed,
                    m.runs
                )));
            }
            // The merged record names the renderer any shard recorded.
            if first.renderer.is_none() && m.renderer.is_some() {
                manifest = Some(Manifest {
                    renderer: m.renderer.clone(),
                    ..first.clone()
                });
            }
        } else {
            manifest = Some(m.clone());
        }
        for (r, line) in read_run_lines(&d.join("runs.jsonl"), &m)? {
            runs.entry(r.index).or_insert((r, line));
        }
    }
    let Some(mut m) = manifest else {
        return Err(BatchError::Merge("no folders given".into()));
    };
    m.shard = [0, 1];
    let covered = runs.len() as u64;
    if covered < m.runs && !partial {
        return Err(BatchError::Merge(format!(
            "the folders hold {covered} of the batch's {} planned runs: give every shard (complete), or --partial to write a summary of these {covered}",
            m.runs
        )));
    }
    if let Some(why) = merge_target_refusal(out, &m) {
        return Err(io_err(out, why));
    }
    fs::create_dir_all(out).map_err(|e| io_err(out, format!("cannot create it: {e}")))?;
    let _lock = lock_folder(out)?;
    // Again under the lock: another merge may have written it meanwhile.
    if let Some(why) = merge_target_refusal(out, &m) {
        return Err(io_err(out, why));
    }
    // The record first: an interrupted merge can be redone into the same folder.
    let rec = out.join(MERGE_RECORD);
    let inputs: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    let text = serde_json::to_string_pretty(&json!({ "merge_of": m, "inputs": inputs }))
        .map_err(|e| io_err(&rec, e))?
        + "\n";
    write_atomic(&rec, text.as_bytes()).map_err(|e| io_err(&rec, e))?;
    let mpath = out.join("batch.json");
    let text = serde_json::to_string_pretty(&m).map_err(|e| io_err(&mpath, e))?;
    write_atomic(&mpath, text.as_bytes()).map_err(|e| io_err(&mpath, e))?;
    let mut lines = String::new();
    for (_, line) in runs.values() {
        // Byte for byte: never re-serialized.
        lines.push_str(line);
        lines.push('\n');
    }
    let rpath = out.join("runs.jsonl");
    write_atomic(&rpath, lines.as_bytes()).map_err(|e| io_err(&rpath, e))?;
    let all: Vec<RunLine> = runs.into_values().map(|(r, _)| r).collect();
    write_summary(out, &m, &all)
}
