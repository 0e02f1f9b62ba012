//! `docksim`: the command-line front door.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use controller::vision::Frame;
use controller::{Error as VisionError, Locator};
use serde_json::json;
use sim::Scene;

#[derive(Parser, Debug)]
#[command(
    name = "docksim",
    version,
    about = "Visual docking testbed simulator (Wang et al.)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Find the landing gear in a camera frame and print its keypoints and pose (JSON, O1).
    Locate {
        /// The frame (PNG or JPEG) of the scene's camera.
        image: PathBuf,
        /// The scene file holding the camera and gear geometry.
        #[arg(long)]
        scene: PathBuf,
        /// Pretty-print the JSON.
        #[arg(long)]
        pretty: bool,
    },
    /// Parse and validate a scene, and prove its geometry: the target follows its whole
    /// motion, the chaser reaches its start and every docking pose, the camera sees all
    /// four tires at the start.
    Check {
        /// The scene file.
        scene: PathBuf,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Step the chaser's top plate (the articulated Rapier platform at the scene's physics
    /// step and gains) and measure overshoot and settling, against the paper's 9.6 % and
    /// 0.014 s for a 1 mm move (II-B). Writes a plot.
    StepResponse {
        /// The scene file (its `chaser.platform` and `physics` sections).
        scene: PathBuf,
        /// The axis of the step, in the platform's base frame (z: toward the top plate).
        #[arg(long, value_enum, default_value = "z")]
        axis: AxisArg,
        /// The step, mm.
        #[arg(long, default_value_t = 1.0)]
        step_mm: f64,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
        /// Where to write the plot (PNG).
        #[arg(long, default_value = "step-response.png")]
        out: PathBuf,
    },
    /// Render the scene's testbed at time t (the target flown along its motion by the
    /// physics, the chaser at its start) through the navigation camera, or a third-person
    /// overview, to a PNG or JPEG.
    Render {
        /// The scene file.
        scene: PathBuf,
        /// Simulated time, s.
        #[arg(long, default_value_t = 0.0)]
        t: f64,
        /// Output image: PNG (`.png`) or JPEG (`.jpg`, `.jpeg`, quality 95), by its extension.
        #[arg(long, default_value = "frame.png")]
        out: PathBuf,
        /// Which view.
        #[arg(long, value_enum, default_value = "camera")]
        view: ViewArg,
        /// MSAA samples per pixel (overrides the scene's `render.samples`).
        #[arg(long)]
        samples: Option<u32>,
    },
    /// Write a synthetic camera dataset: frames of the testbed at random target poses
    /// within the scene's motion ranges, labelled in BOP's scenewise layout (cam_K,
    /// cam_R_m2c, cam_t_m2c, boxes, visible fractions) and COCO keypoints (A, B, C and the
    /// four tire centres with visibility).
    Dataset {
        /// The scene file.
        scene: PathBuf,
        /// Number of frames.
        #[arg(long)]
        frames: u32,
        /// Master seed (the same seed gives identical files).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Randomize the light per frame.
        #[arg(long)]
        randomize_lighting: bool,
        /// Add a random pixel noise σ (0..4 grey levels) per frame.
        #[arg(long)]
        randomize_noise: bool,
        /// Fraction of frames with the chaser raised (level), hiding part of the tires.
        #[arg(long, default_value_t = 0.0)]
        occluded_fraction: f64,
        /// Randomize materials: tire rubber, metal, paint and belly albedos and tints.
        #[arg(long)]
        randomize_materials: bool,
        /// A random textured backdrop (checker, stripes, noise) behind the gear.
        #[arg(long)]
        randomize_backdrop: bool,
        /// Up to N distractor objects per frame (boxes, cylinders; occluders in the labels).
        #[arg(long, default_value_t = 0, value_name = "N")]
        distractors: u32,
        /// All of the randomization at once: lighting (direction, strength, colour),
        /// noise, materials, backdrop and up to 6 distractors (unless --distractors says).
        #[arg(long)]
        domain_randomization: bool,
        /// BOP split folder of the frames (DIR/SPLIT/000000/).
        #[arg(long, default_value = sim::dataset::DEFAULT_SPLIT)]
        split: String,
        /// Pinhole frames: the scene's lens distortion left out of the frames and the
        /// labels alike (cam_K as it is, cam_dist zeros), as an undistorted camera image.
        #[arg(long)]
        undistorted: bool,
    },
    /// Fly one closed-loop docking episode: frames rendered every T_s, the controller's
    /// vision, prediction, plan and speed control commanding the chaser, the contacts
    /// scoring it. Writes DIR/episode.json, trajectory.csv, frames.csv and the paper's
    /// plots; prints a one-line summary. Exits 0 whatever the outcome.
    Run {
        /// The scene file.
        scene: PathBuf,
        /// Prediction on (the scene's predictor) or off (chase the last measurement).
        #[arg(long, value_enum)]
        prediction: Option<OnOff>,
        /// The Z predictor instead of the scene's (`linear` is the paper's eq. 5-8).
        #[arg(long, value_enum)]
        predictor: Option<PredictorArg>,
        /// Seed of the target's perturbation and the pixel noise.
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder.
        #[arg(long, default_value = "episode")]
        out: PathBuf,
    },
    /// Monte Carlo: N episodes with parameters drawn from the scene's `randomize`
    /// section, in parallel; appends DIR/runs.jsonl as runs finish, writes
    /// DIR/summary.json; resumes into the same DIR. Shards for clusters.
    Batch {
        /// The scene file.
        scene: PathBuf,
        /// Runs in the whole batch.
        #[arg(long)]
        runs: u64,
        /// Master seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Parallel jobs.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// This shard (else from SLURM_ARRAY_TASK_ID: the id itself with --shard-count,
        /// else (ID - SLURM_ARRAY_TASK_MIN) / SLURM_ARRAY_TASK_STEP; or
        /// JOB_COMPLETION_INDEX).
        #[arg(long)]
        shard_index: Option<u64>,
        /// Shard count (else SLURM_ARRAY_TASK_COUNT). Give it when resubmitting array
        /// tasks (sbatch --array=7 ... --shard-count 50): the task id is then the shard.
        #[arg(long)]
        shard_count: Option<u64>,
        /// Prediction on or off (default: the scene's).
        #[arg(long, value_enum)]
        prediction: Option<OnOff>,
        /// The Z predictor instead of the scene's (`linear` is the paper's eq. 5-8).
        #[arg(long, value_enum)]
        predictor: Option<PredictorArg>,
        /// Apply the camera effects to every pixel of every frame, not only to the
        /// region the controller will read: slower, and the same summary (a check).
        #[arg(long)]
        whole_frames: bool,
    },
    /// Merge shard folders of one batch into one folder with one summary.
    Merge {
        /// The shard folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder: new, empty, or the output of an earlier merge of the same batch
        /// (never one of the inputs).
        #[arg(long)]
        out: PathBuf,
        /// Write the merge even when the folders hold fewer than the batch's planned runs.
        #[arg(long)]
        partial: bool,
    },
    /// Paired runs with prediction on and off on the same seeds: table, paired
    /// difference with its interval, McNemar's test, a Fig. 16-style plot.
    Compare {
        /// The scene file.
        scene: PathBuf,
        /// Pairs.
        #[arg(long, default_value_t = 20)]
        runs: u64,
        /// Master seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Parallel jobs.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
}

/// The Z predictor (overrides the scene's `controller.predictor`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum PredictorArg {
    /// None: chase the last measurement (the paper's track 1).
    Off,
    /// The paper's eq. 5-8.
    Linear,
    /// Constant-acceleration Kalman filter.
    Kalman,
    /// Sliding-window sinusoid fit.
    Sinusoid,
}

/// `s` with its predictor replaced by `p`, if given.
fn with_predictor(mut s: Scene, p: Option<PredictorArg>) -> Scene {
    use sim::scene::Predictor as P;
    if let (Some(p), Some(c)) = (p, s.controller.as_mut()) {
        c.predictor = match p {
            PredictorArg::Off => P::Off,
            PredictorArg::Linear => P::Linear,
            PredictorArg::Kalman => P::Kalman,
            PredictorArg::Sinusoid => P::Sinusoid,
        };
    }
    s
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum OnOff {
    On,
    Off,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum ViewArg {
    /// The navigation camera (what the controller sees).
    Camera,
    /// A third-person view of the whole testbed.
    Overview,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum AxisArg {
    X,
    Y,
    Z,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("docksim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Locate {
            image,
            scene,
            pretty,
        } => locate(&image, &scene, pretty),
        Command::Check { scene, json } => check(&scene, json),
        Command::StepResponse {
            scene,
            axis,
            step_mm,
            json,
            out,
        } => step_response(&scene, axis, step_mm, json, &out),
        Command::Render {
            scene,
            t,
            out,
            view,
            samples,
        } => render(&scene, t, &out, view, samples),
        Command::Batch {
            scene,
            runs,
            seed,
            jobs,
            out,
            shard_index,
            shard_count,
            prediction,
            predictor,
            whole_frames,
        } => {
            let s = with_predictor(Scene::load(&scene)?, predictor);
            let opts = sim::batch::BatchOptions {
                runs,
                seed,
                jobs,
                out: out.clone(),
                shard: sim::batch::shard_from(shard_index, shard_count)?,
                prediction: prediction.map(|p| p == OnOff::On),
                progress: terminal_progress(),
                whole_frames,
            };
            let started = Instant::now();
            let (summary, ran) = sim::batch::run_batch_counted(&s, &opts)?;
            let wall = started.elapsed().as_secs_f64();
            let n = summary.runs;
            println!(
                "{} runs: success {:.3} (Wilson 95 % {:.3}-{:.3}), outcomes {}; {ran} run now in {:.1} s wall, {:.1} runs/min at --jobs {jobs}",
                n,
                summary.success_rate,
                summary.success_wilson_95[0],
                summary.success_wilson_95[1],
                serde_json::to_string(&summary.outcomes).unwrap_or_default(),
                wall,
                60.0 * ran as f64 / wall.max(1e-9)
            );
            Ok(())
        }
        Command::Merge { dirs, out, partial } => {
            let summary = sim::batch::merge_with(&dirs, &out, partial)?;
            let (n, planned) = (summary.runs, summary.runs_planned);
            if n < planned {
                eprintln!(
                    "docksim: warning: partial merge: {n} of the {planned} planned runs (--partial)"
                );
            }
            println!(
                "merged {n} of {planned} planned runs into {}: success {:.3}",
                out.display(),
                summary.success_rate
            );
            Ok(())
        }
        Command::Compare {
            scene,
            runs,
            seed,
            jobs,
            out,
        } => {
            let s = Scene::load(&scene)?;
            let opts = sim::batch::BatchOptions {
                runs,
                seed,
                jobs,
                out: out.clone(),
                shard: (0, 1),
                prediction: None,
                progress: terminal_progress(),
                whole_frames: false,
            };
            let r = sim::batch::compare(&s, &opts)?;
            println!(
                "{} pairs: success on {:.3}, off {:.3}; paired difference {:+.3} (95 % {:+.3} to {:+.3}); McNemar p = {:.3}; wrote {}",
                r.pairs,
                r.prediction_on.success_rate,
                r.prediction_off.success_rate,
                r.success_difference,
                r.success_difference_95[0],
                r.success_difference_95[1],
                r.mcnemar_exact_p,
                out.display()
            );
            Ok(())
        }
        Command::Run {
            scene,
            prediction,
            predictor,
            seed,
            out,
        } => {
            let s = with_predictor(Scene::load(&scene)?, predictor);
            // The output folder first: an unwritable one fails before the episode runs.
            sim::output::check_dir(&out)
                .map_err(|why| anyhow::anyhow!("{}: {why}", out.display()))?;
            std::fs::create_dir_all(&out)
                .with_context(|| format!("{}: cannot create the output folder", out.display()))?;
            let opts = sim::episode::EpisodeOptions {
                prediction: prediction.map(|p| p == OnOff::On),
                seed,
                keep_frames: true,
                ..Default::default()
            };
            let rec = sim::episode::run_episode(&s, &opts)
                .with_context(|| scene.display().to_string())?;
            let chaser = s.chaser.as_ref().context("the scene has no chaser")?;
            sim::report::write_episode(&out, &rec, &s.gear, chaser.mechanism.h_t_mm)?;
            println!("{}", sim::report::summary_line(&rec));
            eprintln!(
                "docksim: wrote {} (simulated {:.2} s in {:.2} s of wall time)",
                out.display(),
                rec.end_s,
                rec.wall_s
            );
            Ok(())
        }
        Command::Dataset {
            scene,
            frames,
            seed,
            out,
            randomize_lighting,
            randomize_noise,
            occluded_fraction,
            split,
            undistorted,
            randomize_materials,
            randomize_backdrop,
            distractors,
            domain_randomization,
        } => {
            let mut s = Scene::load(&scene)?;
            if undistorted {
                // The renderer draws a pinhole image and the lens is applied after it:
                // without the lens the frames are the ideal undistorted image, and every
                // label follows the same pinhole camera (the scene's hash changes with it,
                // so such a dataset never resumes into a distorted one).
                s.camera.distortion = controller::camera::Distortion::default();
            }
            let opts = sim::dataset::DatasetOptions {
                frames,
                seed,
                out: out.clone(),
                randomize_lighting: randomize_lighting || domain_randomization,
                randomize_noise: randomize_noise || domain_randomization,
                occluded_fraction,
                progress: terminal_progress(),
                split,
                domain: sim::dataset::DomainRandomization {
                    materials: randomize_materials || domain_randomization,
                    backdrop: randomize_backdrop || domain_randomization,
                    distractors: if domain_randomization && distractors == 0 {
                        6
                    } else {
                        distractors
                    },
                },
            };
            let summary = sim::dataset::generate(&s, &opts)
                .with_context(|| format!("dataset of {}", scene.display()))?;
            if summary.resumed > 0 {
                eprintln!(
                    "docksim: resumed {}: {} of its {} frames were already complete",
                    out.display(),
                    summary.resumed,
                    summary.frames
                );
            }
            eprintln!(
                "docksim: wrote {} frames to {} ({} made now) in {:.2} s: {:.1} frames/s (PNG writes included), median {:.1} ms to place and render a frame on {}",
                summary.frames,
                out.display(),
                summary.frames - summary.resumed,
                summary.wall_s,
                summary.frames_per_s,
                summary.median_frame_ms,
                summary.adapter
            );
            let made = f64::from((summary.frames - summary.resumed).max(1));
            let st = &summary.stages;
            eprintln!(
                "docksim: per frame: render {:.1} ms (render thread); label {:.1} ms, PNG encode {:.1} ms (two workers); write {:.1} ms (two I/O threads)",
                st.render_s * 1e3 / made,
                st.label_s * 1e3 / made,
                st.encode_s * 1e3 / made,
                st.write_s * 1e3 / made,
            );
            Ok(())
        }
    }
}

fn render(
    scene_path: &Path,
    t_s: f64,
    out: &Path,
    view: ViewArg,
    samples: Option<u32>,
) -> Result<()> {
    use sim::frames::{FrameSource, ViewKind, testbed_at};
    sim::output::check_file(out).map_err(|why| anyhow::anyhow!("{}: {why}", out.display()))?;
    let format = sim::output::image_format_of(out)
        .map_err(|why| anyhow::anyhow!("{}: {why}", out.display()))?;
    let mut scene = Scene::load(scene_path)?;
    sim::check::check(&scene).with_context(|| scene_path.display().to_string())?;
    if let Some(n) = samples {
        if !(1..=16).contains(&n) {
            bail!("--samples {n}: must be within 1..=16");
        }
        scene.render.samples = n;
    }
    let started = Instant::now();
    let tb = testbed_at(&scene, t_s).with_context(|| scene_path.display().to_string())?;
    let physics_s = started.elapsed().as_secs_f64();
    let kind = match view {
        ViewArg::Camera => ViewKind::Camera,
        ViewArg::Overview => ViewKind::Overview,
    };
    let mut source = FrameSource::new(&scene, kind)?;
    let seed = scene.episode.map_or(0, |e| e.seed);
    let t0 = Instant::now();
    let img = source.frame(&tb, seed)?;
    let render_s = t0.elapsed().as_secs_f64();
    sim::dataset::write_image_atomic(out, &img, format)?;
    let info = source.renderer().adapter_info();
    eprintln!(
        "docksim: wrote {} ({}×{}, t = {t_s} s; physics {:.2} s, render {:.1} ms on {} ({:?}), {} samples)",
        out.display(),
        img.width(),
        img.height(),
        physics_s,
        render_s * 1e3,
        info.name,
        info.backend,
        source.renderer().samples()
    );
    Ok(())
}

/// The paper's figures (II-B) and the tolerance the issue accepts (±20 %).
const PAPER_OVERSHOOT_PCT: f64 = 9.6;
const PAPER_SETTLING_S: f64 = 0.014;

fn step_response(
    scene_path: &Path,
    axis: AxisArg,
    step_mm: f64,
    json: bool,
    out: &Path,
) -> Result<()> {
    use sim::world::rig::{Axis, RigConfig, step_response_with};
    sim::output::check_file(out).map_err(|why| anyhow::anyhow!("{}: {why}", out.display()))?;
    let scene = Scene::load(scene_path)?;
    let chaser = scene.chaser.as_ref().with_context(|| {
        format!(
            "{}: the scene has no `chaser` section",
            scene_path.display()
        )
    })?;
    let physics = scene.physics.as_ref().with_context(|| {
        format!(
            "{}: the scene has no `physics` section",
            scene_path.display()
        )
    })?;
    let gains = physics
        .gains()
        .map_err(|e| anyhow::anyhow!("{}: {e}", scene_path.display()))?;
    if !(step_mm.is_finite() && step_mm != 0.0 && step_mm.abs() <= 50.0) {
        bail!("--step-mm {step_mm}: must be non-zero and within ±50 mm");
    }
    let axis = match axis {
        AxisArg::X => Axis::X,
        AxisArg::Y => Axis::Y,
        AxisArg::Z => Axis::Z,
    };
    let config = RigConfig {
        gains,
        ..RigConfig::default()
    };
    let t0 = Instant::now();
    let r = step_response_with(&chaser.platform, &config, physics.timing(), axis, step_mm)
        .map_err(|e| anyhow::anyhow!("{}: step response: {e}", scene_path.display()))?;
    let wall_s = t0.elapsed().as_secs_f64();
    let within = |v: f64, want: f64| (v - want).abs() <= 0.2 * want;
    let overshoot_ok = within(r.overshoot_pct, PAPER_OVERSHOOT_PCT);
    let settling_ok = within(r.settling_s, PAPER_SETTLING_S);
    // The plot: displacement, the commanded step and the 2 % band.
    let t_end = r.samples.last().map_or(0.0, |s| s.0);
    let step_line = [(0.0, step_mm), (t_end, step_mm)];
    let hi = [(0.0, r.final_mm * 1.02), (t_end, r.final_mm * 1.02)];
    let lo = [(0.0, r.final_mm * 0.98), (t_end, r.final_mm * 0.98)];
    let title = format!(
        "{step_mm} mm step along {axis:?}: overshoot {:.1} %, settling {:.1} ms (paper 9.6 %, 14 ms)",
        r.overshoot_pct,
        r.settling_s * 1e3
    );
    sim::plot::line_plot(
        out,
        &title,
        "time after the step (s)",
        "top plate displacement (mm)",
        &[
            sim::plot::Series {
                label: "top plate",
                points: &r.samples,
                dashed: false,
            },
            sim::plot::Series {
                label: "command",
                points: &step_line,
                dashed: true,
            },
            sim::plot::Series {
                label: "final +2 %",
                points: &hi,
                dashed: true,
            },
            sim::plot::Series {
                label: "final -2 %",
                points: &lo,
                dashed: true,
            },
        ],
    )?;
    let v = json!({
        "scene": scene_path.display().to_string(),
        "axis": format!("{axis:?}").to_lowercase(),
        "step_mm": step_mm,
        "overshoot_pct": r.overshoot_pct,
        "settling_s": r.settling_s,
        "rise_s": r.rise_s,
        "final_mm": r.final_mm,
        "paper": { "overshoot_pct": PAPER_OVERSHOOT_PCT, "settling_s": PAPER_SETTLING_S, "tolerance": "±20 %" },
        "within_tolerance": { "overshoot": overshoot_ok, "settling": settling_ok },
        "physics": { "dt_s": physics.dt_s, "substeps": physics.substeps, "pgs_iterations": physics.pgs_iterations,
                     "stiffness_n_per_m": gains.stiffness_n_per_m, "damping_n_s_per_m": gains.damping_n_s_per_m },
        "plot": out.display().to_string(),
        "wall_s": wall_s,
    });
    if json {
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        let mark = |ok: bool| {
            if ok {
                "within ±20 % of the paper"
            } else {
                "OUTSIDE ±20 % of the paper"
            }
        };
        println!(
            "{}: {step_mm} mm step along {:?}",
            scene_path.display(),
            axis
        );
        println!(
            "  overshoot_pct {:.2} ({})",
            r.overshoot_pct,
            mark(overshoot_ok)
        );
        println!(
            "  settling_s    {:.4} ({})",
            r.settling_s,
            mark(settling_ok)
        );
        println!(
            "  rise_s {:.4}, final {:.4} mm; plot {}; {wall_s:.2} s wall",
            r.rise_s,
            r.final_mm,
            out.display()
        );
    }
    Ok(())
}

fn check(scene_path: &Path, json: bool) -> Result<()> {
    let scene = Scene::load(scene_path)?;
    let s = sim::check::check(&scene)
        .with_context(|| format!("{}: check failed", scene_path.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    println!(
        "{}: ok ({})",
        scene_path.display(),
        sim::scene::printable(&s.name)
    );
    println!(
        "  gear: circumradius {:.1} mm, R_T1 {:.1} mm",
        s.gear_circumradius_mm, s.gear_rear_offset_mm
    );
    println!(
        "  target legs {:.1}-{:.1} mm, fastest {:.1} mm/s over {} samples of the motion",
        s.target_leg_range_mm[0],
        s.target_leg_range_mm[1],
        s.target_max_leg_speed_mm_s,
        s.profile_samples
    );
    println!(
        "  chaser legs {:.1}-{:.1} mm over the start and every docking pose; start gap h_CT {:.1} mm",
        s.chaser_leg_range_mm[0], s.chaser_leg_range_mm[1], s.start_gap_mm
    );
    let t = s.tires_px;
    println!(
        "  tires at the start (px): FR ({:.0}, {:.0}), FL ({:.0}, {:.0}), B ({:.0}, {:.0}), C ({:.0}, {:.0})",
        t[0][0], t[0][1], t[1][0], t[1][1], t[2][0], t[2][1], t[3][0], t[3][1]
    );
    Ok(())
}

fn locate(image_path: &Path, scene_path: &Path, pretty: bool) -> Result<()> {
    let scene = Scene::load(scene_path)?;
    let t0 = Instant::now();
    // Bounded: a regular file of at most 64 MiB, its header's size checked against the
    // camera before it is decoded (see `sim::input`).
    let img = sim::input::read_frame(image_path, scene.camera.width_px, scene.camera.height_px)
        .map_err(|why| anyhow::anyhow!("{}: {why}", image_path.display()))?;
    let decode_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut locator = Locator::new(scene.camera, scene.gear, scene.vision, scene.pose)
        .with_context(|| format!("{}: invalid scene", scene_path.display()))?;
    let t1 = Instant::now();
    let location = match locator.locate(&Frame::from_rgba(&img), None) {
        Ok(l) => l,
        Err(e @ VisionError::BadFrame(_)) => {
            bail!(
                "{}: {e} (scene {})",
                image_path.display(),
                scene_path.display()
            )
        }
        Err(e) if e.is_no_target() => {
            bail!(
                "{}: the landing gear was not found: {e}",
                image_path.display()
            )
        }
        Err(e) => bail!("{}: no pose: {e}", image_path.display()),
    };
    let locate_ms = t1.elapsed().as_secs_f64() * 1e3;
    let p = location.pose();
    let [a, b, c] = location.keypoints_px;
    let sol = location.solution.as_ref();
    let out = json!({
        "image": image_path.display().to_string(),
        "scene": scene_path.display().to_string(),
        "frame": "O1 (navigation: X1 forward, Y1 right, Z1 down; origin at the camera)",
        "keypoints_px": { "A": [a.x, a.y], "B": [b.x, b.y], "C": [c.x, c.y] },
        "pose": {
            "x_mm": p.position_mm.x, "y_mm": p.position_mm.y, "z_mm": p.position_mm.z,
            "roll_deg": p.roll_deg, "pitch_deg": p.pitch_deg, "yaw_deg": p.yaw_deg,
        },
        "method": location.method,
        "confidence": location.fit.as_ref().map(|f| json!({
            "rms_px": f.rms_px,
            "explained_fraction": f.inlier_fraction(),
            "outline_samples": f.samples,
            "outline_samples_per_tire": f.tire_samples,
            "explained_per_tire": f.tire_inliers,
            "std": {
                "x_mm": f.std.position_mm[0], "y_mm": f.std.position_mm[1], "z_mm": f.std.position_mm[2],
                "roll_deg": f.std.roll_deg, "pitch_deg": f.std.pitch_deg, "yaw_deg": f.std.yaw_deg,
            },
        })),
        "solver": sol.map(|s| s.solver),
        "selection": sol.map(|sol| json!({
            "rule": sol.rule,
            "selected": sol.selected,
            "candidates": sol.candidates.iter().map(|c| json!({
                "x_mm": c.pose.position_mm.x, "y_mm": c.pose.position_mm.y, "z_mm": c.pose.position_mm.z,
                "roll_deg": c.pose.roll_deg, "pitch_deg": c.pose.pitch_deg, "yaw_deg": c.pose.yaw_deg,
                "positive_branch": c.positive_branch,
            })).collect::<Vec<_>>(),
        })),
        "raw_keypoints_px": location.detection.as_ref().map(|d| d.keypoints_px.map(|k| [k.x, k.y])),
        "refine_passes": location.refine_passes,
        "tires": location.detection.as_ref().map(|d| d.tires.iter().map(|t| json!({
            "centroid_px": [t.centroid_px.x, t.centroid_px.y],
            "area_px": t.area_px, "size_px": [t.size_px.x, t.size_px.y], "bbox_px": t.bbox_px,
        })).collect::<Vec<_>>()),
        "threshold": location.detection.as_ref().map(|d| d.threshold),
        "timing_ms": { "decode": decode_ms, "locate": locate_ms },
    });
    let text = if pretty {
        serde_json::to_string_pretty(&out)?
    } else {
        serde_json::to_string(&out)?
    };
    println!("{text}");
    Ok(())
}

/// A progress bar on stderr when it is a terminal (indicatif), else none.
fn terminal_progress() -> sim::output::ProgressSink {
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
