//! A dataset's frames made in worker processes: `docksim dataset` starts one copy of
//! itself a core (`docksim dataset-worker`, at most [`MAX_JOBS`]), gives each every N-th
//! frame still to make, and appends to `labels.jsonl` the label lines they send back,
//! each once its frame's files are on disk. The files are those the threads of one
//! process would write: a frame is a pure function of the scene, the options, the seed
//! and its index.
//!
//! Why processes: the threads of one process share one EGL display, so one llvmpipe
//! screen and its one rasterizer, which draws the render threads' scenes one after
//! another; two processes each have their own (as `docksim batch --jobs N` does; the
//! figures are in the README).
//!
//! # The protocol (one JSON document a line, UTF-8)
//! - The parent writes the [`WorkerSpec`] line. The worker's standard input then stays
//!   open: when it closes, the worker renders and writes no further frame.
//! - The worker sends a `frame` [`Message`] for each frame whose files are on disk (its
//!   label line and stage times), in any order, and last an `end` message (the frames it
//!   rendered, its adapter, the error that stopped it, if any).
//! - The parent closes the worker's input after `end`; the worker then exits, status 0.
//!   Nothing else goes to its standard output; its standard error is the parent's.
//! - A worker writes only into a folder that its parent process holds locked (the
//!   folder's `.docksim.lock` locked and holding the parent's PID).

use std::collections::HashSet;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use serde::{Deserialize, Serialize};

use super::manifest::MAX_LABEL_LINE_BYTES;
use super::pipeline::{Made, StageTimes, make_frames};
use super::{DatasetError, DatasetOptions, RENDER_VERSION};
use crate::batch::{
    INLINE_LOOPS, INLINE_RASTER, MALLOC_TUNABLES, Workers, inline_raster, read_line,
};
use crate::output::LOCK_FILE;
use crate::scene::Scene;

/// The subcommand that makes a docksim binary a dataset worker.
pub const WORKER_COMMAND: &str = "dataset-worker";

/// Most worker processes of one dataset (each holds a device and a frame pipeline).
const MAX_JOBS: usize = 8;

/// The longest spec line a worker reads: a scene (a few kB) and up to
/// [`super::MAX_FRAMES`] frame indices.
const MAX_SPEC_LINE: u64 = 64 << 20;

/// The longest message line the parent reads: a label line, escaped, and its times.
const MAX_MESSAGE_LINE: u64 = 4 * MAX_LABEL_LINE_BYTES;

/// What a worker makes: the dataset's scene and options, and its frames. Sent as the
/// first line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkerSpec {
    /// The parent's [`RENDER_VERSION`]: a worker of another build refuses to run.
    pub render_version: u32,
    /// The parent's crate version.
    pub version: String,
    /// The dataset's scene.
    pub scene: Scene,
    /// The dataset's options (its folder is the one the parent holds locked).
    pub options: DatasetOptions,
    /// The frames this worker makes.
    pub make: Vec<u32>,
}

impl WorkerSpec {
    fn new(scene: &Scene, opts: &DatasetOptions, make: Vec<u32>) -> Self {
        Self {
            render_version: RENDER_VERSION,
            version: env!("CARGO_PKG_VERSION").to_owned(),
            scene: scene.clone(),
            options: DatasetOptions {
                progress: crate::output::ProgressSink::default(),
                workers: Workers::Threads,
                ..opts.clone()
            },
            make,
        }
    }
}

/// A line a worker sends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
enum Message {
    /// Frame `k`'s files are on disk: its label line (newline included) and times.
    Frame {
        k: u32,
        line: String,
        times: StageTimes,
    },
    /// The worker is done: frames rendered, its adapter, what stopped it.
    End {
        rendered: u32,
        adapter: String,
        error: Option<Failure>,
    },
}

/// The error that stopped a worker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Failure {
    /// A render error (else a label, encode or write error, at which the run stops).
    render: bool,
    message: String,
}

/// How many worker processes make `frames` frames: one a core, at most [`MAX_JOBS`] and
/// one a frame.
fn jobs(frames: usize) -> usize {
    std::thread::available_parallelism()
        .map_or(1, std::num::NonZero::get)
        .min(MAX_JOBS)
        .min(frames)
}

/// Worker processes ready to make `frames`: `None` when the frames are to be made in
/// this process (threads asked for, one core or one frame, or a spec that would not reach
/// a worker exactly: JSON carries each float as its shortest decimal, which serde_json's
/// parser may round 1 ulp off when it has 16 or more digits).
pub(super) fn plan(scene: &Scene, opts: &DatasetOptions, frames: &[u32]) -> Option<Plan> {
    let Workers::Processes(exe) = &opts.workers else {
        return None;
    };
    let n = jobs(frames.len());
    if n < 2 {
        return None;
    }
    let mut specs = Vec::with_capacity(n);
    for w in 0..n {
        let make: Vec<u32> = frames.iter().copied().skip(w).step_by(n).collect();
        let spec = WorkerSpec::new(scene, opts, make);
        let text = serde_json::to_string(&spec).ok()?;
        let back: WorkerSpec = serde_json::from_str(&text).ok()?;
        if back != spec {
            return None;
        }
        specs.push((spec.make, text));
    }
    Some(Plan {
        exe: exe.clone(),
        specs,
    })
}

/// Checks that `out`'s lock is held by this process's parent: a worker writes only into
/// the folder its parent has locked.
fn check_parent_lock(out: &Path) -> Result<(), String> {
    let path = out.join(LOCK_FILE);
    let mut f =
        std::fs::File::open(&path).map_err(|e| format!("cannot open {}: {e}", path.display()))?;
    match f.try_lock_shared() {
        Err(std::fs::TryLockError::WouldBlock) => {}
        Ok(()) => {
            return Err(format!(
                "{} is not locked: a dataset worker writes only into a folder its parent \
                 `docksim dataset` holds locked",
                out.display()
            ));
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(format!("cannot check the lock {}: {e}", path.display()));
        }
    }
    let mut pid = String::new();
    let _ = (&mut f).take(64).read_to_string(&mut pid);
    #[cfg(unix)]
    if pid.trim() != std::os::unix::process::parent_id().to_string() {
        return Err(format!(
            "{} is locked by another process than this worker's parent",
            out.display()
        ));
    }
    Ok(())
}

/// Serves as a dataset worker: reads the spec from `input`, makes its frames, sends their
/// messages to `output` (`docksim dataset-worker` on its standard input and output).
pub fn serve(
    mut input: impl BufRead + Send,
    output: impl Write + Send,
) -> Result<(), DatasetError> {
    let bad = |reason: String| DatasetError::Worker(format!("dataset worker: {reason}"));
    let spec = read_line(&mut input, MAX_SPEC_LINE, "spec line")
        .map_err(bad)?
        .ok_or_else(|| bad("no spec line on the standard input".into()))?;
    let spec: WorkerSpec = serde_json::from_str(&spec)
        .map_err(|e| bad(format!("the spec line is not a worker spec: {e}")))?;
    let version = env!("CARGO_PKG_VERSION");
    if spec.render_version != RENDER_VERSION || spec.version != version {
        return Err(bad(format!(
            "the parent is docksim {} (render version {}), this worker {version} ({RENDER_VERSION}): another build",
            spec.version, spec.render_version
        )));
    }
    check_parent_lock(&spec.options.out).map_err(bad)?;
    let opts = &spec.options;
    let output = Mutex::new(output);
    let send = |m: &Message| -> Result<(), DatasetError> {
        let mut text =
            serde_json::to_string(m).map_err(|e| bad(format!("cannot encode a message: {e}")))?;
        text.push('\n');
        let mut o = output
            .lock()
            .map_err(|_| bad("another thread failed while sending".into()))?;
        o.write_all(text.as_bytes())
            .and_then(|()| o.flush())
            .map_err(|e| bad(format!("cannot send a message to the parent: {e}")))
    };
    let stopped = AtomicBool::new(false);
    std::thread::scope(|s| {
        // The parent closes the input to stop this worker (or it has ended): no frame is
        // rendered or written after that.
        s.spawn(|| {
            let _ = std::io::copy(&mut input, &mut std::io::sink());
            stopped.store(true, Ordering::SeqCst);
        });
        let made = make_frames(
            &spec.scene,
            opts,
            &spec.make,
            1,
            &stopped,
            &|k, line, times| {
                send(&Message::Frame {
                    k,
                    line: line.to_owned(),
                    times: *times,
                })
            },
            &|| {},
        );
        let end = match made {
            Ok(m) => {
                let error = match (m.first_error, m.render_error) {
                    (Some(e), _) => Some(Failure {
                        render: false,
                        message: e.to_string(),
                    }),
                    (None, Some(e)) => Some(Failure {
                        render: true,
                        message: e.to_string(),
                    }),
                    (None, None) => None,
                };
                Message::End {
                    rendered: m.rendered,
                    adapter: m.adapter,
                    error,
                }
            }
            Err(e) => Message::End {
                rendered: 0,
                adapter: String::new(),
                error: Some(Failure {
                    render: true,
                    message: e.to_string(),
                }),
            },
        };
        send(&end)
    })
}

/// Worker processes ready to start, from [`plan`].
pub(super) struct Plan {
    exe: PathBuf,
    /// Each worker's frames and spec line.
    specs: Vec<(Vec<u32>, String)>,
}

/// What the parent gathers from its workers.
#[derive(Default)]
struct Gathered {
    rendered: u32,
    written: u32,
    frame_ms: Vec<f64>,
    stages: StageTimes,
    adapter: String,
    render_error: Option<DatasetError>,
    first_error: Option<DatasetError>,
}

impl Plan {
    /// The worker processes.
    pub(super) fn jobs(&self) -> u32 {
        u32::try_from(self.specs.len()).unwrap_or(u32::MAX)
    }

    /// Starts the workers and appends each frame's line with `append` as it comes
    /// (`advance`d once a frame); the first error stops every worker. Fails when a worker
    /// cannot be started.
    pub(super) fn make(
        self,
        append: &(dyn Fn(&str) -> Result<(), DatasetError> + Sync),
        advance: &(dyn Fn() + Sync),
    ) -> Result<Made, DatasetError> {
        let mut children = Vec::with_capacity(self.specs.len());
        let mut stdins: Vec<Mutex<Option<ChildStdin>>> = Vec::with_capacity(self.specs.len());
        // A worker that cannot be started stops those started before it (their input
        // closes) and is waited for with them.
        let abandon = |children: Vec<(Child, BufReader<ChildStdout>, HashSet<u32>)>,
                       stdins: Vec<Mutex<Option<ChildStdin>>>,
                       e: DatasetError| {
            drop(stdins);
            for (mut c, _, _) in children {
                let _ = c.wait();
            }
            Err(e)
        };
        for (make, text) in &self.specs {
            let mut command = Command::new(&self.exe);
            // A worker a core (or two): each rasterizes and runs its noise loops on its own
            // thread (randomized frames, 8 alternated rounds: faster in each, 28.5 against
            // 26.5 frames/s at the median, CPU 13.4 s against 14.4 per 200 frames).
            let inline = inline_raster(self.specs.len());
            let settings = [
                (INLINE_RASTER, inline),
                (INLINE_LOOPS, inline),
                (MALLOC_TUNABLES, true),
            ];
            for ((key, value), wanted) in settings {
                if wanted && std::env::var_os(key).is_none() {
                    command.env(key, value);
                }
            }
            let spawned = command
                .arg(WORKER_COMMAND)
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit())
                .spawn();
            let mut child = match spawned {
                Ok(c) => c,
                Err(e) => {
                    let e = DatasetError::Worker(format!(
                        "cannot start the dataset worker {}: {e}",
                        self.exe.display()
                    ));
                    return abandon(children, stdins, e);
                }
            };
            let (Some(mut stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
                let _ = child.kill();
                let _ = child.wait();
                let e = DatasetError::Worker(
                    "the dataset worker's standard input or output is not piped".into(),
                );
                return abandon(children, stdins, e);
            };
            if let Err(e) = stdin
                .write_all(text.as_bytes())
                .and_then(|()| stdin.write_all(b"\n"))
                .and_then(|()| stdin.flush())
            {
                drop(stdin);
                let status = child.wait().map(|s| s.to_string()).unwrap_or_default();
                let e = DatasetError::Worker(format!(
                    "cannot send the dataset worker its spec ({e}; it ended: {status})"
                ));
                return abandon(children, stdins, e);
            }
            let part: HashSet<u32> = make.iter().copied().collect();
            children.push((child, BufReader::new(stdout), part));
            stdins.push(Mutex::new(Some(stdin)));
        }
        let gathered = Mutex::new(Gathered::default());
        let stopped = AtomicBool::new(false);
        // Closing a worker's input stops it.
        let stop_all = || {
            stopped.store(true, Ordering::SeqCst);
            for s in &stdins {
                if let Ok(mut s) = s.lock() {
                    s.take();
                }
            }
        };
        let fail = |e: DatasetError| {
            if let Ok(mut g) = gathered.lock() {
                g.first_error.get_or_insert(e);
            }
            stop_all();
        };
        std::thread::scope(|s| {
            for (w, ((child, stdout, part), stdin)) in children.iter_mut().zip(&stdins).enumerate()
            {
                let (gathered, stopped, stop_all, fail) = (&gathered, &stopped, &stop_all, &fail);
                s.spawn(move || {
                    let mut seen = HashSet::new();
                    let mut ended = false;
                    loop {
                        let text = match read_line(stdout, MAX_MESSAGE_LINE, "worker's message")
                        {
                            Ok(Some(t)) => t,
                            Ok(None) => break,
                            Err(e) => {
                                fail(DatasetError::Worker(format!("dataset worker {w}: {e}")));
                                break;
                            }
                        };
                        match serde_json::from_str::<Message>(&text) {
                            Ok(Message::Frame { k, line, times }) => {
                                if !part.contains(&k) || !seen.insert(k) {
                                    fail(DatasetError::Worker(format!(
                                        "dataset worker {w} sent frame {k}, not one of its frames or twice"
                                    )));
                                    continue;
                                }
                                if stopped.load(Ordering::SeqCst) {
                                    continue;
                                }
                                if let Err(e) = append(&line) {
                                    fail(e);
                                    continue;
                                }
                                if let Ok(mut g) = gathered.lock() {
                                    g.written += 1;
                                    g.stages.add(&times);
                                    g.frame_ms.push(times.render_s * 1e3);
                                }
                                advance();
                            }
                            Ok(Message::End {
                                rendered,
                                adapter,
                                error,
                            }) => {
                                ended = true;
                                if let Ok(mut g) = gathered.lock() {
                                    g.rendered += rendered;
                                    if g.adapter.is_empty() {
                                        g.adapter = adapter;
                                    }
                                    match error {
                                        Some(f) if f.render => {
                                            g.render_error
                                                .get_or_insert(DatasetError::Worker(f.message));
                                        }
                                        Some(f) => {
                                            g.first_error
                                                .get_or_insert(DatasetError::Worker(f.message));
                                        }
                                        None => {}
                                    }
                                    if g.render_error.is_some() || g.first_error.is_some() {
                                        drop(g);
                                        stop_all();
                                    }
                                }
                                // Done: its input closes, and it exits.
                                if let Ok(mut s) = stdin.lock() {
                                    s.take();
                                }
                            }
                            Err(e) => fail(DatasetError::Worker(format!(
                                "dataset worker {w} sent a line that is not a message: {e}"
                            ))),
                        }
                    }
                    if let Ok(mut s) = stdin.lock() {
                        s.take();
                    }
                    let status = child.wait();
                    let clean = status.as_ref().is_ok_and(std::process::ExitStatus::success);
                    if !(ended && clean) {
                        let status = status.map_or_else(|e| e.to_string(), |s| s.to_string());
                        fail(DatasetError::Worker(format!(
                            "dataset worker {w} ended before it finished ({status})"
                        )));
                    }
                });
            }
        });
        let g = gathered.into_inner().unwrap_or_default();
        Ok(Made {
            rendered: g.rendered,
            written: g.written,
            frame_ms: g.frame_ms,
            stages: g.stages,
            adapter: g.adapter,
            render_error: g.render_error,
            first_error: g.first_error,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::DomainRandomization;

    fn scene() -> Scene {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/z-motion.json");
        Scene::load(Path::new(path)).expect("scene")
    }

    fn options(out: &Path, workers: Workers) -> DatasetOptions {
        DatasetOptions {
            frames: 7,
            seed: 3,
            out: out.to_owned(),
            randomize_lighting: true,
            randomize_noise: false,
            occluded_fraction: 0.25,
            progress: crate::output::ProgressSink::default(),
            split: "train_pbr".into(),
            domain: DomainRandomization::default(),
            workers,
        }
    }

    #[test]
    fn the_frames_are_dealt_to_the_workers_once_each() {
        let s = scene();
        let dir = tempfile::tempdir().expect("tempdir");
        let frames = [0, 2, 3, 4, 5, 6];
        assert!(plan(&s, &options(dir.path(), Workers::Threads), &frames).is_none());
        let procs = options(dir.path(), Workers::Processes("docksim".into()));
        assert!(
            plan(&s, &procs, &frames[..1]).is_none(),
            "one frame: threads"
        );
        let Some(p) = plan(&s, &procs, &frames) else {
            assert_eq!(
                jobs(frames.len()),
                1,
                "only on one core are there no workers"
            );
            return;
        };
        assert_eq!(p.jobs() as usize, jobs(frames.len()));
        let mut dealt: Vec<u32> = p.specs.iter().flat_map(|(m, _)| m.clone()).collect();
        dealt.sort_unstable();
        assert_eq!(dealt, frames);
        // Each spec line is what its worker reads: the scene and options exactly.
        for (make, text) in &p.specs {
            let spec: WorkerSpec = serde_json::from_str(text).expect("spec");
            assert_eq!(&spec.make, make);
            assert_eq!(spec.scene, s);
            assert_eq!(spec.options, options(dir.path(), Workers::Threads));
        }
    }

    #[test]
    fn a_worker_that_cannot_start_fails_the_dataset_and_names_it() {
        if jobs(2) < 2 {
            return; // One core: the frames are made in threads.
        }
        let dir = tempfile::tempdir().expect("tempdir");
        let out = dir.path().join("ds");
        let missing = dir.path().join("no-such-docksim");
        let mut opts = options(&out, Workers::Processes(missing.clone()));
        opts.frames = 2;
        let err = super::super::generate(&scene(), &opts)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("cannot start the dataset worker") && err.contains("no-such-docksim"),
            "{err}"
        );
        assert!(
            !out.join("labels.jsonl").exists()
                || std::fs::read(out.join("labels.jsonl"))
                    .expect("labels")
                    .is_empty()
        );
    }

    #[test]
    fn messages_carry_a_label_line_as_it_is() {
        let m = Message::Frame {
            k: 4,
            line: "{\"a\":\"x\\\"y\"}\n".into(),
            times: StageTimes {
                render_s: 0.25,
                ..StageTimes::default()
            },
        };
        let text = serde_json::to_string(&m).expect("message");
        assert!(!text.contains('\n'), "one line: {text}");
        assert_eq!(serde_json::from_str::<Message>(&text).expect("back"), m);
    }

    #[test]
    fn a_worker_writes_only_into_a_folder_its_parent_holds_locked() {
        let dir = tempfile::tempdir().expect("tempdir");
        let err = check_parent_lock(dir.path()).unwrap_err();
        assert!(err.contains(".docksim.lock"), "{err}");
        std::fs::write(dir.path().join(LOCK_FILE), b"1\n").expect("lock file");
        let err = check_parent_lock(dir.path()).unwrap_err();
        assert!(err.contains("is not locked"), "{err}");
        // Locked by this process, which is not the worker's parent (this test's own).
        let _lock = crate::output::lock_folder(dir.path()).expect("lock");
        let err = check_parent_lock(dir.path()).unwrap_err();
        assert!(
            err.contains("another process than this worker's parent"),
            "{err}"
        );
    }

    #[test]
    fn a_worker_refuses_a_bad_spec_and_names_it() {
        let serve_text = |t: &str| {
            serve(std::io::Cursor::new(t.as_bytes().to_vec()), Vec::new())
                .unwrap_err()
                .to_string()
        };
        assert!(serve_text("").contains("no spec line"));
        assert!(serve_text("{}\n").contains("not a worker spec"));
        let dir = tempfile::tempdir().expect("tempdir");
        let mut spec = WorkerSpec::new(&scene(), &options(dir.path(), Workers::Threads), vec![0]);
        spec.version = "0.0.0-other".into();
        let text = serde_json::to_string(&spec).expect("spec") + "\n";
        assert!(serve_text(&text).contains("another build"));
        // This build's spec, into a folder no parent has locked: refused before a frame.
        let spec = WorkerSpec::new(&scene(), &options(dir.path(), Workers::Threads), vec![0]);
        let text = serde_json::to_string(&spec).expect("spec") + "\n";
        assert!(serve_text(&text).contains(".docksim.lock"));
        assert!(!dir.path().join("train_pbr").exists());
    }
}
