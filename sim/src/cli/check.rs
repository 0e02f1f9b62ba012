//! `docksim check`: parse and validate a scene and prove its geometry.

use anyhow::{Context, Result};

use super::common::SceneArgs;

/// The arguments of `docksim check`.
#[derive(clap::Args, Debug)]
pub struct CheckArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Checks the scene and prints the summary.
pub fn run(args: CheckArgs) -> Result<()> {
    let scene_path = &args.scene.scene;
    let scene = args.scene.load()?;
    let s = sim::check::check(&scene)
        .with_context(|| format!("{}: check failed", scene_path.display()))?;
    if args.json {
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
