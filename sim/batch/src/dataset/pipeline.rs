//! A dataset's frames made on the threads of one process: render threads (a device
//! each), two workers that label and encode each frame, two I/O threads that write its
//! files and hand its label line on (see the module doc). [`generate`] runs it in this
//! process or in worker processes ([`super::workers`]), one such pipeline in each.
//!
//! [`generate`]: super::generate

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use controller::gear::GearPose;
use controller::vision::PixelRect;
use glam::DMat3;
use image::{RgbImage, RgbaImage};
use serde_json::Value;

use super::domain::draw_frame;
use super::images::encode_grey_png;
use super::manifest::frame_paths;
use super::{
    DatasetError, DatasetOptions, LABEL_LINES, depth_image, encode_rgb_png, frame_labels_json,
    label_frame, tire_ids_cropped, write_atomic, write_err,
};
use crate::frames::{FrameSource, ViewKind};
use crate::render::View;
use crate::render::device::NEAR_MM;
use crate::render::raycast::{Solid, tire_region};
use crate::scene::Scene;

/// Render threads of a dataset made in one process, each with its own device.
pub(super) const RENDER_THREADS: usize = 2;

/// What the render thread hands a frame's worker: the rendered frame, its two label
/// passes and solids, and what was drawn. The worker labels, encodes and writes it.
struct RenderedFrame {
    k: u32,
    /// The colour frame as its file holds it (RGB).
    rgb: RgbImage,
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
/// on the render threads, two in one process or one in each worker process, the worker
/// stages on two threads beside them in each).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    /// Placing the testbed and rendering (colour with its camera effects, two label
    /// passes, the solids), on a render thread.
    pub render_s: f64,
    /// Tire ids, labels, the silhouette outside the image, depth, the label line (RLE).
    pub label_s: f64,
    /// PNG encoding of rgb, depth, mask and mask_visib.
    pub encode_s: f64,
    /// Writing the files (temporary name, sync, rename), on two I/O threads.
    pub write_s: f64,
}

impl StageTimes {
    pub(super) fn add(&mut self, o: &StageTimes) {
        self.render_s += o.render_s;
        self.label_s += o.label_s;
        self.encode_s += o.encode_s;
        self.write_s += o.write_s;
    }
}

/// A frame's images as the files hold them.
struct FrameImages {
    rgb: RgbImage,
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
            encode_rgb_png(&self.rgb)?,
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

/// What [`make_frames`] did.
pub(super) struct Made {
    /// Frames rendered.
    pub rendered: u32,
    /// Frames written with their label lines handed on.
    pub written: u32,
    /// Each rendered frame's time to place and render it, ms.
    pub frame_ms: Vec<f64>,
    /// The written frames' stage times, summed.
    pub stages: StageTimes,
    /// The adapter the frames were drawn on.
    pub adapter: String,
    /// A render error: the run's error.
    pub render_error: Option<DatasetError>,
    /// The first label, encode or write error: the run stopped at it.
    pub first_error: Option<DatasetError>,
}

/// Where a written frame's label line goes (`labels.jsonl`, or a worker's parent), with
/// the frame's stage times; an error stops the run as a write error does.
pub(super) type LineSink<'a> =
    dyn Fn(u32, &str, &StageTimes) -> Result<(), DatasetError> + Sync + 'a;

/// Makes `frames` (indices into the dataset) on `render_threads` render threads (at most
/// one a frame), two workers and two I/O threads: each frame's files are written into
/// the dataset's scene folder (`DIR/SPLIT/000000`), then its line goes to `sink`.
/// `rendered_one` is called as each frame is rendered. The first error, or `stopped` set
/// by the caller, stops everything: no frame is rendered or written after it. Fails only
/// when no device can be made.
pub(super) fn make_frames(
    scene: &Scene,
    opts: &DatasetOptions,
    frames: &[u32],
    render_threads: usize,
    stopped: &AtomicBool,
    sink: &LineSink<'_>,
    rendered_one: &(dyn Fn() + Sync),
) -> Result<Made, DatasetError> {
    // Render threads, each with its own device: while one waits on the rasterizer (or
    // places and draws), another renders.
    let mut sources = Vec::with_capacity(render_threads);
    for _ in 0..render_threads.min(frames.len()).max(1) {
        sources.push(FrameSource::new(scene, ViewKind::Camera)?);
    }
    let adapter = sources[0].renderer().adapter_info().name.clone();
    let view = View::camera(&scene.camera);
    let base_effects = scene.noise;
    let frame_ms = Mutex::new(Vec::new());
    let rendered = AtomicU32::new(0);
    let next_frame = AtomicUsize::new(0);
    let render_error: Mutex<Option<DatasetError>> = Mutex::new(None);
    // The render threads place and render; two workers beside them label and encode each
    // frame; two I/O threads write its files and then hand its line on.
    let (tx, rx) = mpsc::sync_channel::<RenderedFrame>(2);
    let (cam_w, cam_h) = (scene.camera.width_px, scene.camera.height_px);
    let rx = Arc::new(Mutex::new(rx));
    let first_error: Mutex<Option<DatasetError>> = Mutex::new(None);
    let written = AtomicU32::new(0);
    let stages = Mutex::new(StageTimes::default());
    let fail = |e: DatasetError| {
        stopped.store(true, Ordering::SeqCst);
        if let Ok(mut w) = first_error.lock() {
            w.get_or_insert(e);
        }
    };
    // Encoded frames go to two I/O threads, which write them (a sync per file) and
    // hand their lines on, so that the workers wait on the disk only when both are busy.
    // Handed over, not queued: at most eight frames are in flight (two writing, two
    // labelled or encoded, two queued, two rendering) when a write fails.
    type Encoded = (u32, [Vec<u8>; 4], String, StageTimes);
    let (io_tx, io_rx) = mpsc::sync_channel::<Encoded>(0);
    let io_rx = Arc::new(Mutex::new(io_rx));
    let lpath = opts.out.join(LABEL_LINES);
    let scene_dir = &opts.out.join(&opts.split).join("000000");
    std::thread::scope(|s| {
        for _ in 0..2 {
            let io_rx = Arc::clone(&io_rx);
            let (written, fail, stages) = (&written, &fail, &stages);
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
                    let paths = frame_paths(scene_dir, k);
                    let wrote = paths.iter().zip(&files).try_for_each(|(path, bytes)| {
                        write_atomic(path, bytes).map_err(|e| write_err(path, e))
                    });
                    if let Err(e) = wrote {
                        fail(e);
                        continue;
                    }
                    times.write_s = t0.elapsed().as_secs_f64();
                    // The frame is on disk: its labels.
                    if let Err(e) = sink(k, &line, &times) {
                        fail(e);
                        continue;
                    }
                    written.fetch_add(1, Ordering::Relaxed);
                    if let Ok(mut st) = stages.lock() {
                        st.add(&times);
                    }
                }
            });
        }
        for _ in 0..2 {
            let rx = Arc::clone(&rx);
            let io_tx = io_tx.clone();
            let (lpath, fail) = (&lpath, &fail);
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
                            fail(write_err(&frame_paths(scene_dir, k)[0], e));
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
            let (frame_ms, rendered, next_frame, render_error) =
                (&frame_ms, &rendered, &next_frame, &render_error);
            render_threads.push(s.spawn(move || {
                let mut render_all = || -> Result<(), DatasetError> {
                    loop {
                        if stopped.load(Ordering::SeqCst) {
                            break;
                        }
                        let Some(&k) = frames.get(next_frame.fetch_add(1, Ordering::SeqCst)) else {
                            break;
                        };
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
                        let rgb = source.frame_rgb(&tb, d.noise_seed)?;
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
                        rendered_one();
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
    });
    Ok(Made {
        rendered: rendered.into_inner(),
        written: written.into_inner(),
        frame_ms: frame_ms.into_inner().unwrap_or_default(),
        stages: stages.into_inner().unwrap_or_default(),
        adapter,
        render_error: render_error.into_inner().ok().flatten(),
        first_error: first_error.into_inner().ok().flatten(),
    })
}
