//! Draws a synthetic camera frame of the default camera and gear (the CPU ray caster of
//! `controller::synthetic`, not the simulator's wgpu renderer).
//!
//! `cargo run --release -p controller --example synth_frame -- OUT.png [x y z roll pitch yaw]`
//! (mm and degrees, in O1; default: the rest pose 400 0 -111.2 0 0 0).

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use controller::synthetic::SyntheticFrame;
use glam::DVec3;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(out) = args.first() else {
        eprintln!("usage: synth_frame OUT.png [x_mm y_mm z_mm roll_deg pitch_deg yaw_deg]");
        std::process::exit(2);
    };
    let mut v = [400.0, 0.0, -111.2, 0.0, 0.0, 0.0];
    for (slot, a) in v.iter_mut().zip(args.iter().skip(1)) {
        *slot = a.parse().unwrap_or_else(|_| {
            eprintln!("not a number: {a}");
            std::process::exit(2)
        });
    }
    let pose = GearPose {
        position_mm: DVec3::new(v[0], v[1], v[2]),
        roll_deg: v[3],
        pitch_deg: v[4],
        yaw_deg: v[5],
    };
    let img = SyntheticFrame::default()
        .draw(&Camera::default(), &GearGeometry::default(), &pose)
        .unwrap_or_else(|e| {
            eprintln!("cannot draw: {e}");
            std::process::exit(1)
        });
    if let Err(e) = img.save(out) {
        eprintln!("{out}: {e}");
        std::process::exit(1);
    }
    println!("{out}: gear at {pose:?}");
}
