//! Domain randomization: what frame `k` draws from its seeded stream (the gear's pose,
//! the chaser raised to occlude, light, noise, materials, backdrop, distractors).

use controller::gear::GearPose;
use glam::{DMat3, DVec3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};

use super::DatasetOptions;
use crate::render::{CameraEffects, Pattern, PatternKind, Prop, PropShape, TestbedStyle};
use crate::scene::Scene;
use crate::world::mount::chaser_home_o3;

/// Domain randomization of a dataset's look, in the spirit of BlenderProc and Kubric:
/// each part off by default, every draw seeded per frame and written in the frame's
/// `docksim_render` metadata.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct DomainRandomization {
    /// Tire rubber (albedo 0.04-0.20) and metal, paint and belly albedos and tints.
    pub materials: bool,
    /// A textured backdrop (checker, stripes or noise; two colours; feature size
    /// 20-400 mm) on the ceiling behind the gear, and on the overview's floor.
    pub backdrop: bool,
    /// Up to this many distractor objects (boxes and cylinders of 15-120 mm, any colour,
    /// plain or textured) per frame, anywhere in the camera's view, in front of or
    /// behind the gear (never inside a tire): occluders in the labels and depth.
    pub distractors: u32,
}

/// Most distractors a frame may have (`--distractors`).
pub const MAX_DISTRACTORS: u32 = 32;

/// The random poses and looks of frame `k`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct FrameDraw {
    pub(super) gear: GearPose,
    pub(super) chaser_o3: Option<DVec3>,
    pub(super) style: TestbedStyle,
    pub(super) pixel_sigma: f64,
    pub(super) noise_seed: u64,
    pub(super) props: Vec<Prop>,
}

fn pattern_json(p: &Pattern) -> Value {
    let kind = match p.kind {
        PatternKind::None => return Value::Null,
        PatternKind::Checker => "checker",
        PatternKind::Stripes => "stripes",
        PatternKind::Noise => "noise",
    };
    json!({ "kind": kind, "scale_mm": p.scale_mm, "colour2": p.colour2 })
}

impl FrameDraw {
    /// What was drawn for the frame's look (`scene_camera.json`'s `docksim_render`).
    pub(super) fn meta(&self, base: &CameraEffects) -> Value {
        json!({
            "light_dir_nav": self.style.light_dir_nav.to_array(),
            "ambient": self.style.ambient,
            "diffuse": self.style.diffuse,
            "pixel_sigma": base.pixel_sigma + self.pixel_sigma,
            "pixel_sigma_drawn": self.pixel_sigma,
            "noise_seed": self.noise_seed,
            "chaser_raised": self.chaser_o3.is_some(),
            "light_colour": self.style.light_colour,
            "materials": {
                "tire": self.style.tire,
                "platform": self.style.platform,
                "rod": self.style.rod,
                "gripper": self.style.gripper,
                "belly": self.style.belly,
                "strut": self.style.strut,
                "chrome": self.style.chrome,
                "axle": self.style.axle,
                "ceiling": self.style.ceiling,
            },
            "backdrop": pattern_json(&self.style.backdrop),
            "distractors": self.props.iter().map(|p| json!({
                "shape": match p.shape { PropShape::Cube => "box", PropShape::Cylinder => "cylinder" },
                "centre_nav_mm": p.centre_nav_mm.to_array(),
                "rotation_nav": p.rot_nav.to_cols_array_2d(),
                "size_mm": p.size_mm.to_array(),
                "colour": p.colour,
                "pattern": pattern_json(&p.pattern),
            })).collect::<Vec<_>>(),
        })
    }
}

pub(super) fn draw_frame(scene: &Scene, opts: &DatasetOptions, k: u32) -> FrameDraw {
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    rng.set_stream(u64::from(k));
    let (rest, excursion) = scene.target.as_ref().map_or_else(
        || (GearPose::default(), [0.0; 6]),
        |t| (t.rest_pose(), t.motion.max_excursion()),
    );
    let mut u = |a: f64| {
        if a > 0.0 {
            rng.random_range(-a..=a)
        } else {
            0.0
        }
    };
    let d: [f64; 6] = std::array::from_fn(|i| u(excursion[i]));
    let gear = GearPose {
        position_mm: rest.position_mm + DVec3::new(d[0], d[1], d[2]),
        roll_deg: rest.roll_deg + d[3],
        pitch_deg: rest.pitch_deg + d[4],
        yaw_deg: rest.yaw_deg + d[5],
    };
    let occlude = rng.random_range(0.0..1.0) < opts.occluded_fraction;
    let chaser_o3 = match (&scene.chaser, occlude) {
        (Some(c), true) => {
            // Straight up from the start toward the docking height, level: the path the
            // plan's tilt exists to avoid.
            let rise = c.mechanism.h_ct_mm + c.mechanism.h_c_mm - c.mechanism.h_t_mm;
            let frac = rng.random_range(0.4..1.0);
            Some(chaser_home_o3(c) - DVec3::Z * rise * frac)
        }
        _ => None,
    };
    let mut style = TestbedStyle::default();
    if opts.randomize_lighting {
        style.ambient = rng.random_range(0.25..0.45);
        style.diffuse = rng.random_range(0.45..0.8);
        style.light_dir_nav = DVec3::new(
            rng.random_range(-0.6..0.6),
            rng.random_range(-0.6..0.6),
            -1.0,
        );
    }
    let pixel_sigma = if opts.randomize_noise {
        rng.random_range(0.0..4.0)
    } else {
        0.0
    };
    let noise_seed = rng.random_range(0..u64::MAX);
    // Everything below is drawn after the draws above, so a frame's pose, chaser, light
    // direction and noise do not depend on which of these are on.
    if opts.randomize_lighting {
        // A colour temperature's tint, warm (t > 0) to cool.
        let t: f32 = rng.random_range(-1.0..1.0);
        style.light_colour = [1.0 + 0.15 * t, 1.0 - 0.03 * t.abs(), 1.0 - 0.15 * t];
    }
    let domain = &opts.domain;
    if domain.materials {
        let rubber: f32 = rng.random_range(0.04..0.20);
        style.tire = std::array::from_fn(|_| rubber * rng.random_range(0.97..1.03f32));
        for slot in [
            &mut style.platform,
            &mut style.rod,
            &mut style.gripper,
            &mut style.strut,
            &mut style.chrome,
            &mut style.axle,
        ] {
            let base = rng.random_range(0.45..0.95f32);
            *slot = tinted(&mut rng, base);
        }
        let belly = rng.random_range(0.35..0.95f32);
        style.belly = tinted(&mut rng, belly);
        style.ceiling = rng.random_range(0.6..1.0);
    }
    if domain.backdrop {
        for slot in [&mut style.backdrop, &mut style.floor_pattern] {
            *slot = random_pattern(&mut rng, 20.0, 400.0, 0.2);
        }
    }
    let count = if domain.distractors > 0 {
        rng.random_range(0..=domain.distractors)
    } else {
        0
    };
    let props = (0..count)
        .filter_map(|_| distractor(&mut rng, scene, &gear))
        .collect();
    FrameDraw {
        gear,
        chaser_o3,
        style,
        pixel_sigma,
        noise_seed,
        props,
    }
}

fn rng_unit(rng: &mut ChaCha8Rng) -> f32 {
    rng.random_range(0.0..1.0)
}

/// An albedo `base` with each channel tinted by ±7 %.
fn tinted(rng: &mut ChaCha8Rng, base: f32) -> [f32; 3] {
    std::array::from_fn(|_| (base * rng.random_range(0.93..1.07f32)).clamp(0.0, 1.0))
}

/// A random texture: kind, feature size log-uniform in `[lo_mm, hi_mm]`, a second colour
/// with channels in `[min_level, 1]`.
fn random_pattern(rng: &mut ChaCha8Rng, lo_mm: f32, hi_mm: f32, min_level: f32) -> Pattern {
    let kind = match rng.random_range(0..3u8) {
        0 => PatternKind::Checker,
        1 => PatternKind::Stripes,
        _ => PatternKind::Noise,
    };
    let scale_mm = lo_mm * (hi_mm / lo_mm).powf(rng_unit(rng));
    let colour2 = std::array::from_fn(|_| rng.random_range(min_level..=1.0));
    Pattern {
        kind,
        scale_mm,
        colour2,
    }
}

/// Tries at most this many placements for one distractor before giving it up.
const DISTRACTOR_TRIES: usize = 16;

/// One distractor in the camera's view (its centre on a ray through the image, 150 mm
/// from the camera to 1.5× the gear's distance), not overlapping a tire's bounding
/// sphere nor the camera; `None` when no placement was found.
fn distractor(rng: &mut ChaCha8Rng, scene: &Scene, gear: &GearPose) -> Option<Prop> {
    let cam = &scene.camera;
    let g = &scene.gear;
    let tire_bound = g.tire_radius_mm.hypot(g.tire_width_mm / 2.0);
    let tires: Vec<DVec3> = g
        .tire_centres()
        .iter()
        .map(|c| gear.position_mm + gear.nav_from_gear() * *c)
        .collect();
    let far = 1.5 * gear.position_mm.length().max(300.0);
    let shape = if rng.random_range(0..2u8) == 0 {
        PropShape::Cube
    } else {
        PropShape::Cylinder
    };
    let size_mm = DVec3::new(
        rng.random_range(15.0..120.0),
        rng.random_range(15.0..120.0),
        rng.random_range(15.0..120.0),
    );
    let size_mm = match shape {
        PropShape::Cube => size_mm,
        PropShape::Cylinder => DVec3::new(size_mm.x, size_mm.y, size_mm.x),
    };
    let bound = size_mm.length() / 2.0;
    // A uniformly random rotation (Shoemake's method).
    let (u1, u2, u3): (f64, f64, f64) = (
        rng.random_range(0.0..1.0),
        rng.random_range(0.0..1.0),
        rng.random_range(0.0..1.0),
    );
    let tau = std::f64::consts::TAU;
    let q = glam::DQuat::from_xyzw(
        (1.0 - u1).sqrt() * (tau * u2).sin(),
        (1.0 - u1).sqrt() * (tau * u2).cos(),
        u1.sqrt() * (tau * u3).sin(),
        u1.sqrt() * (tau * u3).cos(),
    )
    .normalize();
    let colour: [f32; 3] = std::array::from_fn(|_| rng.random_range(0.03..=1.0));
    let pattern = if rng.random_range(0..2u8) == 0 {
        Pattern::default()
    } else {
        random_pattern(rng, 5.0, 60.0, 0.03)
    };
    for _ in 0..DISTRACTOR_TRIES {
        let u = rng.random_range(0.0..f64::from(cam.width_px));
        let v = rng.random_range(0.0..f64::from(cam.height_px));
        let d = rng.random_range(150.0..far);
        let ray = DVec3::new(
            (u - cam.cx_px) / cam.fx_px,
            (v - cam.cy_px) / cam.fy_px,
            1.0,
        );
        let centre = cam.nav_from_cam() * (ray.normalize() * d);
        let clear_of_tires = tires
            .iter()
            .all(|t| (*t - centre).length() > tire_bound + bound + 2.0);
        if clear_of_tires && centre.length() > bound + 20.0 {
            return Some(Prop {
                shape,
                rot_nav: DMat3::from_quat(q),
                centre_nav_mm: centre,
                size_mm,
                colour,
                pattern,
            });
        }
    }
    None
}
