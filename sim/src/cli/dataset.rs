//! `docksim dataset`: a labelled synthetic camera dataset (BOP + COCO).

use std::path::PathBuf;

use anyhow::{Context, Result};

use super::common::{JobsAs, SceneArgs, terminal_progress};

/// The arguments of `docksim dataset`.
#[derive(clap::Args, Debug)]
pub struct DatasetArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Number of frames.
    #[arg(long)]
    pub frames: u32,
    /// Master seed (the same seed gives identical files).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Randomize the light per frame.
    #[arg(long)]
    pub randomize_lighting: bool,
    /// Add a random pixel noise σ (0..4 grey levels) per frame.
    #[arg(long)]
    pub randomize_noise: bool,
    /// Fraction of frames with the chaser raised (level), hiding part of the tires.
    #[arg(long, default_value_t = 0.0)]
    pub occluded_fraction: f64,
    /// Randomize materials: tire rubber, metal, paint and belly albedos and tints.
    #[arg(long)]
    pub randomize_materials: bool,
    /// A random textured backdrop (checker, stripes, noise) behind the gear.
    #[arg(long)]
    pub randomize_backdrop: bool,
    /// Up to N distractor objects per frame (boxes, cylinders; occluders in the labels).
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub distractors: u32,
    /// All of the randomization at once: lighting (direction, strength, colour),
    /// noise, materials, backdrop and up to 6 distractors (unless --distractors says).
    #[arg(long)]
    pub domain_randomization: bool,
    /// BOP split folder of the frames (DIR/SPLIT/000000/).
    #[arg(long, default_value = sim::dataset::DEFAULT_SPLIT)]
    pub split: String,
    /// Pinhole frames: the scene's lens distortion left out of the frames and the
    /// labels alike (cam_K as it is, cam_dist zeros), as an undistorted camera image.
    #[arg(long)]
    pub undistorted: bool,
    /// Where the frames are made: worker processes of this binary, one a core (each
    /// with its own llvmpipe rasterizer: faster), or threads of this process. The files
    /// are the same either way.
    #[arg(long, value_enum, default_value_t = JobsAs::Processes)]
    pub jobs_as: JobsAs,
}

/// Writes (or resumes) the dataset and reports its speed on stderr.
pub fn run(args: DatasetArgs) -> Result<()> {
    let mut s = args.scene.load()?;
    if args.undistorted {
        // The renderer draws a pinhole image and the lens is applied after it:
        // without the lens the frames are the ideal undistorted image, and every
        // label follows the same pinhole camera (the scene's hash changes with it,
        // so such a dataset never resumes into a distorted one).
        s.camera.distortion = controller::camera::Distortion::default();
    }
    let all = args.domain_randomization;
    let out = &args.out;
    let opts = sim::dataset::DatasetOptions {
        frames: args.frames,
        seed: args.seed,
        out: out.clone(),
        randomize_lighting: args.randomize_lighting || all,
        randomize_noise: args.randomize_noise || all,
        occluded_fraction: args.occluded_fraction,
        progress: terminal_progress(),
        split: args.split,
        domain: sim::dataset::DomainRandomization {
            materials: args.randomize_materials || all,
            backdrop: args.randomize_backdrop || all,
            distractors: if all && args.distractors == 0 {
                6
            } else {
                args.distractors
            },
        },
        workers: args.jobs_as.workers(),
    };
    let summary = sim::dataset::generate(&s, &opts)
        .with_context(|| format!("dataset of {}", args.scene.scene.display()))?;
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
        "docksim: per frame: render {:.1} ms ({}); label {:.1} ms, PNG encode {:.1} ms (two workers{}); write {:.1} ms (two I/O threads{})",
        st.render_s * 1e3 / made,
        if summary.processes > 0 {
            format!(
                "one render thread in each of {} processes",
                summary.processes
            )
        } else {
            "two render threads".to_owned()
        },
        st.label_s * 1e3 / made,
        st.encode_s * 1e3 / made,
        if summary.processes > 0 { " each" } else { "" },
        st.write_s * 1e3 / made,
        if summary.processes > 0 { " each" } else { "" },
    );
    Ok(())
}
