//! A run's draw: its scene and what else changes (the controller's camera, the camera's
//! mount error, the encoder noise), from the scene's `randomize` section and the run's
//! seed.

use controller::camera::Camera;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde_json::{Value, json};

use crate::distributions::Dist;
use crate::scene::Scene;

fn draw(d: &Option<Dist>, rng: &mut ChaCha8Rng) -> Option<f64> {
    Some(match (*d)? {
        Dist::Fixed(v) => v,
        Dist::Uniform([lo, hi]) if hi > lo => rng.random_range(lo..=hi),
        Dist::Uniform([lo, _]) => lo,
        Dist::Normal { mean, sd } if sd > 0.0 => {
            Normal::new(mean, sd).map_or(mean, |n| n.sample(rng))
        }
        Dist::Normal { mean, .. } => mean,
    })
}

/// Most draws tried for one run before it is recorded as refused.
pub const MAX_REDRAWS: u32 = 20;

/// What a run's draw changes besides its scene: the controller's camera (with the
/// calibration error), the camera's mount error and the encoder noise.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunDraw {
    /// The camera the controller believes.
    pub believed: Option<Camera>,
    /// The camera's true pose against the nominal mount: offset (mm), rotation.
    pub mount_error: Option<controller::frames::NavFromMount>,
    /// Leg-encoder noise σ, mm.
    pub encoder_sigma_mm: f64,
}

/// Run `seed`'s scene (drawn from `scene.randomize`), what else the draw changes, and
/// the values drawn. A draw that `docksim check` refuses (say two tires' images touch at
/// the start) is drawn again, from the next stream, up to [`MAX_REDRAWS`] times: the
/// values say how many were redrawn (`redraws`); `Err` when none passed.
pub fn draw_run(scene: &Scene, seed: u64) -> Result<(Scene, RunDraw, Value), (Value, String)> {
    let mut last = String::new();
    for attempt in 0..MAX_REDRAWS {
        let (s, draw, mut values) = draw_once(scene, seed, attempt);
        match crate::check::check(&s) {
            Ok(_) => {
                if let Value::Object(m) = &mut values
                    && scene.randomize.is_some()
                {
                    m.insert("redraws".into(), json!(attempt));
                }
                return Ok((s, draw, values));
            }
            Err(e) if scene.randomize.is_some() => last = e.to_string(),
            Err(e) => return Err((values, e.to_string())),
        }
    }
    Err((
        json!({ "redraws": MAX_REDRAWS }),
        format!("{MAX_REDRAWS} draws refused by the scene check, the last: {last}"),
    ))
}

fn draw_once(scene: &Scene, seed: u64, attempt: u32) -> (Scene, RunDraw, Value) {
    let mut s = scene.clone();
    if let Some(e) = s.episode.as_mut() {
        e.seed = seed;
    }
    let Some(r) = scene.randomize else {
        return (s, RunDraw::default(), json!({}));
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(u64::from(attempt));
    let mut drawn = serde_json::Map::new();
    if let Some(t) = s.target.as_mut() {
        let amp = draw(&r.amplitude_scale, &mut rng);
        let freq = draw(&r.frequency_scale, &mut rng);
        let m = &mut t.motion;
        for axis in [&mut m.x, &mut m.y, &mut m.z] {
            for sine in axis.iter_mut() {
                sine.amplitude_mm *= amp.unwrap_or(1.0);
                sine.frequency_hz *= freq.unwrap_or(1.0);
                sine.phase_deg += draw(&r.phase_offset_deg, &mut rng).unwrap_or(0.0);
            }
        }
        for axis in [&mut m.roll, &mut m.pitch, &mut m.yaw] {
            for sine in axis.iter_mut() {
                sine.amplitude_deg *= amp.unwrap_or(1.0);
                sine.frequency_hz *= freq.unwrap_or(1.0);
                sine.phase_deg += draw(&r.phase_offset_deg, &mut rng).unwrap_or(0.0);
            }
        }
        if let Some(tb) = m.turbulence.as_mut() {
            *tb = tb.scaled(amp.unwrap_or(1.0), freq.unwrap_or(1.0));
        }
        if let Some(a) = amp {
            drawn.insert("amplitude_scale".into(), json!(a));
        }
        if let Some(f) = freq {
            drawn.insert("frequency_scale".into(), json!(f));
        }
        if r.start_offset_mm.is_some() {
            let dx = draw(&r.start_offset_mm, &mut rng).unwrap_or(0.0);
            let dy = draw(&r.start_offset_mm, &mut rng).unwrap_or(0.0);
            t.rest_position_mm[0] += dx;
            t.rest_position_mm[1] += dy;
            drawn.insert("start_offset_mm".into(), json!([dx, dy]));
        }
    }
    let mut out = RunDraw::default();
    if r.focal_error_pct.is_some() || r.principal_error_px.is_some() {
        let mut c = s.camera;
        let f = draw(&r.focal_error_pct, &mut rng).unwrap_or(0.0);
        let dx = draw(&r.principal_error_px, &mut rng).unwrap_or(0.0);
        let dy = draw(&r.principal_error_px, &mut rng).unwrap_or(0.0);
        c.fx_px *= 1.0 + f / 100.0;
        c.fy_px *= 1.0 + f / 100.0;
        c.cx_px += dx;
        c.cy_px += dy;
        out.believed = Some(c);
        drawn.insert("focal_error_pct".into(), json!(f));
        drawn.insert("principal_error_px".into(), json!([dx, dy]));
    }
    if let Some(v) = draw(&r.pixel_sigma, &mut rng) {
        s.noise.pixel_sigma = v;
        drawn.insert("pixel_sigma".into(), json!(v));
    }
    if let (Some(v), Some(c)) = (draw(&r.solve_latency_s, &mut rng), s.controller.as_mut()) {
        c.solve_latency_s = v;
        drawn.insert("solve_latency_s".into(), json!(v));
    }
    if r.mount_rotation_deg.is_some() || r.mount_offset_mm.is_some() {
        let rot: [f64; 3] =
            std::array::from_fn(|_| draw(&r.mount_rotation_deg, &mut rng).unwrap_or(0.0));
        let off: [f64; 3] =
            std::array::from_fn(|_| draw(&r.mount_offset_mm, &mut rng).unwrap_or(0.0));
        let m = glam::DMat3::from_rotation_z(rot[2].to_radians())
            * glam::DMat3::from_rotation_y(rot[1].to_radians())
            * glam::DMat3::from_rotation_x(rot[0].to_radians());
        out.mount_error = Some(controller::frames::NavFromMount::new(
            m,
            glam::DVec3::from_array(off),
        ));
        drawn.insert("mount_rotation_deg".into(), json!(rot));
        drawn.insert("mount_offset_mm".into(), json!(off));
    }
    if let Some(v) = draw(&r.encoder_sigma_mm, &mut rng) {
        out.encoder_sigma_mm = v;
        drawn.insert("encoder_sigma_mm".into(), json!(v));
    }
    (s, out, Value::Object(drawn))
}
