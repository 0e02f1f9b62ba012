//! Runs one episode of a scene and prints its outcome and metrics (a quick look; the CLI's
//! `docksim run` writes the full record). `cargo run --release -p sim --example
//! episode_quick -- scenes/z-motion.json [on|off]`
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).map_or("scenes/z-motion.json", String::as_str);
    let prediction = args.get(2).map(|s| s == "on");
    let mut scene = match sim::Scene::load(std::path::Path::new(path)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    if let (Some(name), Some(c)) = (args.get(3), scene.controller.as_mut()) {
        c.predictor = match serde_json::from_value(serde_json::Value::String(name.clone())) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("predictor {name}: {e}");
                std::process::exit(1);
            }
        };
    }
    let opts = sim::episode::EpisodeOptions {
        prediction,
        keep_frames: true,
        ..Default::default()
    };
    match sim::episode::run_episode(&scene, &opts) {
        Ok(r) => {
            println!(
                "{} ({}) at {:.2} s, wall {:.2} s",
                r.outcome.as_str(),
                r.reason,
                r.end_s,
                r.wall_s
            );
            println!(
                "{}",
                serde_json::to_string_pretty(&r.metrics).unwrap_or_default()
            );
            if let Ok(dir) = std::env::var("EPISODE_FRAMES_DIR") {
                for (t, img, _) in &r.kept_frames {
                    let _ = img.save(format!("{dir}/frame_{t:06.2}.png"));
                }
            }
            for f in r.frames.iter().filter(|f| !f.located) {
                println!(
                    "{:6.2} frame: {} tires, {}",
                    f.t_s,
                    f.tires_found,
                    f.error.clone().unwrap_or_default()
                );
            }
            let step = std::env::var("EPISODE_STEP")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(10);
            for s in r.samples.iter().step_by(step) {
                let (c, t) = (s.chaser_true.components(), s.target_true.components());
                let d: Vec<String> = (0..6).map(|k| format!("{:6.2}", c[k] - t[k])).collect();
                println!(
                    "{:6.2} ph {} tz {:8.2} cz {:8.2} cmd {:8.2} x {:7.2} pitch {:5.2} chaser-target {}",
                    s.t_s,
                    s.phase,
                    s.target_true.position_mm.z,
                    s.chaser_true.position_mm.z,
                    s.chaser_commanded.position_mm.z,
                    s.chaser_commanded.position_mm.x,
                    s.chaser_commanded.pitch_deg,
                    d.join(" ")
                );
            }
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}
