//! A batch's jobs as worker processes: `docksim batch --jobs N` (N ≥ 2) starts N copies
//! of itself (`docksim batch-worker`), hands each a run index at a time and writes the
//! lines they send back, as the threads of one process would.
//!
//! Why processes: the threads of one process share one EGL display, so one llvmpipe
//! screen and its one rasterizer, whose scenes are drawn one after another under a lock.
//! Two jobs' frames then wait on each other, and two threads left about 10 % of the two
//! cores idle; two processes each have their own rasterizer (the figures are in the
//! README). The runs are the same: a run is a pure function of the scene, the master
//! seed, its index and the options, whichever process or thread runs it.
//!
//! # The protocol (one JSON document a line, UTF-8)
//! - The parent writes the [`WorkerSpec`] line, then one run index a line.
//! - The worker answers each index with that run's [`RunLine`], in order.
//! - The parent closes the worker's standard input when no run is left: the worker ends,
//!   exit status 0. Nothing else is written to the worker's standard output; its errors
//!   go to its standard error, which is the parent's.

use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use serde::{Deserialize, Serialize};

use super::run::{RunLine, run_one};
use super::{BatchError, MAX_RUNS, MODEL_VERSION};
use crate::frames::{FrameSource, ViewKind};
use crate::scene::Scene;

/// Where a batch's jobs run.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum Workers {
    /// Threads of this process (any program calling the library).
    #[default]
    Threads,
    /// Worker processes of this executable, a docksim binary started with the
    /// `batch-worker` argument, one a job (the CLI's default).
    Processes(PathBuf),
}

/// The subcommand that makes a docksim binary a worker.
pub const WORKER_COMMAND: &str = "batch-worker";

/// The environment a worker gets when each has at most two cores (see [`inline_raster`]):
/// Mesa's llvmpipe then rasterizes on the calling thread instead of its own threads
/// (`LP_NUM_THREADS=0`). Each worker process has its own llvmpipe, and by default each
/// starts a rasterizer thread per core: with every core already running a worker, those
/// threads only add hand-overs, and one worker on two cores gains nothing from them
/// either (it spends 8-18 % more CPU for the same runs/min). The pixels are the same
/// (llvmpipe's tiles are drawn the same whichever thread draws them); the figures are in
/// the README.
pub const INLINE_RASTER: (&str, &str) = ("LP_NUM_THREADS", "0");

/// With [`INLINE_RASTER`], a worker's own parallel loops (the camera noise of a whole
/// frame) run on its thread alone too (`RAYON_NUM_THREADS=1`): with a worker a core, a
/// second rayon thread only spins beside the other worker (one worker on two cores:
/// 6.37 s of CPU for 12 runs against 6.85 with two rayon threads, 112.8 runs/min against
/// 109.0). A run is the same whatever the threads (its noise is counter-based).
pub const INLINE_LOOPS: (&str, &str) = ("RAYON_NUM_THREADS", "1");

/// glibc's malloc settings a worker process (a batch's or a dataset's) gets unless the
/// user has set `GLIBC_TUNABLES`: a frame's images (5 MB each) come from the heap and stay
/// there for the next frame, instead of each being mapped fresh and faulted in page by
/// page (glibc adapts its mmap threshold to the largest block freed, but then trims the
/// heap after each frame). Measured on 100 randomized dataset frames
/// (`--occluded-fraction 0.3 --randomize-lighting --randomize-noise`): 74 k page faults
/// against 331 k, CPU 6.32 s against 6.98, peak memory 192 MB against 190; on a 24-run
/// z-motion batch, the figures in the README. Other C libraries ignore the variable; the
/// outputs are the same either way.
pub const MALLOC_TUNABLES: (&str, &str) = (
    "GLIBC_TUNABLES",
    "glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=268435456",
);

/// Whether `workers` worker processes rasterize inline ([`INLINE_RASTER`]): when each
/// has at most two cores. Measured on two cores, with one and two workers; with more
/// cores a worker alone keeps llvmpipe's threads.
pub fn inline_raster(workers: usize) -> bool {
    2 * workers >= std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
}

/// The longest spec line a worker reads (a scene is a few kB).
const MAX_SPEC_LINE: u64 = 16 << 20;
/// The longest index line a worker reads, and run line the parent reads.
const MAX_INDEX_LINE: u64 = 64;
const MAX_RUN_LINE: u64 = 1 << 20;

/// What a worker runs: the batch's scene and options. Sent as the first line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkerSpec {
    /// The parent's [`MODEL_VERSION`]: a worker of another build refuses to run.
    pub model_version: u32,
    /// The batch's scene.
    pub scene: Scene,
    /// The master seed.
    pub master: u64,
    /// Prediction override.
    pub prediction: Option<bool>,
    /// Develop every frame whole.
    pub whole_frames: bool,
}

impl WorkerSpec {
    /// Whether a worker reads back exactly this spec: JSON carries each float as its
    /// shortest decimal, which serde_json's parser may round 1 ulp off when it has 16 or
    /// more digits (a scene built by a program, not typed). A worker parses with the same
    /// code, so this parse, here, is the worker's.
    pub fn reaches_a_worker_exactly(&self) -> bool {
        serde_json::to_string(self)
            .ok()
            .and_then(|t| serde_json::from_str::<Self>(&t).ok())
            .is_some_and(|back| back == *self)
    }
}

/// One line of at most `max` bytes (newline excluded); `None` at the end of the input.
pub(crate) fn read_line(
    input: &mut impl BufRead,
    max: u64,
    what: &str,
) -> Result<Option<String>, String> {
    let mut buf = Vec::new();
    let n = input
        .by_ref()
        .take(max + 1)
        .read_until(b'\n', &mut buf)
        .map_err(|e| format!("cannot read the {what}: {e}"))?;
    if n == 0 {
        return Ok(None);
    }
    if buf.last() == Some(&b'\n') {
        buf.pop();
    } else if n as u64 > max {
        return Err(format!("the {what} is longer than {max} bytes"));
    }
    String::from_utf8(buf)
        .map(Some)
        .map_err(|_| format!("the {what} is not UTF-8"))
}

/// Serves as a worker: reads the spec and then run indices from `input`, writes each
/// run's line to `output` (`docksim batch-worker` on its standard input and output).
pub fn serve(mut input: impl BufRead, mut output: impl Write) -> Result<(), BatchError> {
    let bad = |reason: String| BatchError::Worker(format!("batch worker: {reason}"));
    let spec = read_line(&mut input, MAX_SPEC_LINE, "spec line")
        .map_err(bad)?
        .ok_or_else(|| bad("no spec line on the standard input".into()))?;
    let spec: WorkerSpec = serde_json::from_str(&spec)
        .map_err(|e| bad(format!("the spec line is not a worker spec: {e}")))?;
    if spec.model_version != MODEL_VERSION {
        return Err(bad(format!(
            "the parent runs model version {}, this worker {MODEL_VERSION}: another docksim build",
            spec.model_version
        )));
    }
    // The renderer now, while the parent checks the scene (a run whose renderer could
    // not be made says why in its line, as when it is made for the first run).
    let mut source = FrameSource::new(&spec.scene, ViewKind::Camera).ok();
    while let Some(line) = read_line(&mut input, MAX_INDEX_LINE, "run index").map_err(bad)? {
        let index: u64 = line
            .trim()
            .parse()
            .map_err(|e| bad(format!("run index {line:?}: {e}")))?;
        if index >= MAX_RUNS {
            return Err(bad(format!(
                "run index {index}: at most {MAX_RUNS} runs in a batch"
            )));
        }
        let run = run_one(
            &spec.scene,
            spec.master,
            index,
            spec.prediction,
            spec.whole_frames,
            &mut source,
        );
        let mut text =
            serde_json::to_string(&run).map_err(|e| bad(format!("run {index}'s line: {e}")))?;
        text.push('\n');
        output
            .write_all(text.as_bytes())
            .and_then(|()| output.flush())
            .map_err(|e| bad(format!("cannot send run {index}'s line: {e}")))?;
    }
    Ok(())
}

/// A running worker process.
pub(crate) struct WorkerProcess {
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: BufReader<ChildStdout>,
}

impl WorkerProcess {
    /// Starts `exe batch-worker` and sends it `spec`. With `inline_raster` (see
    /// [`inline_raster`]), the worker's llvmpipe and parallel loops run on the worker's
    /// own thread ([`INLINE_RASTER`], [`INLINE_LOOPS`]); its malloc keeps the frames'
    /// memory ([`MALLOC_TUNABLES`]); each unless the user has set that variable.
    pub(crate) fn start(exe: &Path, spec: &str, inline_raster: bool) -> Result<Self, String> {
        let mut command = Command::new(exe);
        let settings = [
            (INLINE_RASTER, inline_raster),
            (INLINE_LOOPS, inline_raster),
            (MALLOC_TUNABLES, true),
        ];
        for ((key, value), wanted) in settings {
            if wanted && std::env::var_os(key).is_none() {
                command.env(key, value);
            }
        }
        let mut child = command
            .arg(WORKER_COMMAND)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("cannot start the worker {}: {e}", exe.display()))?;
        let (Some(mut stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            let _ = child.kill();
            let _ = child.wait();
            return Err("the worker's standard input or output is not piped".into());
        };
        if let Err(e) = stdin
            .write_all(spec.as_bytes())
            .and_then(|()| stdin.write_all(b"\n"))
        {
            let status = child.wait().map(|s| s.to_string()).unwrap_or_default();
            return Err(format!(
                "cannot send the worker its spec ({e}; it ended: {status})"
            ));
        }
        Ok(Self {
            child,
            stdin: Some(stdin),
            stdout: BufReader::new(stdout),
        })
    }

    /// Runs run `index` on the worker and returns its line, parsed and as sent.
    pub(crate) fn run(&mut self, index: u64) -> Result<(RunLine, String), String> {
        let sent = self
            .stdin
            .as_mut()
            .ok_or_else(|| "the worker's input is closed".to_owned())
            .and_then(|s| {
                writeln!(s, "{index}")
                    .and_then(|()| s.flush())
                    .map_err(|e| e.to_string())
            });
        let reply = sent.and_then(|()| read_line(&mut self.stdout, MAX_RUN_LINE, "run line"));
        let line = match reply {
            Ok(Some(line)) => line,
            Ok(None) | Err(_) => {
                // The worker ended (or broke its pipe): say how.
                self.stdin = None;
                let status = self
                    .child
                    .wait()
                    .map_or_else(|e| e.to_string(), |s| s.to_string());
                return Err(format!(
                    "the worker process ended before sending run {index}'s line ({status})"
                ));
            }
        };
        let run: RunLine = serde_json::from_str(&line)
            .map_err(|e| format!("the worker's line for run {index} is not a run line: {e}"))?;
        if run.index != index {
            return Err(format!(
                "the worker sent run {}'s line for run {index}",
                run.index
            ));
        }
        Ok((run, line))
    }

    /// Closes the worker's input and waits for it to end.
    pub(crate) fn finish(mut self) -> Result<(), String> {
        self.stdin = None;
        let status = self.child.wait().map_err(|e| e.to_string())?;
        if status.success() {
            Ok(())
        } else {
            Err(format!("the worker process ended with {status}"))
        }
    }
}

impl Drop for WorkerProcess {
    fn drop(&mut self) {
        // Not finished (an error elsewhere stopped the batch): end it, leave no zombie.
        if self.stdin.take().is_some() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_read_with_bounds() {
        let mut input = std::io::Cursor::new(b"12\n0123456789\nlast".to_vec());
        assert_eq!(
            read_line(&mut input, 4, "x").unwrap().as_deref(),
            Some("12")
        );
        let err = read_line(&mut input, 4, "run index").unwrap_err();
        assert!(err.contains("longer than 4 bytes"), "{err}");
        let mut input = std::io::Cursor::new(b"last".to_vec());
        assert_eq!(
            read_line(&mut input, 4, "x").unwrap().as_deref(),
            Some("last")
        );
        assert_eq!(read_line(&mut input, 4, "x").unwrap(), None);
    }

    #[test]
    fn a_worker_refuses_a_bad_spec_or_index_and_names_it() {
        let err = serve(std::io::Cursor::new(b"{}\n".to_vec()), Vec::new()).unwrap_err();
        assert!(err.to_string().contains("not a worker spec"), "{err}");
        let err = serve(std::io::Cursor::new(Vec::new()), Vec::new()).unwrap_err();
        assert!(err.to_string().contains("no spec line"), "{err}");
    }
}
