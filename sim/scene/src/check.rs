//! `docksim check`: a scene's geometry proved before anything runs. The gear's triangle,
//! the target platform through its whole motion profile (every leg inside its stroke and
//! under its speed limit), the chaser platform at its start pose and at the docking pose
//! under every pose the target takes, and the camera seeing all four tires apart at the
//! start.
//!
//! Frames: the target platform's base frame has O1's axes (its z points down, +Z1: it
//! hangs upside down) and sits `home_height + gear_drop` above the gear's rest centre; the
//! gear frame O2 is the target's top-plate frame moved `gear_drop` along its z. The
//! chaser's base frame is O1 turned 180° about X1 (its z points up, −Z1) at
//! `chaser.base_position_mm`; the gripper's O3 is its top-plate frame moved
//! `gripper.height_mm` along its z.

use controller::guidance::{ChasePlan, Phase};
use controller::pose::refine;
use glam::DVec3;
use serde::Serialize;

use crate::scene::Scene;
use docksim_world::mount::{chaser_home_o3, chaser_platform_pose, target_platform_pose};
use docksim_world::stewart::{JointCircles, PlatformPose, StewartGeometry};

/// Sampling period of the motion profile, s.
pub const PROFILE_STEP_S: f64 = 0.005;

/// What `check` found wrong, naming the scene field or the time.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// A section the simulation needs is absent.
    #[error(
        "the scene has no `{0}` section (needed to simulate; `locate` needs only camera and gear)"
    )]
    Missing(&'static str),
    /// A geometric requirement fails.
    #[error("{what}: {why}")]
    Geometry {
        /// The field or phase concerned.
        what: String,
        /// Why.
        why: String,
    },
}

fn fail(what: impl Into<String>, why: impl Into<String>) -> CheckError {
    CheckError::Geometry {
        what: what.into(),
        why: why.into(),
    }
}

/// What `check` measured.
#[derive(Debug, Clone, Serialize)]
pub struct CheckSummary {
    /// Scene name.
    pub name: String,
    /// Gear circumradius and R_T1 (mm).
    pub gear_circumradius_mm: f64,
    /// R_T1 of eq. 4, mm.
    pub gear_rear_offset_mm: f64,
    /// Shortest and longest target leg over the profile, mm.
    pub target_leg_range_mm: [f64; 2],
    /// Fastest target leg over the profile, mm/s.
    pub target_max_leg_speed_mm_s: f64,
    /// Shortest and longest chaser leg over start and docking poses, mm.
    pub chaser_leg_range_mm: [f64; 2],
    /// Z1 gap from O2 down to O3 at the start, mm (h_CT).
    pub start_gap_mm: f64,
    /// Tire centres in the start frame, pixels (front right, front left, B, C).
    pub tires_px: [[f64; 2]; 4],
    /// Profile samples checked (every [`PROFILE_STEP_S`]).
    pub profile_samples: usize,
}

/// How far below the real sight lines to the rear tires the chase keeps the foremost point,
/// mm (`ChasePlan::with_clearance`: eq. 4's side view alone overlaps B and C by 2.9 mm).
pub const PLAN_CLEARANCE_MM: f64 = 3.0;

fn leg_range(
    g: &StewartGeometry,
    joints: &JointCircles,
    pose: &PlatformPose,
    range: &mut [f64; 2],
) -> [f64; 6] {
    let l = g.leg_lengths_with(pose, joints);
    for v in l {
        range[0] = range[0].min(v);
        range[1] = range[1].max(v);
    }
    l
}

/// Runs every check; the first failure is the error.
pub fn check(scene: &Scene) -> Result<CheckSummary, CheckError> {
    let target = scene.target.as_ref().ok_or(CheckError::Missing("target"))?;
    let chaser = scene.chaser.as_ref().ok_or(CheckError::Missing("chaser"))?;
    scene
        .controller
        .as_ref()
        .ok_or(CheckError::Missing("controller"))?;
    scene
        .physics
        .as_ref()
        .ok_or(CheckError::Missing("physics"))?;
    let episode = scene
        .episode
        .as_ref()
        .ok_or(CheckError::Missing("episode"))?;
    let gear = &scene.gear;

    // The target through its profile.
    let motion = target.motion.realize(episode.seed);
    let rig = target.rig();
    let rest = target.rest_pose();
    let n = (episode.duration_s / PROFILE_STEP_S).ceil() as usize + 1;
    let mut t_range = [f64::INFINITY, f64::NEG_INFINITY];
    let mut c_range = [f64::INFINITY, f64::NEG_INFINITY];
    let mut max_speed = 0.0f64;
    let mut prev: Option<[f64; 6]> = None;
    let h_t = chaser.mechanism.h_t_mm;
    // The platforms' joint circles, made once for the sweep (the same lengths).
    let (tj, cj) = (target.platform.joints(), chaser.platform.joints());
    for i in 0..n {
        let t = i as f64 * PROFILE_STEP_S;
        let g = motion.pose_at(&rest, t);
        let p = target_platform_pose(&rig, &g);
        target.platform.reachable_with(&p, &tj).map_err(|e| {
            fail(
                format!("target.motion at t = {t:.3} s"),
                format!("the target platform cannot follow: {e}"),
            )
        })?;
        let l = leg_range(&target.platform, &tj, &p, &mut t_range);
        if let Some(q) = prev {
            for k in 0..6 {
                max_speed = max_speed.max((l[k] - q[k]).abs() / PROFILE_STEP_S);
            }
        }
        prev = Some(l);
        // Docking there: O3 H_T below O2, the gripper turned as the gear.
        let o3 = g.position_mm + DVec3::new(0.0, 0.0, h_t);
        let pc = chaser_platform_pose(chaser, o3, g.nav_from_gear());
        chaser.platform.reachable_with(&pc, &cj).map_err(|e| {
            fail(
                format!("chaser docking at t = {t:.3} s"),
                format!("the chaser cannot reach the gear (O3 {h_t} mm below O2): {e}"),
            )
        })?;
        leg_range(&chaser.platform, &cj, &pc, &mut c_range);
    }
    if max_speed > target.platform.max_leg_speed_mm_s {
        return Err(fail(
            "target.motion",
            format!(
                "a target leg must move at {max_speed:.1} mm/s, above target.platform.max_leg_speed_mm_s = {}",
                target.platform.max_leg_speed_mm_s
            ),
        ));
    }

    // The chaser's start: its home pose, O3 h_CT below the gear's start.
    let home = PlatformPose::HOME;
    chaser
        .platform
        .reachable_with(&home, &cj)
        .map_err(|e| fail("chaser.platform", e.to_string()))?;
    leg_range(&chaser.platform, &cj, &home, &mut c_range);
    let start = motion.pose_at(&rest, 0.0);
    let m = &chaser.mechanism;
    let gap = chaser_home_o3(chaser).z - start.position_mm.z;
    if (gap - (m.h_ct_mm + m.h_c_mm)).abs() > 1.0 {
        return Err(fail(
            "chaser.mechanism.h_ct_mm",
            format!(
                "the chaser's home puts O3 {gap:.1} mm below O2 at t = 0, not h_CT + H_C = {} mm (phase 1 of eq. 4: the mechanism's top h_CT below O2, O3 H_C below it; move chaser.base_position_mm or change h_ct_mm)",
                m.h_ct_mm + m.h_c_mm
            ),
        ));
    }

    // The chase plan (eq. 4) from the start: every phase reachable, the sight lines to
    // the rear tires clear until phase 3.
    let mech = m.to_guidance();
    mech.validate()
        .map_err(|e| fail("chaser.mechanism", e.to_string()))?;
    let plan = ChasePlan::with_clearance(&mech, gear, &start, DVec3::ZERO, PLAN_CLEARANCE_MM)
        .map_err(|e| {
            fail(
                "chaser.mechanism",
                format!("no chase plan at the start: {e}"),
            )
        })?;
    for phase in Phase::ALL {
        let p = plan.pose(phase);
        let pc = chaser_platform_pose(chaser, p.position_mm, p.nav_from_gripper());
        chaser.platform.reachable_with(&pc, &cj).map_err(|e| {
            fail(
                "chaser.platform",
                format!("the chaser cannot fly {phase} of the plan: {e}"),
            )
        })?;
        leg_range(&chaser.platform, &cj, &pc, &mut c_range);
    }
    plan.check_sight_line(&mech, gear, &start, DVec3::ZERO, 0.0)
        .map_err(|e| fail("chaser.mechanism", format!("the plan hides the tires: {e}")))?;

    // The camera sees the four tires, apart, at the start.
    let cam = &scene.camera;
    let mut tires_px = [[0.0; 2]; 4];
    for (k, c) in gear.tire_centres().iter().enumerate() {
        let px = cam
            .project_nav(start.to_nav(*c))
            .map_err(|e| fail("camera", format!("tire {k} at the start: {e}")))?;
        if !cam.in_image(px) {
            return Err(fail(
                "camera",
                format!(
                    "tire {k} is outside the image at the start ({:.0}, {:.0} px): the camera looks away from the gear",
                    px.x, px.y
                ),
            ));
        }
        tires_px[k] = [px.x, px.y];
    }
    let sil = refine::silhouettes(cam, gear, &start).map_err(|e| fail("camera", e.to_string()))?;
    for (k, (poly, _)) in sil.iter().enumerate() {
        if poly.iter().any(|p| !cam.in_image(*p)) {
            return Err(fail(
                "camera",
                format!("tire {k} is cut by the image border at the start"),
            ));
        }
    }
    // The first frame is located from scratch (no prior): the vision must find the gear
    // at the start pose. Checked on the controller's CPU ray caster (2×2 rays a pixel):
    // tires whose images touch or overlap are no longer refused, as long as the outline
    // fit explains them.
    let frame = controller::synthetic::SyntheticFrame {
        supersample: 2,
        ..Default::default()
    }
    .draw(cam, gear, &start)
    .map_err(|e| fail("camera", e.to_string()))?;
    let mut locator = controller::Locator::new(*cam, *gear, scene.vision, scene.pose)
        .map_err(|e| fail("vision", e.to_string()))?;
    let found = locator
        .locate(&controller::vision::Frame::from_rgba(&frame), None)
        .map_err(|e| {
            fail(
                "camera",
                format!("the vision does not find the gear at the start: {e}"),
            )
        })?;
    let (dp, da) = found.pose().error_to(&start);
    if dp > 1.5 || da > 0.5 {
        return Err(fail(
            "camera",
            format!(
                "the vision finds the gear at the start {dp:.2} mm and {da:.2}° off (more than \
                 the paper's 1.5 mm and 0.5°)"
            ),
        ));
    }

    Ok(CheckSummary {
        name: scene.name.clone(),
        gear_circumradius_mm: gear.circumradius_mm(),
        gear_rear_offset_mm: gear.rear_offset_mm(),
        target_leg_range_mm: t_range,
        target_max_leg_speed_mm_s: max_speed,
        chaser_leg_range_mm: c_range,
        start_gap_mm: gap,
        tires_px,
        profile_samples: n,
    })
}
