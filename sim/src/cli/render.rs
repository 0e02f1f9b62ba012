//! `docksim render`: the testbed at time t through the camera, or an overview.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};

use super::common::{SceneArgs, at};

/// The arguments of `docksim render`.
#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Simulated time, s.
    #[arg(long, default_value_t = 0.0)]
    pub t: f64,
    /// Output image: PNG (`.png`) or JPEG (`.jpg`, `.jpeg`, quality 95), by its extension.
    #[arg(long, default_value = "frame.png")]
    pub out: PathBuf,
    /// Which view.
    #[arg(long, value_enum, default_value = "camera")]
    pub view: ViewArg,
    /// MSAA samples per pixel (overrides the scene's `render.samples`).
    #[arg(long)]
    pub samples: Option<u32>,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ViewArg {
    /// The navigation camera (what the controller sees).
    Camera,
    /// A third-person view of the whole testbed.
    Overview,
}

/// Flies the physics to t, renders the view and writes the image.
pub fn run(args: RenderArgs) -> Result<()> {
    use sim::frames::{FrameSource, ViewKind, testbed_at};
    let (scene_path, out, t_s) = (&args.scene.scene, &args.out, args.t);
    sim::output::check_file(out).map_err(|why| at(out, why))?;
    let format = sim::output::image_format_of(out).map_err(|why| at(out, why))?;
    let mut scene = args.scene.load()?;
    sim::check::check(&scene).with_context(|| scene_path.display().to_string())?;
    if let Some(n) = args.samples {
        if !(1..=16).contains(&n) {
            bail!("--samples {n}: must be within 1..=16");
        }
        scene.render.samples = n;
    }
    let started = Instant::now();
    let tb = testbed_at(&scene, t_s).with_context(|| scene_path.display().to_string())?;
    let physics_s = started.elapsed().as_secs_f64();
    let kind = match args.view {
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
