//! Running a batch: one run (its draw, its episode, its line), and the batch run or
//! resumed into its folder under its manifest, `runs.jsonl` appended as runs finish.

use std::fs::{self, OpenOptions};
use std::io::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::manifest::{lock_folder, read_manifest, read_runs};
use super::stats::write_summary;
use super::worker::{WorkerProcess, WorkerSpec, Workers};
use super::{
    BatchError, BatchOptions, JOBS_PER_CORE, MAX_RUNS, MODEL_VERSION, Manifest, Summary, draw_run,
    io_err, max_jobs, path_err, run_seed, scene_hash,
};
use crate::episode::{EpisodeOptions, EpisodeRecord, run_episode_with};
use crate::frames::{FrameSource, ViewKind};
use crate::output::write_atomic;
use crate::scene::Scene;

/// One line of `runs.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunLine {
    /// Global run index.
    pub index: u64,
    /// Its seed.
    pub seed: u64,
    /// Prediction on (the scene's predictor) or off.
    pub prediction: bool,
    /// `docked`, `collided`, `missed`, `lost_target`, `timeout`, or `error`/`panic`.
    pub outcome: String,
    /// Why.
    pub reason: String,
    /// Worst keypoint's distance from its cradle at the lock, mm.
    pub docking_error_mm: Option<f64>,
    /// Time of the lock, s.
    pub time_to_dock_s: Option<f64>,
    /// Largest |predicted − measured| Z, mm.
    pub max_prediction_error_mm: Option<f64>,
    /// Frames and frames located.
    pub frames: usize,
    /// Frames located.
    pub frames_located: usize,
    /// Undesired collisions.
    pub collisions: usize,
    /// Blind time before the lock attempt, s.
    #[serde(default)]
    pub blind_s: Option<f64>,
    /// Times the final move was put off for another frame (the catch gate).
    #[serde(default)]
    pub catches_put_off: usize,
    /// The values drawn for this run.
    pub params: Value,
    /// Wall time, s (not in the summary).
    pub wall_s: f64,
}

impl RunLine {
    fn from_record(
        index: u64,
        seed: u64,
        prediction: bool,
        rec: &EpisodeRecord,
        params: Value,
    ) -> Self {
        Self {
            index,
            seed,
            prediction,
            outcome: rec.outcome.as_str().into(),
            reason: rec.reason.clone(),
            docking_error_mm: rec.metrics.docking_error_mm,
            time_to_dock_s: rec.metrics.time_to_dock_s,
            max_prediction_error_mm: rec.metrics.max_prediction_error_mm,
            frames: rec.metrics.frames,
            frames_located: rec.metrics.frames_located,
            collisions: rec.metrics.collisions.len(),
            blind_s: rec.metrics.blind_s,
            catches_put_off: rec.metrics.catches_put_off,
            params,
            wall_s: rec.wall_s,
        }
    }

    pub(super) fn failed(
        index: u64,
        seed: u64,
        prediction: bool,
        outcome: &str,
        reason: String,
        params: Value,
    ) -> Self {
        Self {
            index,
            seed,
            prediction,
            outcome: outcome.into(),
            reason,
            docking_error_mm: None,
            time_to_dock_s: None,
            max_prediction_error_mm: None,
            frames: 0,
            frames_located: 0,
            collisions: 0,
            blind_s: None,
            catches_put_off: 0,
            params,
            wall_s: 0.0,
        }
    }
}

/// Runs global index `index` of a batch of `scene` with `master` seed.
pub fn run_one(
    scene: &Scene,
    master: u64,
    index: u64,
    prediction: Option<bool>,
    whole_frames: bool,
    source: &mut Option<FrameSource>,
) -> RunLine {
    let seed = run_seed(master, index);
    let (s, rd, params) = match draw_run(scene, seed) {
        Ok(d) => d,
        Err((params, reason)) => {
            let pred_on = prediction.unwrap_or(true);
            return RunLine::failed(index, seed, pred_on, "refused", reason, params);
        }
    };
    let pred_on = match prediction {
        Some(p) => p,
        None => s
            .controller
            .is_some_and(|c| c.predictor != crate::scene::Predictor::Off),
    };
    if source.is_none() {
        match FrameSource::new(&s, ViewKind::Camera) {
            Ok(f) => *source = Some(f),
            Err(e) => return RunLine::failed(index, seed, pred_on, "error", e.to_string(), params),
        }
    }
    let Some(src) = source.as_mut() else {
        return RunLine::failed(index, seed, pred_on, "error", "no renderer".into(), params);
    };
    let opts = EpisodeOptions {
        prediction,
        seed: Some(seed),
        keep_frames: false,
        controller_camera: rd.believed,
        mount_error: rd.mount_error,
        encoder_sigma_mm: rd.encoder_sigma_mm,
        whole_frames,
        // `draw_run` has just checked `s`, whose episode seed is `seed`.
        scene_checked: true,
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        run_episode_with(&s, &opts, src)
    }));
    match result {
        Ok(Ok(rec)) => RunLine::from_record(index, seed, pred_on, &rec, params),
        Ok(Err(e)) => RunLine::failed(index, seed, pred_on, "error", e.to_string(), params),
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "panic".into());
            // A panic may leave the renderer mid-frame: start a fresh one next time.
            *source = None;
            RunLine::failed(index, seed, pred_on, "panic", msg, params)
        }
    }
}

/// Runs (or resumes) a batch; returns the summary.
pub fn run_batch(scene: &Scene, opts: &BatchOptions) -> Result<Summary, BatchError> {
    run_batch_counted(scene, opts).map(|(s, _)| s)
}

/// [`run_batch`], also returning how many runs this call ran (the rest were resumed).
pub fn run_batch_counted(
    scene: &Scene,
    opts: &BatchOptions,
) -> Result<(Summary, usize), BatchError> {
    if opts.runs == 0 {
        return Err(BatchError::Option("--runs must be at least 1".into()));
    }
    if opts.runs > MAX_RUNS {
        return Err(BatchError::Option(format!(
            "--runs {}: at most {MAX_RUNS} runs in one batch",
            opts.runs
        )));
    }
    if opts.jobs == 0 {
        return Err(BatchError::Option("--jobs must be at least 1".into()));
    }
    let jobs = if opts.jobs > max_jobs() {
        eprintln!(
            "docksim: --jobs {} capped at {} ({JOBS_PER_CORE} × the {} cores available)",
            opts.jobs,
            max_jobs(),
            max_jobs() / JOBS_PER_CORE
        );
        max_jobs()
    } else {
        opts.jobs
    };
    let spec = WorkerSpec {
        model_version: MODEL_VERSION,
        scene: scene.clone(),
        master: opts.seed,
        prediction: opts.prediction,
        whole_frames: opts.whole_frames,
    };
    // Worker processes start first: each makes its renderer (llvmpipe, its pipelines)
    // while this process checks the scene and the folder, which took as long (about
    // 0.1 s). Those not needed (a batch resumed with fewer runs left than jobs, or one
    // refused below) are stopped unused.
    let started = match &opts.workers {
        Workers::Processes(exe) => {
            if spec.reaches_a_worker_exactly() {
                Some(start_workers(exe, &spec, jobs))
            } else {
                eprintln!(
                    "docksim: some of the scene's numbers would reach a worker process rounded (JSON): the {jobs} jobs run as threads of this process instead"
                );
                None
            }
        }
        Workers::Threads => None,
    };
    crate::check::check(scene)
        .map_err(|e| BatchError::Option(format!("the scene is refused: {e}")))?;
    crate::output::check_dir(&opts.out).map_err(|e| path_err(&opts.out, e))?;
    // The adapter the runs' frames will be drawn on (refused now, before a folder is
    // made, when there is none).
    let renderer = crate::render::device::chosen_identity()?;
    fs::create_dir_all(&opts.out)
        .map_err(|e| io_err(&opts.out, format!("cannot create it: {e}")))?;
    let _lock = lock_folder(&opts.out)?;
    let manifest = Manifest {
        scene: scene.name.clone(),
        scene_hash: scene_hash(scene),
        master_seed: opts.seed,
        runs: opts.runs,
        prediction: opts.prediction,
        shard: [opts.shard.0, opts.shard.1],
        model_version: MODEL_VERSION,
        renderer: Some(renderer),
    };
    let mpath = opts.out.join("batch.json");
    let rpath = opts.out.join("runs.jsonl");
    for p in [&mpath, &rpath, &opts.out.join("summary.json")] {
        crate::output::check_file(p).map_err(|e| path_err(p, e))?;
    }
    let has_runs = fs::metadata(&rpath).is_ok_and(|m| m.len() > 0);
    let old = if fs::symlink_metadata(&mpath).is_ok() {
        match read_manifest(&mpath) {
            Ok(m) => Some(m),
            Err(e) if has_runs => {
                return Err(io_err(
                    &mpath,
                    format!(
                        "{}; {} holds runs whose batch is therefore unknown: refusing to adopt them (move runs.jsonl away or use another --out)",
                        docksim_scene::issue::chain(&e),
                        rpath.display()
                    ),
                ));
            }
            Err(_) => None,
        }
    } else if has_runs {
        return Err(io_err(
            &rpath,
            "holds runs but the folder has no batch.json: whose batch they are is unknown; refusing to adopt them (move runs.jsonl away or use another --out)",
        ));
    } else {
        None
    };
    if let Some(old) = old {
        let clash = old.renderer_clash(&manifest);
        // The batches compared but for their renderers (a manifest written before the
        // renderer was recorded has none: its runs are adopted).
        let old = Manifest {
            renderer: manifest.renderer.clone(),
            ..old
        };
        if old != manifest
            && old.shard != manifest.shard
            && (Manifest {
                shard: manifest.shard,
                ..old.clone()
            }) == manifest
        {
            let ([i, n], [j, m]) = (old.shard, manifest.shard);
            return Err(io_err(
                &mpath,
                format!(
                    "holds shard {i} of {n} of this batch, but this task is shard {j} of {m}: a resubmitted Slurm array task (its shard is then taken from the new array)? give --shard-count {n} (the array task id is then the shard index) or --shard-index {i} --shard-count {n}; else use another --out"
                ),
            ));
        }
        if old.model_version != manifest.model_version {
            return Err(io_err(
                &mpath,
                format!(
                    "holds a batch of another docksim model (version {}; this docksim runs version {}, see `MODEL_VERSION`): its runs would not match new ones; use another --out",
                    old.model_version, manifest.model_version
                ),
            ));
        }
        if old != manifest {
            return Err(io_err(
                &mpath,
                format!(
                    "holds another batch (scene {} {}, seed {}, {} runs, prediction {:?}, shard {:?}); this one is scene {} {}, seed {}, {} runs, prediction {:?}, shard {:?}: use another --out",
                    old.scene,
                    old.scene_hash,
                    old.master_seed,
                    old.runs,
                    old.prediction,
                    old.shard,
                    manifest.scene,
                    manifest.scene_hash,
                    manifest.master_seed,
                    manifest.runs,
                    manifest.prediction,
                    manifest.shard
                ),
            ));
        }
        if let Some((was, now)) = clash {
            return Err(io_err(
                &mpath,
                format!(
                    "holds runs of this batch drawn on {was}; this docksim would draw on {now}: frames of two rasterizers differ pixel for pixel, so their runs would not be one batch; resume on that adapter (`docksim adapters`, `WGPU_ADAPTER_NAME`, `WGPU_BACKEND`) or use another --out"
                ),
            ));
        }
    } else {
        let text = serde_json::to_string_pretty(&manifest).map_err(|e| io_err(&mpath, e))?;
        write_atomic(&mpath, text.as_bytes()).map_err(|e| io_err(&mpath, e))?;
    }
    let done: std::collections::HashSet<u64> = read_runs(&rpath, &manifest)?
        .iter()
        .map(|r| r.index)
        .collect();
    // The shard's indices, lazily: nothing is allocated in proportion to --runs.
    let (shard_i, shard_n) = opts.shard;
    let in_shard = if shard_i < opts.runs {
        (opts.runs - shard_i).div_ceil(shard_n)
    } else {
        0
    };
    let todo_len = in_shard.saturating_sub(done.len() as u64);
    let step = usize::try_from(shard_n).unwrap_or(usize::MAX);
    let todo = (shard_i..opts.runs)
        .step_by(step)
        .filter(|k| !done.contains(k));
    let mut file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&rpath)
        .map_err(|e| io_err(&rpath, e))?;
    // A line cut by a crash ends without a newline: end it, so the next run's line
    // starts on its own (the cut line is skipped when read, its run redone).
    if fs::read(&rpath).is_ok_and(|b| b.last().is_some_and(|&c| c != b'\n')) {
        writeln!(file).map_err(|e| io_err(&rpath, e))?;
    }
    let file = Mutex::new(file);
    let bar = &opts.progress;
    bar.start("runs", todo_len);
    // The first write error stops the batch: no run starts after it (those running on
    // other jobs finish, and their lines are not written), and it is the error returned.
    let first_error: Mutex<Option<std::io::Error>> = Mutex::new(None);
    let stopped = AtomicBool::new(false);
    let ran = AtomicUsize::new(0);
    let recorded = AtomicUsize::new(0);
    // A run's line, written whole (newline included) in one write; `Err` stops the batch.
    // `text` is `line` as JSON: a worker process's own text, never parsed and written
    // again (serde_json's parser may round a float's last digit).
    let record = |line: &RunLine, text: String| -> Result<(), ()> {
        ran.fetch_add(1, Ordering::Relaxed);
        let mut text = text;
        text.push('\n');
        let Ok(mut f) = file.lock() else {
            return Err(());
        };
        if stopped.load(Ordering::SeqCst) {
            return Err(());
        }
        if let Err(e) = f.write_all(text.as_bytes()).and_then(|()| f.flush()) {
            stopped.store(true, Ordering::SeqCst);
            if let Ok(mut w) = first_error.lock() {
                w.get_or_insert(e);
            }
            return Err(());
        }
        recorded.fetch_add(1, Ordering::Relaxed);
        bar.advance(1, &line.outcome);
        Ok(())
    };
    let worker_error = match started {
        Some(mut workers) => {
            // No more workers than runs to make (none when the batch is complete).
            workers.truncate(usize::try_from(todo_len).map_or(jobs, |n| n.min(jobs)));
            run_on_processes(workers, todo, &stopped, &record)
        }
        None => {
            let pooled = on_joined_pool(jobs, || {
                todo.par_bridge().try_for_each_init(
                    || None::<FrameSource>,
                    |source, k| {
                        if stopped.load(Ordering::SeqCst) {
                            return Err(());
                        }
                        let line = run_one(
                            scene,
                            opts.seed,
                            k,
                            opts.prediction,
                            opts.whole_frames,
                            source,
                        );
                        record(&line, serde_json::to_string(&line).unwrap_or_default())
                    },
                )
            });
            pooled.err().map(|e| format!("--jobs {jobs}: {e}"))
        }
    };
    bar.finish();
    if let Some(reason) = worker_error {
        let (ran, recorded) = (ran.load(Ordering::SeqCst), recorded.load(Ordering::SeqCst));
        return Err(BatchError::Worker(format!(
            "{reason}: the batch stopped after {ran} runs this time ({recorded} recorded; \
             every run not recorded is run when the batch is resumed into {})",
            opts.out.display()
        )));
    }
    if let Some(e) = first_error.into_inner().ok().flatten() {
        let (ran, recorded) = (ran.into_inner(), recorded.into_inner());
        return Err(io_err(
            &rpath,
            format!(
                "{e}: the batch stopped at this first write error, after {ran} runs this time \
                 ({recorded} recorded; the {} not recorded and every run not started are run \
                 when the batch is resumed into the same folder)",
                ran - recorded
            ),
        ));
    }
    let runs = read_runs(&rpath, &manifest)?;
    Ok((
        write_summary(&opts.out, &manifest, &runs)?,
        ran.into_inner(),
    ))
}

/// `jobs` worker processes of `exe` ([`super::worker`]) started with `spec`, or why
/// each could not be.
fn start_workers(
    exe: &std::path::Path,
    spec: &WorkerSpec,
    jobs: usize,
) -> Vec<Result<WorkerProcess, String>> {
    let spec = match serde_json::to_string(spec) {
        Ok(s) => s,
        Err(e) => {
            return (0..jobs)
                .map(|_| Err(format!("the batch's worker spec: {e}")))
                .collect();
        }
    };
    let inline_raster = super::worker::inline_raster(jobs);
    (0..jobs)
        .map(|_| WorkerProcess::start(exe, &spec, inline_raster))
        .collect()
}

/// Runs the `todo` runs on the `workers` ([`start_workers`]), each line recorded as it
/// comes; the first worker failure stops the batch and is returned.
fn run_on_processes(
    workers: Vec<Result<WorkerProcess, String>>,
    todo: impl Iterator<Item = u64> + Send,
    stopped: &AtomicBool,
    record: &(impl Fn(&RunLine, String) -> Result<(), ()> + Sync),
) -> Option<String> {
    let todo = Mutex::new(todo);
    let failure: Mutex<Option<String>> = Mutex::new(None);
    let fail = |reason: String| {
        stopped.store(true, Ordering::SeqCst);
        if let Ok(mut f) = failure.lock() {
            f.get_or_insert(reason);
        }
    };
    std::thread::scope(|s| {
        let threads: Vec<_> = workers
            .into_iter()
            .map(|started| {
                let (todo, fail) = (&todo, &fail);
                s.spawn(move || {
                    let mut worker = match started {
                        Ok(w) => w,
                        Err(e) => return fail(e),
                    };
                    loop {
                        if stopped.load(Ordering::SeqCst) {
                            return;
                        }
                        let next = todo.lock().ok().and_then(|mut t| t.next());
                        let Some(k) = next else { break };
                        match worker.run(k) {
                            Ok((line, text)) => {
                                if record(&line, text).is_err() {
                                    return;
                                }
                            }
                            Err(e) => return fail(e),
                        }
                    }
                    if let Err(e) = worker.finish() {
                        fail(e);
                    }
                })
            })
            .collect();
        for t in threads {
            if let Err(panic) = t.join() {
                std::panic::resume_unwind(panic);
            }
        }
    });
    failure.into_inner().ok().flatten()
}

/// Runs `work` on a pool of `jobs` threads and returns once every one of them has
/// ended, its thread-exit clean-up included (each is joined, not only told to stop).
///
/// A rayon pool's threads end on their own after the pool is dropped. A batch's threads
/// hold GL contexts (Mesa's EGL and llvmpipe): if one is still in its thread-exit
/// clean-up when the process exits, that clean-up and the libraries' destructors race,
/// and glibc aborts on the corrupted heap ("corrupted size vs. prev_size in fastbins",
/// about 1 batch in 50 under load). Joining them first leaves nothing to race.
pub(crate) fn on_joined_pool<R: Send>(
    jobs: usize,
    work: impl FnOnce() -> R + Send,
) -> Result<R, rayon::ThreadPoolBuildError> {
    let mut threads = Vec::with_capacity(jobs);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .spawn_handler(|thread| {
            let mut b = std::thread::Builder::new();
            if let Some(name) = thread.name() {
                b = b.name(name.to_owned());
            }
            if let Some(size) = thread.stack_size() {
                b = b.stack_size(size);
            }
            threads.push(b.spawn(move || thread.run())?);
            Ok(())
        })
        .build()?;
    let out = pool.install(work);
    drop(pool);
    for t in threads {
        // A pool thread runs jobs under rayon's own panic handling: it returns.
        let _ = t.join();
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::on_joined_pool;
    use std::sync::atomic::{AtomicUsize, Ordering};

    static ENDED: AtomicUsize = AtomicUsize::new(0);

    /// Counts, at thread exit, the threads that touched it.
    struct AtExit;
    impl Drop for AtExit {
        fn drop(&mut self) {
            // Late in the thread's exit, as a GL library's own clean-up would be.
            std::thread::sleep(std::time::Duration::from_millis(20));
            ENDED.fetch_add(1, Ordering::SeqCst);
        }
    }
    thread_local!(static MARK: AtExit = const { AtExit });

    #[test]
    fn a_joined_pool_returns_after_its_threads_exit_clean_up() {
        let jobs = 3;
        let ran = on_joined_pool(jobs, || {
            rayon::broadcast(|ctx| {
                MARK.with(|_| ());
                ctx.index()
            })
        })
        .expect("the pool is built");
        assert_eq!(ran, (0..jobs).collect::<Vec<_>>());
        // Every pool thread's thread-local destructor has run to its end.
        assert_eq!(ENDED.load(Ordering::SeqCst), jobs);
    }
}
