//! What several subcommands share: argument groups (flattened into the commands' own
//! arguments with `#[command(flatten)]`), value enums and the progress bar.

use std::path::PathBuf;

use anyhow::Result;
use sim::Scene;

/// The scene file, positional: the first argument of every command that reads a scene.
#[derive(clap::Args, Debug, Clone)]
pub struct SceneArgs {
    /// The scene file.
    pub scene: PathBuf,
}

impl SceneArgs {
    /// The scene, loaded and validated ([`Scene::load`]).
    pub fn load(&self) -> Result<Scene> {
        Ok(Scene::load(&self.scene)?)
    }
}

/// The Monte Carlo options that `batch` and `compare` share: master seed, parallel jobs
/// and output folder.
#[derive(clap::Args, Debug, Clone)]
pub struct MonteCarloArgs {
    /// Master seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Parallel jobs.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// How the jobs run: worker processes of this binary (each with its own llvmpipe
    /// rasterizer: faster) or threads of one process. The runs are the same either way.
    #[arg(long, value_enum, default_value_t = JobsAs::Processes)]
    pub jobs_as: JobsAs,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

/// `--jobs-as`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobsAs {
    /// Worker processes (`docksim batch-worker`), one a job.
    Processes,
    /// Threads of this process.
    Threads,
}

impl JobsAs {
    /// Where the jobs run: worker processes of this executable (when it can be found), or
    /// threads of this process.
    pub fn workers(self) -> sim::batch::Workers {
        match std::env::current_exe() {
            Ok(exe) if self == JobsAs::Processes => sim::batch::Workers::Processes(exe),
            _ => sim::batch::Workers::Threads,
        }
    }
}

impl MonteCarloArgs {
    /// Where the batch's jobs run.
    pub fn workers(&self) -> sim::batch::Workers {
        self.jobs_as.workers()
    }
}

/// `--predictor`, which `run` and `batch` share.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct PredictorArgs {
    /// The Z predictor instead of the scene's (`linear` is the paper's eq. 5-8).
    #[arg(long, value_enum)]
    pub predictor: Option<PredictorArg>,
}

impl PredictorArgs {
    /// `s` with its predictor replaced by `--predictor`, if given.
    pub fn apply(self, mut s: Scene) -> Scene {
        use sim::scene::Predictor as P;
        if let (Some(p), Some(c)) = (self.predictor, s.controller.as_mut()) {
            c.predictor = match p {
                PredictorArg::Off => P::Off,
                PredictorArg::Linear => P::Linear,
                PredictorArg::Kalman => P::Kalman,
                PredictorArg::Sinusoid => P::Sinusoid,
            };
        }
        s
    }
}

/// The Z predictor (overrides the scene's `controller.predictor`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum PredictorArg {
    /// None: chase the last measurement (the paper's track 1).
    Off,
    /// The paper's eq. 5-8.
    Linear,
    /// Constant-acceleration Kalman filter.
    Kalman,
    /// Sliding-window sinusoid fit.
    Sinusoid,
}

/// `--prediction on|off`.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnOff {
    On,
    Off,
}

impl OnOff {
    /// `Some(true)` for on, `Some(false)` for off, `None` when not given (the scene's).
    pub fn flag(v: Option<Self>) -> Option<bool> {
        v.map(|p| p == Self::On)
    }
}

/// `e` with the path it concerns in front (`PATH: e`).
pub fn at(path: &std::path::Path, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{}: {e}", path.display())
}

/// A progress bar on stderr when it is a terminal (indicatif), else none.
pub fn terminal_progress() -> sim::output::ProgressSink {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        sim::output::ProgressSink::new(std::sync::Arc::new(Bar::default()))
    } else {
        sim::output::ProgressSink::default()
    }
}

/// [`sim::output::Progress`] drawn by indicatif.
#[derive(Debug, Default)]
struct Bar(std::sync::OnceLock<indicatif::ProgressBar>);

impl sim::output::Progress for Bar {
    fn start(&self, unit: &str, total: u64) {
        let b = indicatif::ProgressBar::new(total);
        if let Ok(st) = indicatif::ProgressStyle::with_template(&format!(
            "{{spinner}} {unit} {{pos}}/{{len}} [{{bar:30}}] {{per_sec}} eta {{eta}} {{msg}}"
        )) {
            b.set_style(st.progress_chars("=> "));
        }
        let _ = self.0.set(b);
    }

    fn advance(&self, n: u64, message: &str) {
        if let Some(b) = self.0.get() {
            if !message.is_empty() {
                b.set_message(message.to_owned());
            }
            b.inc(n);
        }
    }

    fn finish(&self) {
        if let Some(b) = self.0.get() {
            b.finish_and_clear();
        }
    }
}
