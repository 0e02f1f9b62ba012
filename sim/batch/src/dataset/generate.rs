//! Making a dataset: the folder, its resumption and its final files; the frames are made
//! by [`make_frames`] in this process or in worker processes ([`super::workers`]).

use std::fs;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use controller::vision::PixelRect;
use glam::DMat3;
use image::RgbaImage;

use super::bop::{write_dataset_files, write_labels, write_models};
use super::domain::draw_frame;
use super::manifest::{IMAGE_DIRS, check_split, dataset_folder, read_label_lines};
use super::pipeline::{Made, RENDER_THREADS, make_frames};
use super::readme::dataset_readme;
use super::workers;
use super::{
    DatasetError, DatasetManifest, DatasetOptions, DatasetSummary, FolderError, LABEL_LINES,
    MANIFEST, MAX_DISTRACTORS, MAX_FRAMES, RENDER_VERSION, write_atomic, write_err,
};
use crate::frames::{FrameSource, ViewKind};
use crate::render::View;
use crate::render::device::NEAR_MM;
use crate::render::raycast::{Solid, tire_region};
use crate::scene::Scene;
use crate::world::testbed::Testbed;

/// A frame's two label passes, as [`frame_label_passes`] draws them.
#[derive(Debug, Clone)]
pub struct LabelPasses {
    /// With the other bodies (they hide the tires): `mask_visib`.
    pub visible: RgbaImage,
    /// The tires alone: `mask`.
    pub unoccluded: RgbaImage,
    /// The pinhole image's rectangle they were drawn in (`None`: whole).
    pub region: Option<PixelRect>,
}

/// Frame `k`'s two label passes, for checking a dataset's masks: drawn whole, one render
/// pass each (`cropped` false), or as `generate` draws them, both in one render pass and
/// only inside the tires' region ([`tire_region`]; `cropped` true), which must give the
/// same images.
pub fn frame_label_passes(
    scene: &Scene,
    opts: &DatasetOptions,
    k: u32,
    cropped: bool,
) -> Result<LabelPasses, DatasetError> {
    let (mut source, view, tb, solids) = placed_frame(scene, opts, k)?;
    if !cropped {
        return Ok(LabelPasses {
            visible: source.label_pass(&tb, &view, true)?,
            unoccluded: source.label_pass(&tb, &view, false)?,
            region: None,
        });
    }
    let region = tire_region(&solids, &view.intrinsics, NEAR_MM);
    let [visible, unoccluded] = source.label_passes_in(&tb, &view, region)?;
    Ok(LabelPasses {
        visible,
        unoccluded,
        region,
    })
}

/// Frame `k`'s two label passes as [`generate`] reads them for a camera without lens
/// distortion: cropped to the tires' region ([`tire_region`]), with that rectangle
/// ([`FrameSource::label_passes_cropped`]); `None` for a camera with a distortion.
pub fn frame_label_passes_cropped(
    scene: &Scene,
    opts: &DatasetOptions,
    k: u32,
) -> Result<Option<([RgbaImage; 2], PixelRect)>, DatasetError> {
    let (mut source, view, tb, solids) = placed_frame(scene, opts, k)?;
    let region = tire_region(&solids, &view.intrinsics, NEAR_MM);
    Ok(source.label_passes_cropped(&tb, &view, region)?)
}

/// Frame `k` placed as [`generate`] places it: a camera source with its props, the
/// camera view, the posed testbed and its label pass's solids.
fn placed_frame(
    scene: &Scene,
    opts: &DatasetOptions,
    k: u32,
) -> Result<(FrameSource, View, Testbed, Vec<Solid>), DatasetError> {
    let mut source = FrameSource::new(scene, ViewKind::Camera)?;
    let view = View::camera(&scene.camera);
    let d = draw_frame(scene, opts, k);
    source.set_props(d.props.clone());
    let tb = scene.testbed_posed(
        Some(&d.gear),
        d.chaser_o3
            .map(|o| controller::frames::NavFromGripper::new(DMat3::IDENTITY, o)),
    )?;
    let solids = source.solids(&tb, &view)?;
    Ok((source, view, tb, solids))
}

/// Generates the dataset, or resumes it; see the module doc.
pub fn generate(scene: &Scene, opts: &DatasetOptions) -> Result<DatasetSummary, DatasetError> {
    if opts.frames == 0 {
        return Err(DatasetError::Option("--frames must be at least 1".into()));
    }
    if opts.frames > MAX_FRAMES {
        return Err(DatasetError::Option(format!(
            "--frames {}: at most {MAX_FRAMES} frames in one dataset",
            opts.frames
        )));
    }
    crate::output::check_dir(&opts.out).map_err(|e| DatasetError::Folder {
        path: opts.out.clone(),
        source: e.into(),
    })?;
    if !(0.0..=1.0).contains(&opts.occluded_fraction) {
        return Err(DatasetError::Option(
            "--occluded-fraction must be within 0..=1".into(),
        ));
    }
    check_split(&opts.split)?;
    if opts.domain.distractors > MAX_DISTRACTORS {
        return Err(DatasetError::Option(format!(
            "--distractors {} is more than {MAX_DISTRACTORS}",
            opts.domain.distractors
        )));
    }
    crate::check::check(scene)?;
    // The adapter the frames will be drawn on (refused now, before a folder is made,
    // when there is none).
    let renderer = crate::render::device::chosen_identity()?;
    let manifest = DatasetManifest {
        scene: scene.name.clone(),
        scene_hash: crate::batch::scene_hash(scene),
        seed: opts.seed,
        frames: opts.frames,
        randomize_lighting: opts.randomize_lighting,
        randomize_noise: opts.randomize_noise,
        occluded_fraction: opts.occluded_fraction,
        split: opts.split.clone(),
        render_version: RENDER_VERSION,
        domain: opts.domain,
        renderer: Some(renderer),
    };
    let refused = |source: FolderError| DatasetError::Folder {
        path: opts.out.clone(),
        source,
    };
    dataset_folder(&opts.out, &manifest).map_err(refused)?;
    fs::create_dir_all(&opts.out).map_err(|e| DatasetError::Output {
        path: opts.out.clone(),
        reason: format!("cannot create it: {e}"),
    })?;
    let _lock = crate::output::lock_folder(&opts.out).map_err(|e| DatasetError::Folder {
        path: e.path().to_owned(),
        source: e.into(),
    })?;
    // Again under the lock: another dataset may have started meanwhile.
    let resuming = dataset_folder(&opts.out, &manifest).map_err(refused)?;
    let scene_dir = opts.out.join(&opts.split).join("000000");
    let rgb_dir = scene_dir.join("rgb");
    let models_dir = opts.out.join("models");
    let mut dirs: Vec<PathBuf> = IMAGE_DIRS.iter().map(|d| scene_dir.join(d)).collect();
    dirs.push(models_dir);
    for d in &dirs {
        fs::create_dir_all(d).map_err(|e| DatasetError::Output {
            path: d.clone(),
            reason: format!("cannot create it: {e}"),
        })?;
    }
    let probe = rgb_dir.join(".docksim-write-test");
    fs::write(&probe, b"ok")
        .and_then(|()| fs::remove_file(&probe))
        .map_err(|e| DatasetError::Output {
            path: rgb_dir.clone(),
            reason: format!("not writable: {e}"),
        })?;
    let mpath = opts.out.join(MANIFEST);
    if !resuming {
        let text =
            serde_json::to_string_pretty(&manifest).map_err(|e| write_err(&mpath, e))? + "\n";
        write_atomic(&mpath, text.as_bytes()).map_err(|e| write_err(&mpath, e))?;
    }
    write_models(scene, &opts.out)?;
    write_dataset_files(scene, opts, &manifest)?;
    let readme = opts.out.join("README.md");
    write_atomic(&readme, dataset_readme(scene, opts).as_bytes())
        .map_err(|e| write_err(&readme, e))?;
    let lpath = opts.out.join(LABEL_LINES);
    crate::output::check_file(&lpath).map_err(|source| DatasetError::NotAFile {
        path: lpath.clone(),
        source,
    })?;
    let done = read_label_lines(&lpath, &scene_dir, opts.frames)?;
    let resumed = u32::try_from(done.len()).unwrap_or(u32::MAX);
    let mut lines_file = fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&lpath)
        .map_err(|e| write_err(&lpath, e))?;
    // A line cut by a crash ends without a newline: end it, so the next line starts on
    // its own (the cut line is skipped when read, its frame made again).
    if fs::metadata(&lpath).is_ok_and(|m| m.len() > 0) {
        let mut last = [0u8; 1];
        let ends_cut = fs::File::open(&lpath).is_ok_and(|mut f| {
            use std::io::{Read, Seek, SeekFrom};
            f.seek(SeekFrom::End(-1)).is_ok() && f.read_exact(&mut last).is_ok() && last[0] != b'\n'
        });
        if ends_cut {
            writeln!(lines_file).map_err(|e| write_err(&lpath, e))?;
        }
    }
    let lines_file = Mutex::new(lines_file);
    let to_make: Vec<u32> = (0..opts.frames).filter(|k| !done.contains_key(k)).collect();
    let started = Instant::now();
    let bar = &opts.progress;
    bar.start("frames", u64::from(opts.frames));
    bar.advance(u64::from(resumed), "");
    // A written frame's line, in one write.
    let append = |line: &str| -> Result<(), DatasetError> {
        let mut f = lines_file
            .lock()
            .map_err(|_| write_err(&lpath, "another thread failed while appending a line"))?;
        f.write_all(line.as_bytes())
            .map_err(|e| write_err(&lpath, e))
    };
    let advance = || bar.advance(1, "");
    let plan = workers::plan(scene, opts, &to_make);
    let processes = plan.as_ref().map_or(0, workers::Plan::jobs);
    let made = match plan {
        Some(plan) => plan.make(&append, &advance)?,
        None => make_frames(
            scene,
            opts,
            &to_make,
            RENDER_THREADS,
            &AtomicBool::new(false),
            &|_, line, _| append(line),
            &advance,
        )?,
    };
    bar.finish();
    let Made {
        rendered,
        written,
        mut frame_ms,
        stages,
        adapter,
        render_error,
        first_error,
    } = made;
    if let Some(e) = first_error {
        return Err(DatasetError::Stopped {
            error: Box::new(e),
            rendered,
            written,
        });
    }
    if let Some(e) = render_error {
        return Err(e);
    }
    // Every frame and its line are on disk: the BOP and COCO files from the lines.
    let lines = read_label_lines(&lpath, &scene_dir, opts.frames)?;
    if lines.len() as u64 != u64::from(opts.frames) {
        return Err(write_err(
            &lpath,
            format!(
                "lists {} of the {} frames after the run: the labels were not all written",
                lines.len(),
                opts.frames
            ),
        ));
    }
    write_labels(scene, &opts.split, &opts.out, &scene_dir, &lines)?;
    let wall_s = started.elapsed().as_secs_f64();
    frame_ms.sort_by(f64::total_cmp);
    Ok(DatasetSummary {
        frames: opts.frames,
        resumed,
        wall_s,
        frames_per_s: f64::from(rendered) / wall_s,
        median_frame_ms: frame_ms.get(frame_ms.len() / 2).copied().unwrap_or(0.0),
        adapter,
        stages,
        processes,
    })
}
