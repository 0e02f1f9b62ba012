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
    }
}

fn check(scene_path: &Path, json: bool) -> Result<()> {
    let scene = Scene::load(scene_path)?;
    let s = sim::check::check(&scene)
        .with_context(|| format!("{}: check failed", scene_path.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    println!("{}: ok ({})", scene_path.display(), s.name);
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
    let bytes = std::fs::read(image_path)
        .with_context(|| format!("{}: cannot read the image", image_path.display()))?;
    if bytes.is_empty() {
        bail!("{}: the file is empty, not an image", image_path.display());
    }
    let img = image::load_from_memory(&bytes)
        .with_context(|| format!("{}: not a PNG or JPEG image", image_path.display()))?
        .into_rgba8();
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
    let sol = &location.solution;
    let out = json!({
        "image": image_path.display().to_string(),
        "scene": scene_path.display().to_string(),
        "frame": "O1 (navigation: X1 forward, Y1 right, Z1 down; origin at the camera)",
        "keypoints_px": { "A": [a.x, a.y], "B": [b.x, b.y], "C": [c.x, c.y] },
        "pose": {
            "x_mm": p.position_mm.x, "y_mm": p.position_mm.y, "z_mm": p.position_mm.z,
            "roll_deg": p.roll_deg, "pitch_deg": p.pitch_deg, "yaw_deg": p.yaw_deg,
        },
        "solver": sol.solver,
        "selection": {
            "rule": sol.rule,
            "selected": sol.selected,
            "candidates": sol.candidates.iter().map(|c| json!({
                "x_mm": c.pose.position_mm.x, "y_mm": c.pose.position_mm.y, "z_mm": c.pose.position_mm.z,
                "roll_deg": c.pose.roll_deg, "pitch_deg": c.pose.pitch_deg, "yaw_deg": c.pose.yaw_deg,
                "positive_branch": c.positive_branch,
            })).collect::<Vec<_>>(),
        },
        "raw_keypoints_px": location.detection.keypoints_px.map(|k| [k.x, k.y]),
        "refine_passes": location.refine_passes,
        "tires": location.detection.tires.iter().map(|t| json!({
            "centroid_px": [t.centroid_px.x, t.centroid_px.y],
            "area_px": t.area_px, "size_px": [t.size_px.x, t.size_px.y], "bbox_px": t.bbox_px,
        })).collect::<Vec<_>>(),
        "threshold": location.detection.threshold,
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
