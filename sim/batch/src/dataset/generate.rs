//! Making a dataset: two render threads (a device each), two workers that label and encode
//! each frame, two I/O threads that write its files and append its label line (see the
//! module doc).

use std::fs;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use controller::gear::GearPose;
use controller::vision::PixelRect;
use glam::DMat3;
use image::RgbaImage;
use serde_json::Value;

use super::bop::{write_dataset_files, write_labels, write_models};
use super::domain::draw_frame;
use super::images::encode_grey_png;
use super::manifest::{IMAGE_DIRS, check_split, dataset_folder, frame_paths, read_label_lines};
use super::readme::dataset_readme;
use super::{
    DatasetError, DatasetManifest, DatasetOptions, DatasetSummary, FolderError, LABEL_LINES,
    MANIFEST, MAX_DISTRACTORS, MAX_FRAMES, RENDER_VERSION, depth_image, encode_png,
    frame_labels_json, label_frame, tire_ids_cropped, write_atomic, write_err,
};
use crate::frames::{FrameSource, ViewKind};
use crate::render::View;
use crate::render::device::NEAR_MM;
use crate::render::raycast::{Solid, tire_region};
use crate::scene::Scene;
use crate::world::testbed::Testbed;

/// Render threads of [`generate`], each with its own device.
const RENDER_THREADS: usize = 2;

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

/// What the render thread hands a frame's worker: the rendered frame, its two label
/// passes and solids, and what was drawn. The worker labels, encodes and writes it.
struct RenderedFrame {
    k: u32,
    rgb: RgbaImage,
    /// The label passes inside `pass_rect` alone (see
    /// [`FrameSource::label_passes_cropped`]; the whole passes through a lens
    /// distortion).
    visible_pass: RgbaImage,
    unoccluded_pass: RgbaImage,
    pass_rect: PixelRect,
    solids: Vec<Solid>,
    /// A rectangle of the label passes holding every tire pixel (`None`: anywhere).
    region: Option<PixelRect>,
    gear: GearPose,
    occluder: bool,
    render_meta: Value,
    /// Time to place and render it (colour and both label passes), s.
    render_s: f64,
}

/// Per-stage wall times of the frames made, s (summed over frames; the render stage runs
/// on two render threads, the worker stages on two threads beside them).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Placing the testbed and rendering (colour with its camera effects, two label
    /// passes, the solids), on a render thread.
    pub render_s: f64,
    /// Tire ids, labels, the silhouette outside the image, depth, the label line (RLE).
    pub label_s: f64,
    /// PNG encoding of rgb, depth, mask and mask_visib.
    pub encode_s: f64,
    /// Writing the files (temporary name, sync, rename) and the label line, on two I/O
    /// threads.
    pub write_s: f64,
}

impl StageTimes {
    fn add(&mut self, o: &StageTimes) {
        self.render_s += o.render_s;
        self.label_s += o.label_s;
        self.encode_s += o.encode_s;
        self.write_s += o.write_s;
    }
}

/// A frame's images as the files hold them.
struct FrameImages {
    rgb: RgbaImage,
    depth: Vec<u16>,
    unoccluded: Vec<Option<u8>>,
    visible: Vec<Option<u8>>,
    /// Every tire pixel of both id images lies inside (`None`: anywhere).
    region: Option<PixelRect>,
}

impl FrameImages {
    /// The encoded files, in [`frame_paths`] order.
    fn encode(&self, w: u32, h: u32) -> Result<[Vec<u8>; 4], image::ImageError> {
        let depth: &[u8] = bytemuck::cast_slice(&self.depth);
        let r = self.region.unwrap_or(PixelRect {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        });
        let (x0, x1) = (r.x0.min(w) as usize, r.x1.min(w) as usize);
        let mask = |ids: &[Option<u8>]| -> Vec<u8> {
            let mut m = vec![0u8; ids.len()];
            for y in r.y0.min(h) as usize..r.y1.min(h) as usize {
                let row = y * w as usize;
                for (o, id) in m[row + x0..row + x1]
                    .iter_mut()
                    .zip(&ids[row + x0..row + x1])
                {
                    *o = if id.is_some() { 255 } else { 0 };
                }
            }
            m
        };
        Ok([
            encode_png(&self.rgb)?,
            encode_grey_png(depth, w, h, image::ExtendedColorType::L16)?,
            encode_grey_png(&mask(&self.unoccluded), w, h, image::ExtendedColorType::L8)?,
            encode_grey_png(&mask(&self.visible), w, h, image::ExtendedColorType::L8)?,
        ])
    }
}

/// A rendered frame's labels (as [`generate`] has always made them), its images and its
/// label line.
fn label_rendered(
    scene: &Scene,
    split: &str,
    f: RenderedFrame,
) -> Result<(FrameImages, String), serde_json::Error> {
    let (w, h) = (scene.camera.width_px, scene.camera.height_px);
    let visible = tire_ids_cropped(&f.visible_pass, f.pass_rect, w, h);
    let unoccluded = tire_ids_cropped(&f.unoccluded_pass, f.pass_rect, w, h);
    let l = label_frame(
        &scene.camera,
        &scene.gear,
        &f.gear,
        &visible,
        &unoccluded,
        f.region,
        &f.solids,
        f.occluder,
    );
    let depth = depth_image(&scene.camera, &f.solids, &visible, &unoccluded, f.region);
    let mut v = frame_labels_json(&scene.camera, split, f.k, &l, &visible);
    v["scene_camera"]["docksim_render"] = f.render_meta;
    let mut line = serde_json::to_string(&v)?;
    line.push('\n');
    Ok((
        FrameImages {
            rgb: f.rgb,
            depth,
            unoccluded,
            visible,
            region: f.region,
        },
        line,
    ))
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

    // Two render threads, each with its own device: while one waits on the rasterizer
    // (or places and draws), the other renders (one when a single frame is left).
    let to_make = (0..opts.frames).filter(|k| !done.contains_key(k)).count();
    let mut sources = Vec::with_capacity(RENDER_THREADS);
    for _ in 0..RENDER_THREADS.min(to_make).max(1) {
        sources.push(FrameSource::new(scene, ViewKind::Camera)?);
    }
    let adapter = sources[0].renderer().adapter_info().name.clone();
    let view = View::camera(&scene.camera);
    let base_effects = scene.noise;
    let started = Instant::now();
    let bar = &opts.progress;
    bar.start("frames", u64::from(opts.frames));
    bar.advance(u64::from(resumed), "");
    let frame_ms = Mutex::new(Vec::new());
    let rendered = AtomicU32::new(0);
    let next_frame = AtomicU32::new(0);
    let render_error: Mutex<Option<DatasetError>> = Mutex::new(None);
    // The render threads place and render; two workers beside them label and encode each
    // frame; two I/O threads write its files and then append its line. The first error
    // stops everything: no frame is rendered or written after it.
    let (tx, rx) = mpsc::sync_channel::<RenderedFrame>(2);
    let (cam_w, cam_h) = (scene.camera.width_px, scene.camera.height_px);
    let rx = Arc::new(Mutex::new(rx));
    let first_error: Mutex<Option<DatasetError>> = Mutex::new(None);
    let stopped = AtomicBool::new(false);
    let written = AtomicU32::new(0);
    let stages = Mutex::new(StageTimes::default());
    let fail = |e: DatasetError| {
        stopped.store(true, Ordering::SeqCst);
        if let Ok(mut w) = first_error.lock() {
            w.get_or_insert(e);
        }
    };
    // Encoded frames go to two I/O threads, which write them (a sync per file) and
    // append their lines, so that the workers wait on the disk only when both are busy.
    // Handed over, not queued: at most eight frames are in flight (two writing, two
    // labelled or encoded, two queued, two rendering) when a write fails.
    type Encoded = (u32, [Vec<u8>; 4], String, StageTimes);
    let (io_tx, io_rx) = mpsc::sync_channel::<Encoded>(0);
    let io_rx = Arc::new(Mutex::new(io_rx));
    let result: Result<(), DatasetError> = std::thread::scope(|s| {
        for _ in 0..2 {
            let io_rx = Arc::clone(&io_rx);
            let scene_dir = scene_dir.clone();
            let (lines_file, lpath, stopped, written, fail, stages) =
                (&lines_file, &lpath, &stopped, &written, &fail, &stages);
            s.spawn(move || {
                loop {
                    let job = match io_rx.lock() {
                        Ok(guard) => guard.recv(),
                        Err(_) => return,
                    };
                    let Ok((k, files, line, mut times)) = job else {
                        return;
                    };
                    if stopped.load(Ordering::SeqCst) {
                        continue;
                    }
                    let t0 = Instant::now();
                    let paths = frame_paths(&scene_dir, k);
                    let wrote = paths.iter().zip(&files).try_for_each(|(path, bytes)| {
                        write_atomic(path, bytes).map_err(|e| write_err(path, e))
                    });
                    if let Err(e) = wrote {
                        fail(e);
                        continue;
                    }
                    // The frame is on disk: its labels, in one write.
                    let Ok(mut f) = lines_file.lock() else {
                        return;
                    };
                    if let Err(e) = f.write_all(line.as_bytes()) {
                        drop(f);
                        fail(write_err(lpath, e));
                        continue;
                    }
                    drop(f);
                    written.fetch_add(1, Ordering::Relaxed);
                    times.write_s = t0.elapsed().as_secs_f64();
                    if let Ok(mut st) = stages.lock() {
                        st.add(&times);
                    }
                }
            });
        }
        for _ in 0..2 {
            let rx = Arc::clone(&rx);
            let io_tx = io_tx.clone();
            let scene_dir = scene_dir.clone();
            let (lpath, stopped, fail) = (&lpath, &stopped, &fail);
            let split = opts.split.as_str();
            s.spawn(move || {
                loop {
                    let job = match rx.lock() {
                        Ok(guard) => guard.recv(),
                        Err(_) => return,
                    };
                    let Ok(frame) = job else {
                        return;
                    };
                    if stopped.load(Ordering::SeqCst) {
                        continue;
                    }
                    let k = frame.k;
                    let mut times = StageTimes {
                        render_s: frame.render_s,
                        ..StageTimes::default()
                    };
                    let t0 = Instant::now();
                    let (img, line) = match label_rendered(scene, split, frame) {
                        Ok(v) => v,
                        Err(e) => {
                            fail(write_err(lpath, e));
                            continue;
                        }
                    };
                    let t1 = Instant::now();
                    let files = match img.encode(cam_w, cam_h) {
                        Ok(f) => f,
                        Err(e) => {
                            fail(write_err(&frame_paths(&scene_dir, k)[0], e));
                            continue;
                        }
                    };
                    drop(img);
                    times.label_s = (t1 - t0).as_secs_f64();
                    times.encode_s = t1.elapsed().as_secs_f64();
                    if io_tx.send((k, files, line, times)).is_err() {
                        return;
                    }
                }
            });
        }
        drop(io_tx);
        let mut render_threads = Vec::with_capacity(sources.len());
        for mut source in sources {
            let tx = tx.clone();
            let (frame_ms, rendered, next_frame, render_error, stopped, done) = (
                &frame_ms,
                &rendered,
                &next_frame,
                &render_error,
                &stopped,
                &done,
            );
            render_threads.push(s.spawn(move || {
                let mut render_all = || -> Result<(), DatasetError> {
                    loop {
                        if stopped.load(Ordering::SeqCst) {
                            break;
                        }
                        let k = next_frame.fetch_add(1, Ordering::SeqCst);
                        if k >= opts.frames {
                            break;
                        }
                        if done.contains_key(&k) {
                            continue;
                        }
                        let t0 = Instant::now();
                        let d = draw_frame(scene, opts, k);
                        let tb = scene.testbed_posed(
                            Some(&d.gear),
                            d.chaser_o3.map(|o| {
                                controller::frames::NavFromGripper::new(DMat3::IDENTITY, o)
                            }),
                        )?;
                        source.set_style(d.style);
                        source.set_props(d.props.clone());
                        let mut effects = base_effects;
                        effects.pixel_sigma += d.pixel_sigma;
                        source.set_effects(effects);
                        let rgb = source.frame(&tb, d.noise_seed)?;
                        let solids = source.solids(&tb, &view)?;
                        let region = tire_region(&solids, &view.intrinsics, NEAR_MM);
                        // Cropped to the region without a lens distortion; through one,
                        // whole (its tire pixels move out of the pinhole region).
                        let ([visible_pass, unoccluded_pass], pass_rect) =
                            match source.label_passes_cropped(&tb, &view, region)? {
                                Some(cropped) => cropped,
                                None => (
                                    source.label_passes_in(&tb, &view, region)?,
                                    PixelRect::within(None, cam_w, cam_h),
                                ),
                            };
                        // The region is the pinhole image's: through a lens distortion the
                        // label passes' tire pixels move, so the labels read them all.
                        let region = region.filter(|_| scene.camera.distortion.is_none());
                        let render_s = t0.elapsed().as_secs_f64();
                        if let Ok(mut v) = frame_ms.lock() {
                            v.push(render_s * 1e3);
                        }
                        let frame = RenderedFrame {
                            k,
                            rgb,
                            visible_pass,
                            unoccluded_pass,
                            pass_rect,
                            solids,
                            region,
                            gear: tb.gear_pose(),
                            occluder: d.chaser_o3.is_some(),
                            render_meta: d.meta(&base_effects),
                            render_s,
                        };
                        rendered.fetch_add(1, Ordering::SeqCst);
                        if tx.send(frame).is_err() {
                            break;
                        }
                        bar.advance(1, "");
                    }
                    Ok(())
                };
                if let Err(e) = render_all() {
                    // Stop the other render thread; this error is the run's.
                    stopped.store(true, Ordering::SeqCst);
                    if let Ok(mut w) = render_error.lock() {
                        w.get_or_insert(e);
                    }
                }
            }));
        }
        drop(tx);
        // Joined, not only finished: a render thread's GL clean-up at thread exit must
        // not race the process's exit (see `batch::run::on_joined_pool`).
        for t in render_threads {
            if let Err(panic) = t.join() {
                std::panic::resume_unwind(panic);
            }
        }
        Ok(())
    });
    // Every thread is joined: a render thread's error is the run's.
    let result = match render_error.into_inner() {
        Ok(Some(e)) => Err(e),
        _ => result,
    };
    let rendered = rendered.into_inner();
    let mut frame_ms = frame_ms.into_inner().unwrap_or_default();
    bar.finish();
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(DatasetError::Stopped {
            error: Box::new(e),
            rendered,
            written: written.into_inner(),
        });
    }
    result?;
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
        stages: stages.into_inner().unwrap_or_default(),
    })
}
