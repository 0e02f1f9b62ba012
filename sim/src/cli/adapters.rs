//! `docksim adapters`: the graphics adapters wgpu finds, and the one docksim draws on.

use anyhow::{Result, bail};

/// The arguments of `docksim adapters`.
#[derive(clap::Args, Debug)]
pub struct AdaptersArgs {
    /// Print the list as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Lists the adapters; fails (exit 1) when there is none to draw on.
pub fn run(args: AdaptersArgs) -> Result<()> {
    let (infos, chosen) = sim::render::device::adapters_and_choice();
    let chosen_index = chosen.as_ref().ok().copied();
    if args.json {
        let list: Vec<serde_json::Value> = infos
            .iter()
            .enumerate()
            .map(|(k, i)| {
                serde_json::json!({
                    "name": i.name,
                    "backend": format!("{:?}", i.backend),
                    "device_type": format!("{:?}", i.device_type),
                    "driver": i.driver,
                    "driver_info": i.driver_info,
                    "chosen": chosen_index == Some(k),
                })
            })
            .collect();
        println!("{}", serde_json::to_string_pretty(&list)?);
    } else {
        let backend = std::env::var("WGPU_BACKEND").unwrap_or_else(|_| "all".into());
        println!("adapters wgpu finds (WGPU_BACKEND: {backend}):");
        for (k, i) in infos.iter().enumerate() {
            let mark = if chosen_index == Some(k) {
                "  <- docksim draws on this one"
            } else {
                ""
            };
            let driver = sim::render::device::choice::driver(i);
            println!(
                "  {k}: {} ({:?}, {:?}{}){mark}",
                sim::scene::printable(&i.name),
                i.backend,
                i.device_type,
                if driver.is_empty() {
                    String::new()
                } else {
                    format!("; {}", sim::scene::printable(&driver))
                }
            );
        }
        if infos.is_empty() {
            println!("  none");
        }
    }
    if let Err(e) = chosen {
        bail!(e);
    }
    Ok(())
}
