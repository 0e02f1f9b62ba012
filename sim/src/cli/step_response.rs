//! `docksim step-response`: the chaser's top plate stepped, measured and held against
//! the paper's figures. The measurement and the verdict are the library's
//! (`sim::world::rig`: [`step_response_with`], [`StepVerdict`]); this module prints them
//! and draws the plot.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use serde_json::json;
use sim::world::rig::{
    Axis, PAPER_OVERSHOOT_PCT, PAPER_SETTLING_S, PAPER_TOLERANCE_TEXT, RigConfig, StepVerdict,
    step_response_with,
};

use super::common::{SceneArgs, at};

/// The arguments of `docksim step-response`.
#[derive(clap::Args, Debug)]
#[command(mut_arg("scene", |a| {
    a.help("The scene file (its `chaser.platform` and `physics` sections)")
}))]
pub struct StepResponseArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The axis of the step, in the platform's base frame (z: toward the top plate).
    #[arg(long, value_enum, default_value = "z")]
    pub axis: AxisArg,
    /// The step, mm.
    #[arg(long, default_value_t = 1.0)]
    pub step_mm: f64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// Where to write the plot (PNG).
    #[arg(long, default_value = "step-response.png")]
    pub out: PathBuf,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum AxisArg {
    X,
    Y,
    Z,
}

/// Measures the step, writes the plot and prints the result (text or JSON).
pub fn run(args: StepResponseArgs) -> Result<()> {
    let (scene_path, out, step_mm) = (&args.scene.scene, &args.out, args.step_mm);
    sim::output::check_file(out).map_err(|why| at(out, why))?;
    let scene = args.scene.load()?;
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
    let gains = physics.gains().map_err(|e| at(scene_path, e))?;
    if !(step_mm.is_finite() && step_mm != 0.0 && step_mm.abs() <= 50.0) {
        bail!("--step-mm {step_mm}: must be non-zero and within ±50 mm");
    }
    let axis = match args.axis {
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
        .map_err(|e| at(scene_path, format_args!("step response: {e}")))?;
    let wall_s = t0.elapsed().as_secs_f64();
    let verdict = StepVerdict::of(&r);
    // The plot: displacement, the commanded step and the 2 % band.
    let t_end = r.samples.last().map_or(0.0, |s| s.0);
    let step_line = [(0.0, step_mm), (t_end, step_mm)];
    let hi = [(0.0, r.final_mm * 1.02), (t_end, r.final_mm * 1.02)];
    let lo = [(0.0, r.final_mm * 0.98), (t_end, r.final_mm * 0.98)];
    let title = format!(
        "{step_mm} mm step along {axis:?}: overshoot {:.1} %, settling {:.1} ms (paper {PAPER_OVERSHOOT_PCT:.1} %, {:.0} ms)",
        r.overshoot_pct,
        r.settling_s * 1e3,
        PAPER_SETTLING_S * 1e3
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
    if args.json {
        let v = json!({
            "scene": scene_path.display().to_string(),
            "axis": format!("{axis:?}").to_lowercase(),
            "step_mm": step_mm,
            "overshoot_pct": r.overshoot_pct,
            "settling_s": r.settling_s,
            "rise_s": r.rise_s,
            "final_mm": r.final_mm,
            "paper": { "overshoot_pct": PAPER_OVERSHOOT_PCT, "settling_s": PAPER_SETTLING_S, "tolerance": PAPER_TOLERANCE_TEXT },
            "within_tolerance": { "overshoot": verdict.overshoot_within, "settling": verdict.settling_within },
            "physics": { "dt_s": physics.dt_s, "substeps": physics.substeps, "pgs_iterations": physics.pgs_iterations,
                         "stiffness_n_per_m": gains.stiffness_n_per_m, "damping_n_s_per_m": gains.damping_n_s_per_m },
            "plot": out.display().to_string(),
            "wall_s": wall_s,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let mark = |ok: bool| {
        if ok {
            format!("within {PAPER_TOLERANCE_TEXT} of the paper")
        } else {
            format!("OUTSIDE {PAPER_TOLERANCE_TEXT} of the paper")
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
        mark(verdict.overshoot_within)
    );
    println!(
        "  settling_s    {:.4} ({})",
        r.settling_s,
        mark(verdict.settling_within)
    );
    println!(
        "  rise_s {:.4}, final {:.4} mm; plot {}; {wall_s:.2} s wall",
        r.rise_s,
        r.final_mm,
        out.display()
    );
    Ok(())
}
