//! `docksim locate SCENE FRAME`: the landing gear's keypoints and pose in one camera
//! frame, as JSON. The scene comes first, as in every other command; the old form
//! `locate FRAME --scene SCENE` still works (a hidden, deprecated option).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use controller::vision::Frame;
use controller::{Error as VisionError, Locator};
use serde_json::json;
use sim::Scene;

/// The arguments of `docksim locate`.
#[derive(clap::Args, Debug)]
pub struct LocateArgs {
    /// The scene file holding the camera and gear geometry.
    // With the deprecated `--scene`, the one positional argument is the frame.
    #[arg(value_name = "SCENE")]
    pub scene: PathBuf,
    /// The frame (PNG or JPEG) of the scene's camera.
    #[arg(value_name = "FRAME", required = true, conflicts_with = "scene_option")]
    pub image: Option<PathBuf>,
    /// Deprecated: the scene file as an option (`locate FRAME --scene SCENE`); give it
    /// first instead (`locate SCENE FRAME`).
    #[arg(long = "scene", id = "scene_option", value_name = "SCENE", hide = true)]
    pub scene_option: Option<PathBuf>,
    /// Pretty-print the JSON.
    #[arg(long)]
    pub pretty: bool,
}

impl LocateArgs {
    /// The scene and the frame, from `SCENE FRAME` or from the deprecated
    /// `FRAME --scene SCENE`.
    pub fn paths(&self) -> Result<(PathBuf, PathBuf)> {
        match (&self.scene_option, &self.image) {
            (None, Some(image)) => Ok((self.scene.clone(), image.clone())),
            // `locate FRAME --scene SCENE`: the one positional argument is the frame.
            (Some(scene), None) => Ok((scene.clone(), self.scene.clone())),
            // clap refuses both of these itself (`FRAME` conflicts with `--scene` and is
            // required without it); said again here so that `paths` never guesses.
            (Some(_), Some(_)) => bail!(
                "locate: the scene is given twice, positionally and with the deprecated --scene: use `docksim locate SCENE FRAME`"
            ),
            (None, None) => bail!("locate: no frame: use `docksim locate SCENE FRAME`"),
        }
    }
}

/// Locates the gear in the frame and prints the JSON.
pub fn run(args: LocateArgs) -> Result<()> {
    let (scene_path, image_path) = args.paths()?;
    if args.scene_option.is_some() {
        eprintln!(
            "docksim: warning: `locate FRAME --scene SCENE` is deprecated: use `docksim locate SCENE FRAME`"
        );
    }
    locate(&scene_path, &image_path, args.pretty)
}

fn locate(scene_path: &Path, image_path: &Path, pretty: bool) -> Result<()> {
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
