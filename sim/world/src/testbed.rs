//! The whole testbed in one Rapier world (paper II, Fig. 1-5): the target Stewart platform
//! hanging upside down with the landing gear (four tires) on its top plate, the chaser
//! platform standing on the floor with the gripper (three cradles) on its top plate, and
//! the lock of the paper's Microcontroller 2 (II-B: once the tires sit in the cradles, the
//! gear is clamped to the gripper).
//!
//! # Frames and units
//!
//! - **O1** (DESIGN.md, paper Fig. 6): the navigation frame, mm, X1 forward, **Z1 down**.
//!   This module's API speaks O1 and mm ([`GearPose`], O3 positions, `DVec3`/`DMat3`).
//! - **World**: Rapier's frame, metres, **z up**, gravity −9.81 m/s² along −z. One fixed
//!   isometry joins them: `p_world = Rx(π) · p_O1` (x = X1, y = −Y1, z = −Z1, no
//!   translation; [`world_from_nav_mm`], [`nav_from_world_mm`]). Every conversion goes through
//!   it.
//! - The target's base frame has O1's axes (check.rs), so in the world it is rotated by
//!   Rx(π): [`RigMount::hanging`]. The chaser's base frame is O1 turned 180° about X1, so in
//!   the world it is upright ([`RigMount::upright`]).
//! - Gear frame O2 = the target top frame moved `gear_drop_mm` along its z (same axes);
//!   the tires' axles lie along y2 (parry cylinders are along their local y, so the tire
//!   colliders need no rotation in the top frame). Gripper frame O3 = the chaser top frame
//!   moved `gripper.height_mm` along its z, with axes `Rx(π)` of the top frame's (O1's axes
//!   at home, like O2's at rest): `p_top = Rx(π) · p_O3 + (0, 0, height)`.
//!
//! # Payloads
//!
//! The gear and the gripper are colliders attached to the two top bodies, with zero density:
//! they add no mass, so the rigs' tuned 1 mm step (9.6 %, 14 ms) is untouched.
//!
//! Each cradle is a V-groove across the tire's rolling direction (X): two faces at 30°
//! from the horizontal whose perpendicular clearance to the docked tire (O3 `h_t_mm` below
//! O2) is e·cos 30°, e = `capture_tolerance_mm` (the paper's 4 mm redundancy, V-A), so the
//! tire meets the faces when it is e low along Z (or 1.7·e off along X), and two cheeks e
//! beside the tires' outer sides (the front cradle spans both front tires). Per axis: X ±e (the lock's zone; the V faces
//! stand 1.7·e off), Y ±e (the cheeks), Z down e (the V's seat), Z up e (the lock's
//! zone). A shallow V keeps the cradles low: the phase-3 tilt raises the rear ones toward
//! the rear tires. A tire touching its own cradle while
//! its keypoint is in the zone is being guided (not a collision) unless the contact force
//! exceeds the gripper's `contact_force_limit_n`; any other touch is a collision.
//! Each cradle has a capture zone:
//! a cuboid sensor of half-size `capture_tolerance_mm` centred where its keypoint (A, B, C)
//! sits when docked; a tiny solid marker ball at each keypoint on the gear (seen only by the
//! zones) makes the sensor intersection exact. Collision groups keep everything else apart:
//! gear ↔ chaser platform and cradles; target platform ↔ chaser platform and cradles;
//! markers ↔ zones.
//!
//! # Lock
//!
//! [`Testbed::try_lock`] checks each keypoint against its zone (the sensor intersection and
//! the distance to the zone's centre against `capture_tolerance_mm`); when all three are in,
//! one fixed joint clamps the target top body (the gear) to the chaser top body (the
//! gripper) at their current relative pose (one joint fixes the two bodies fully; three
//! would be redundant).
use controller::frames::NavFromGripper;
use std::collections::HashMap;

use controller::gear::{GearGeometry, GearPose};
use glam::{DMat3, DQuat, DVec3, EulerRot, Quat, Vec3};
use rapier3d::prelude::{
    ActiveEvents, Collider, ColliderBuilder, ColliderHandle, FixedJointBuilder, Group,
    ImpulseJointHandle, InteractionGroups, InteractionTestMode, PhysicsWorld, Pose,
    RigidBodyHandle,
};

use crate::config::{ChaserConfig, TargetRig, WorldConfig};
use crate::contacts::{Collector, ColliderInfo, ColliderRole, ContactEvent, KEYPOINT_NAMES};
use crate::gear_parts::{self, PartShape};
use crate::mount::{
    chaser_home_o3, chaser_platform_pose, nav_from_chaser_base, target_base, target_platform_pose,
};
use crate::rig::{MM_PER_M, PLATE_THICKNESS_MM, PhysicsTiming, RigConfig, RigMount, StewartRig};
use crate::stewart::{LegCommand, PlatformPose, StewartError};

/// Thickness of a cradle's V faces and cheeks, mm.
const CRADLE_WALL_MM: f64 = 4.0;
/// Angle of a cradle's V faces from the horizontal, degrees. A shallow V keeps the cradle
/// low (the phase-3 tilt raises the rear cradles toward the rear tires): at 30° the faces
/// stand e/tan 30° = 1.7·e off along X, so the lock's zone (±e) is the X envelope.
const V_FACE_ANGLE_DEG: f64 = 30.0;
/// How far a V face runs past the tangent point of the tire's clearance circle, mm: a
/// tire anywhere in the envelope meets a face, not its edge.
const V_FACE_MARGIN_MM: f64 = 1.5;
/// Thickness of the mechanism's slab above its bottom plane (O3), mm.
const MECHANISM_SLAB_MM: f64 = 4.0;
/// Thickness (along X) of the mechanism's front wall, mm.
const MECHANISM_WALL_MM: f64 = 10.0;

/// Half-width of the camera bracket's post and foot, mm.
const CAMERA_POST_HALF_MM: f64 = 15.0;
/// Top of the camera bracket's post below O1 (Z1 down), mm: just under the camera body
/// the overview draws at O1.
const CAMERA_POST_TOP_MM: f64 = 32.0;

/// Radius of the keypoint marker balls, mm.
const MARKER_RADIUS_MM: f64 = 0.25;

/// Gravity along world z, m/s².
pub const GRAVITY_M_S2: f64 = -9.81;

const TARGET_GROUP: Group = Group::GROUP_1;
const CHASER_GROUP: Group = Group::GROUP_2;
const GEAR_GROUP: Group = Group::GROUP_3;
const GRIPPER_GROUP: Group = Group::GROUP_4;
const ZONE_GROUP: Group = Group::GROUP_5;
const MARKER_GROUP: Group = Group::GROUP_6;

const TIRE_NAMES: [&str; 4] = ["front_right", "front_left", "rear_b", "rear_c"];
const CRADLE_LETTERS: [&str; 3] = ["a", "b", "c"];

/// The rotation world ← O1: Rx(π).
fn world_from_nav() -> DQuat {
    DQuat::from_rotation_x(std::f64::consts::PI)
}

/// An O1 point (mm) in the world (mm).
pub fn world_from_nav_mm(p: DVec3) -> DVec3 {
    world_from_nav() * p
}

/// A world point (mm) in O1 (mm).
pub fn nav_from_world_mm(p: DVec3) -> DVec3 {
    world_from_nav().inverse() * p
}

fn to_m(v_mm: DVec3) -> Vec3 {
    (v_mm / MM_PER_M).as_vec3()
}

fn to_mm(v_m: Vec3) -> DVec3 {
    v_m.as_dvec3() * MM_PER_M
}

/// Attaches collider `c` to `body` and records its name and role for the contact
/// classification and the renderer.
fn attach(
    world: &mut PhysicsWorld,
    names: &mut HashMap<ColliderHandle, ColliderInfo>,
    c: Collider,
    body: RigidBodyHandle,
    name: String,
    role: ColliderRole,
) -> ColliderHandle {
    let h = world
        .colliders
        .insert_with_parent(c, body, &mut world.bodies);
    names.insert(h, ColliderInfo { name, role });
    h
}

/// Why a testbed could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TestbedError {
    /// A scene section the testbed needs is absent.
    #[error("the scene has no `{0}` section (the testbed needs target, chaser and physics)")]
    Missing(&'static str),
    /// A scene value the testbed cannot use.
    #[error("invalid `{field}`: {reason}")]
    Invalid {
        /// The field.
        field: String,
        /// Why.
        reason: String,
    },
    /// A platform could not be built or commanded.
    #[error("{platform} platform: {error}")]
    Platform {
        /// `target` or `chaser`.
        platform: &'static str,
        /// Why (not a `source`: a printed error chain would say it twice).
        error: StewartError,
    },
}

/// The outcome of [`Testbed::try_lock`]; `errors_mm[k]` is keypoint k's (A, B, C)
/// distance from its capture zone's centre, mm.
#[derive(Debug, Clone, PartialEq)]
pub enum LockResult {
    /// All three keypoints were in their zones: the gear is clamped to the gripper.
    Locked {
        /// Distances, mm.
        errors_mm: [f64; 3],
    },
    /// At least one keypoint was out; nothing was clamped.
    Missed {
        /// Distances, mm.
        errors_mm: [f64; 3],
        /// The keypoints that were out ([`KEYPOINT_NAMES`]: `front`, `rear_b`, `rear_c`)
        /// and their distances, mm.
        out: Vec<(&'static str, f64)>,
    },
}

/// The simulated testbed: one Rapier world with both platforms, the gear and the gripper.
pub struct Testbed {
    world: PhysicsWorld,
    target: StewartRig,
    chaser: StewartRig,
    target_cfg: TargetRig,
    chaser_cfg: ChaserConfig,
    timing: PhysicsTiming,
    time_s: f64,
    steps: u64,
    names: HashMap<ColliderHandle, ColliderInfo>,
    tires: [ColliderHandle; 4],
    cradles: [ColliderHandle; 3],
    zones: [ColliderHandle; 3],
    markers: [ColliderHandle; 3],
    /// Zone centres in the chaser top frame, mm.
    zone_centres_top_mm: [DVec3; 3],
    /// Keypoints in the target top frame, mm.
    keypoints_top_mm: [DVec3; 3],
    collector: Collector,
    lock: Option<ImpulseJointHandle>,
}

impl std::fmt::Debug for Testbed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Testbed")
            .field("time_s", &self.time_s)
            .field("steps", &self.steps)
            .field("locked", &self.lock.is_some())
            .finish_non_exhaustive()
    }
}

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

impl Testbed {
    /// Builds the testbed from `config` (a scene's `target`, `chaser`, `physics` and
    /// `gear` sections): the target at the gear's rest pose, the chaser at home. Errors
    /// name the field or the platform that could not be built.
    pub fn new(config: &WorldConfig) -> Result<Self, TestbedError> {
        Self::new_posed(config, None, None)
    }

    /// As [`Self::new`] with the gear at `gear` (O2 in O1) instead of its rest pose and
    /// the gripper at `chaser` (O3 in O1; its rotation from the home attitude) instead of
    /// home; each platform's motors hold it there. Used to place the
    /// testbed directly (datasets, stills) without flying it there. Errors as
    /// [`Self::new`], and name the platform whose pose is out of its stroke.
    pub fn new_posed(
        config: &WorldConfig,
        gear: Option<&GearPose>,
        chaser: Option<NavFromGripper>,
    ) -> Result<Self, TestbedError> {
        let target_cfg = config.target.clone();
        let chaser_cfg = config.chaser.clone();
        let physics = config.physics;
        let gains = physics.gains().map_err(|e| TestbedError::Invalid {
            field: e.field,
            reason: e.reason,
        })?;
        let timing = physics.timing();
        let gravity = DVec3::new(0.0, 0.0, GRAVITY_M_S2);
        let mut world = PhysicsWorld {
            gravity: gravity.as_vec3(),
            integration_parameters: timing.integration_parameters(),
            ..PhysicsWorld::default()
        };
        let rig_config = |group| RigConfig {
            gains,
            gravity_m_s2: gravity,
            colliders: true,
            collision_group: group,
            ..RigConfig::default()
        };
        let w = world_from_nav();
        let target_mount = RigMount {
            translation_mm: world_from_nav_mm(target_base(&target_cfg)),
            rotation: w,
        };
        let chaser_mount = RigMount {
            translation_mm: world_from_nav_mm(DVec3::from_array(chaser_cfg.base_position_mm)),
            rotation: (w * DQuat::from_mat3(&nav_from_chaser_base())).normalize(),
        };
        let gear_pose = gear.copied().unwrap_or_else(|| target_cfg.rest_pose());
        if !gear_pose.is_finite() {
            return Err(TestbedError::Invalid {
                field: "gear pose".into(),
                reason: "not finite".into(),
            });
        }
        let target = StewartRig::new_at(
            &target_cfg.platform,
            &rig_config(TARGET_GROUP),
            &target_mount,
            &target_platform_pose(&target_cfg, &gear_pose),
            &mut world.bodies,
            &mut world.colliders,
            &mut world.impulse_joints,
        )
        .map_err(|error| TestbedError::Platform {
            platform: "target",
            error,
        })?;
        let chaser_pose = match chaser {
            Some(g) if g.is_finite() => {
                chaser_platform_pose(&chaser_cfg, g.translation_mm, g.rotation)
            }
            Some(_) => {
                return Err(TestbedError::Invalid {
                    field: "chaser pose".into(),
                    reason: "not finite".into(),
                });
            }
            None => PlatformPose::HOME,
        };
        // The chaser's set points (every `controller.command_period_s`, paper II-B) are
        // interpolated to every physics step by its motion controller: each step's leg
        // change is clamped to the leg speed over one step.
        let chaser_rig = RigConfig {
            command_period_s: config.chaser_commanded.then_some(timing.dt_s),
            ..rig_config(CHASER_GROUP)
        };
        let chaser = StewartRig::new_at(
            &chaser_cfg.platform,
            &chaser_rig,
            &chaser_mount,
            &chaser_pose,
            &mut world.bodies,
            &mut world.colliders,
            &mut world.impulse_joints,
        )
        .map_err(|error| TestbedError::Platform {
            platform: "chaser",
            error,
        })?;

        let events = ActiveEvents::COLLISION_EVENTS | ActiveEvents::CONTACT_FORCE_EVENTS;
        let mut names = HashMap::new();
        for (rig, side, role) in [
            (&target, "target", ColliderRole::TargetPlatform),
            (&chaser, "chaser", ColliderRole::ChaserPlatform),
        ] {
            let two_body = rig.pistons().is_some();
            for (i, &h) in rig.colliders().iter().enumerate() {
                let part = match (i, two_body) {
                    (0, _) => "base".to_owned(),
                    (1, _) => "top".to_owned(),
                    (i, false) => format!("leg{}", i - 2),
                    (i, true) if i % 2 == 0 => format!("leg{}", (i - 2) / 2),
                    (i, true) => format!("piston{}", (i - 2) / 2),
                };
                if let Some(c) = world.colliders.get_mut(h) {
                    c.set_active_events(events);
                }
                names.insert(
                    h,
                    ColliderInfo {
                        name: format!("{side}.{part}"),
                        role,
                    },
                );
            }
        }

        // The gear, on the target top body: top frame = O2 frame moved up by gear_drop.
        let gear: &GearGeometry = &config.gear;
        let drop = DVec3::Z * target_cfg.gear_drop_mm;
        let r_tire = gear.tire_radius_mm;
        let tires: [ColliderHandle; 4] = std::array::from_fn(|i| {
            let centre = gear.tire_centres()[i] + drop;
            let c = crate::cylinder::cylinder_collider(
                (gear.tire_width_mm / 2.0 / MM_PER_M) as f32,
                (r_tire / MM_PER_M) as f32,
            )
            .translation(to_m(centre))
            .density(0.0)
            .collision_groups(groups(GEAR_GROUP, CHASER_GROUP | GRIPPER_GROUP))
            .active_events(events)
            .build();
            attach(
                &mut world,
                &mut names,
                c,
                target.top(),
                format!("target.tire.{}", TIRE_NAMES[i]),
                ColliderRole::Tire(i),
            )
        });
        let keypoints_top_mm: [DVec3; 3] = gear.keypoints().map(|k| k + drop);
        let markers: [ColliderHandle; 3] = std::array::from_fn(|k| {
            let c = ColliderBuilder::ball((MARKER_RADIUS_MM / MM_PER_M) as f32)
                .translation(to_m(keypoints_top_mm[k]))
                .density(0.0)
                .collision_groups(groups(MARKER_GROUP, ZONE_GROUP))
                .active_events(ActiveEvents::COLLISION_EVENTS)
                .build();
            attach(
                &mut world,
                &mut names,
                c,
                target.top(),
                format!("target.gear.keypoint_{}", CRADLE_LETTERS[k]),
                ColliderRole::Keypoint(k),
            )
        });

        // The gear's structure (belly, struts, axles), after the tires and markers so that
        // their handles, and everything that follows their order, stay as they were.
        for part in gear_parts::gear_structure(gear, target_cfg.gear_drop_mm, PLATE_THICKNESS_MM) {
            let (builder, rotation) = match part.shape {
                PartShape::Cylinder {
                    radius_mm,
                    half_length_mm,
                    along_y,
                } => (
                    crate::cylinder::cylinder_collider(
                        (half_length_mm / MM_PER_M) as f32,
                        (radius_mm / MM_PER_M) as f32,
                    ),
                    // Parry's cylinders are along y; a strut's is z.
                    if along_y {
                        Quat::IDENTITY
                    } else {
                        Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)
                    },
                ),
                PartShape::Cuboid { half_mm } => {
                    let h = (half_mm / MM_PER_M).as_vec3();
                    (ColliderBuilder::cuboid(h.x, h.y, h.z), Quat::IDENTITY)
                }
            };
            let c = builder
                .position(Pose::from_parts(to_m(part.centre_mm), rotation))
                .density(0.0)
                .collision_groups(groups(GEAR_GROUP, CHASER_GROUP | GRIPPER_GROUP))
                .active_events(events)
                .build();
            attach(
                &mut world,
                &mut names,
                c,
                target.top(),
                format!("target.gear.{}", part.name),
                ColliderRole::GearStructure(part.part),
            );
        }

        // The gripper, on the chaser top body: p_top = Rx(π)·p_O3 + (0, 0, height).
        let g = &chaser_cfg.gripper;
        let h_t = chaser_cfg.mechanism.h_t_mm;
        let o3_to_top = |p: DVec3| DVec3::new(p.x, -p.y, -p.z) + DVec3::Z * g.height_mm;
        // Where each keypoint sits when docked: h_t above O3 (−Z in O3's axes).
        let zone_centres_top_mm: [DVec3; 3] =
            gear.keypoints().map(|k| o3_to_top(k - DVec3::Z * h_t));
        let plate_top_mm: f64 = 10.0; // the rig's top-plate disc spans 0..10 mm of the top frame
        // V-groove cradles (module docs): faces at θ from the horizontal whose perpendicular
        // clearance to the docked tire is e·cos θ, so the tire meets them e (the capture
        // envelope) low; cheeks e beside the tires' sides.
        let e = g.capture_tolerance_mm;
        let theta = V_FACE_ANGLE_DEG.to_radians();
        let c_perp = e * theta.cos();
        let apex_depth = (r_tire + c_perp) / theta.cos();
        // Along each face: to the tangent point of the tire's clearance circle, and on.
        let face_len = (r_tire + c_perp) * theta.tan() + V_FACE_MARGIN_MM;
        let cradle_top = g.height_mm + h_t - apex_depth;
        let mut cradles = [ColliderHandle::invalid(); 3];
        let mut zones = [ColliderHandle::invalid(); 3];
        let gripper_groups = groups(GRIPPER_GROUP, TARGET_GROUP | GEAR_GROUP);
        for k in 0..3 {
            let centre = zone_centres_top_mm[k];
            let inner_half_y = if k == 0 {
                gear.front_tire_spacing_mm / 2.0 + gear.tire_width_mm / 2.0 + e
            } else {
                gear.tire_width_mm / 2.0 + e
            };
            let apex = DVec3::new(centre.x, centre.y, centre.z - apex_depth);
            let t = CRADLE_WALL_MM;
            // (part, centre, half extents, rotation about y then x) in the top frame.
            let mut parts: Vec<(&str, DVec3, DVec3, Quat)> = Vec::new();
            for (side, sign) in [("v_front", -1.0), ("v_rear", 1.0)] {
                // Up the face from the apex, and the face's normal toward the tire.
                let up = DVec3::new(sign * theta.cos(), 0.0, theta.sin());
                let normal = DVec3::new(-sign * theta.sin(), 0.0, theta.cos());
                let mid = apex + up * (face_len / 2.0) - normal * (t / 2.0);
                let angle = if sign < 0.0 { theta } else { -theta } as f32;
                parts.push((
                    side,
                    mid,
                    DVec3::new(face_len / 2.0, inner_half_y, t / 2.0),
                    Quat::from_rotation_y(angle),
                ));
            }
            // Cheeks beside the tires, from the apex up to the faces' top.
            let x_half = face_len * theta.cos() + t;
            let cheek_top = apex.z + face_len * theta.sin();
            for (side, sign) in [("cheek_left", -1.0), ("cheek_right", 1.0)] {
                let y = centre.y + sign * (inner_half_y + t / 2.0);
                let z0 = apex.z - t;
                parts.push((
                    side,
                    DVec3::new(centre.x, y, (z0 + cheek_top) / 2.0),
                    DVec3::new(x_half, t / 2.0, (cheek_top - z0) / 2.0),
                    Quat::IDENTITY,
                ));
            }
            // A pedestal from the plate up to under the apex.
            let bottom = plate_top_mm.min(apex.z - 4.0);
            parts.push((
                "pedestal",
                DVec3::new(centre.x, centre.y, (bottom + apex.z - 3.0) / 2.0),
                DVec3::new(10.0, inner_half_y, (apex.z - 3.0 - bottom) / 2.0),
                Quat::IDENTITY,
            ));
            for (i, (part, mid, half, rot)) in parts.into_iter().enumerate() {
                let half = half / MM_PER_M;
                let c = ColliderBuilder::cuboid(half.x as f32, half.y as f32, half.z as f32)
                    .position(Pose::from_parts(to_m(mid), rot))
                    .density(0.0)
                    .collision_groups(gripper_groups)
                    .active_events(events)
                    .build();
                let h = attach(
                    &mut world,
                    &mut names,
                    c,
                    chaser.top(),
                    format!("chaser.gripper.cradle_{}.{part}", CRADLE_LETTERS[k]),
                    ColliderRole::Cradle(k),
                );
                if i == 0 {
                    cradles[k] = h;
                }
            }
            let tol = (g.capture_tolerance_mm / MM_PER_M) as f32;
            let z = ColliderBuilder::cuboid(tol, tol, tol)
                .translation(to_m(centre))
                .sensor(true)
                .density(0.0)
                .collision_groups(groups(ZONE_GROUP, MARKER_GROUP))
                .active_events(ActiveEvents::COLLISION_EVENTS)
                .build();
            zones[k] = attach(
                &mut world,
                &mut names,
                z,
                chaser.top(),
                format!("chaser.gripper.zone_{}", CRADLE_LETTERS[k]),
                ColliderRole::Zone(k),
            );
        }

        // The mechanism (Fig. 8, `controller::guidance::plan`): O3 on its bottom plane, a
        // slab under the cradles, and a front wall toward the camera whose top edge is the
        // foremost point F, a_c from O3 at β0 (H_C = a_c·sin β0 above the bottom). F is
        // what the plan keeps out of the sight line to the rear tires; raised level, the
        // wall hides them.
        let m = &chaser_cfg.mechanism;
        let beta0 = m.beta0_deg.to_radians();
        let foremost_x = -m.a_c_mm * beta0.cos();
        let wall_top = g.height_mm + m.a_c_mm * beta0.sin();
        let rear_x = zone_centres_top_mm
            .iter()
            .map(|c| c.x)
            .fold(f64::MIN, f64::max)
            + 25.0;
        let half_y = gear.rear_track_mm / 2.0 + gear.tire_width_mm / 2.0 + 5.0;
        let slab_top = (g.height_mm + MECHANISM_SLAB_MM).min(cradle_top - 2.0);
        let parts = [
            // (name, x range, z range) in the top frame.
            ("mechanism", [foremost_x, rear_x], [g.height_mm, slab_top]),
            (
                "mechanism_front",
                [foremost_x, foremost_x + MECHANISM_WALL_MM],
                [g.height_mm, wall_top],
            ),
        ];
        for (part, [x0, x1], [z0, z1]) in parts {
            if !(x1 > x0 && z1 > z0) {
                continue;
            }
            let c = ColliderBuilder::cuboid(
                ((x1 - x0) / 2.0 / MM_PER_M) as f32,
                (half_y / MM_PER_M) as f32,
                ((z1 - z0) / 2.0 / MM_PER_M) as f32,
            )
            .translation(to_m(DVec3::new((x0 + x1) / 2.0, 0.0, (z0 + z1) / 2.0)))
            .density(0.0)
            .collision_groups(groups(GRIPPER_GROUP, TARGET_GROUP | GEAR_GROUP))
            .active_events(events)
            .build();
            attach(
                &mut world,
                &mut names,
                c,
                chaser.top(),
                format!("chaser.gripper.{part}"),
                ColliderRole::Mechanism,
            );
        }

        // The navigation camera's bracket (paper II-B: the camera is fixed at the front of
        // the chaser platform): a post from the chaser's base plane up to just under the
        // camera at O1, and a foot along the floor to the base plate's rim. Fixed with the
        // base; it collides with the gear only (never reached in a docking).
        let base_nav = DVec3::from_array(chaser_cfg.base_position_mm);
        let to_base = nav_from_chaser_base().transpose();
        let rim = chaser_cfg.platform.base_radius_mm + 20.0;
        let floor = base_nav.z;
        let mut bracket = vec![(
            "camera_post",
            DVec3::new(0.0, 0.0, (CAMERA_POST_TOP_MM + floor) / 2.0),
            DVec3::new(
                CAMERA_POST_HALF_MM,
                CAMERA_POST_HALF_MM,
                (floor - CAMERA_POST_TOP_MM) / 2.0,
            ),
            DVec3::X,
        )];
        let reach = base_nav.truncate().length() - rim + 10.0;
        if reach > CAMERA_POST_HALF_MM {
            let d = base_nav.truncate().normalize().extend(0.0);
            bracket.push((
                "camera_foot",
                d * (reach / 2.0) + DVec3::Z * (floor - 5.0),
                DVec3::new(reach / 2.0, CAMERA_POST_HALF_MM, 5.0),
                d,
            ));
        }
        for (part, centre_nav, half, x_dir) in bracket {
            if !(half.min_element() > 0.0 && centre_nav.is_finite()) {
                continue;
            }
            // The box's x along `x_dir` (horizontal), z along Z1; in the base frame.
            let rot_nav = DMat3::from_cols(x_dir, DVec3::Z.cross(x_dir), DVec3::Z);
            let rot = DQuat::from_mat3(&(to_base * rot_nav)).as_quat();
            let h = (half / MM_PER_M).as_vec3();
            let c = ColliderBuilder::cuboid(h.x, h.y, h.z)
                .position(Pose::from_parts(
                    to_m(to_base * (centre_nav - base_nav)),
                    rot,
                ))
                .density(0.0)
                .collision_groups(groups(CHASER_GROUP, GEAR_GROUP))
                .build();
            attach(
                &mut world,
                &mut names,
                c,
                chaser.base(),
                format!("chaser.{part}"),
                ColliderRole::CameraMount,
            );
        }

        let force_limit_n = chaser_cfg.gripper.contact_force_limit_n;
        Ok(Self {
            world,
            target,
            chaser,
            target_cfg,
            chaser_cfg,
            timing,
            time_s: 0.0,
            steps: 0,
            names,
            tires,
            cradles,
            zones,
            markers,
            zone_centres_top_mm,
            keypoints_top_mm,
            collector: Collector::with_force_limit(force_limit_n),
            lock: None,
        })
    }

    /// One physics step of `dt_s`; returns the step's classified events, sorted
    /// ([`crate::contacts`]).
    pub fn step(&mut self) -> Vec<ContactEvent> {
        self.world.step_with_events(&(), &self.collector);
        self.steps += 1;
        self.time_s = self.steps as f64 * self.timing.dt_s;
        self.collector.drain(
            self.time_s,
            &self.names,
            &self.zones,
            &self.markers,
            &self.world.narrow_phase,
        )
    }

    /// Commands the target platform so that the gear goes to `gear_pose` (O1).
    pub fn command_target(&mut self, gear_pose: &GearPose) -> Result<LegCommand, TestbedError> {
        let pose = target_platform_pose(&self.target_cfg, gear_pose);
        self.target
            .set_pose_target(&mut self.world.impulse_joints, &pose, None)
            .map_err(|error| TestbedError::Platform {
                platform: "target",
                error,
            })
    }

    /// [`Self::command_target`] for a gear moving at `rates` (d/dt of the pose's fields:
    /// X1, Y1, Z1 mm/s, then roll, pitch, yaw deg/s, as [`crate::motion::RealizedMotion::rates`]
    /// gives them): the legs' speeds (a central difference of the inverse kinematics over
    /// ±1 ms) go to the motors as feed-forward.
    pub fn command_target_moving(
        &mut self,
        gear_pose: &GearPose,
        rates: [f64; 6],
    ) -> Result<LegCommand, TestbedError> {
        const H_S: f64 = 1e-3;
        let shifted = |sign: f64| {
            let d = |k: usize| sign * rates[k] * H_S;
            let g = GearPose {
                position_mm: gear_pose.position_mm + DVec3::new(d(0), d(1), d(2)),
                roll_deg: gear_pose.roll_deg + d(3),
                pitch_deg: gear_pose.pitch_deg + d(4),
                yaw_deg: gear_pose.yaw_deg + d(5),
            };
            self.target
                .leg_lengths(&target_platform_pose(&self.target_cfg, &g))
        };
        let (plus, minus) = (shifted(1.0), shifted(-1.0));
        let velocity: [f64; 6] = std::array::from_fn(|leg| (plus[leg] - minus[leg]) / (2.0 * H_S));
        let pose = target_platform_pose(&self.target_cfg, gear_pose);
        self.target
            .set_pose_target(&mut self.world.impulse_joints, &pose, Some(velocity))
            .map_err(|error| TestbedError::Platform {
                platform: "target",
                error,
            })
    }

    /// Commands the chaser platform so that O3 goes to `o3_nav_mm` (O1, mm) with the
    /// gripper's axes turned by `rotation_nav` (gripper → O1; identity at home).
    pub fn command_chaser(
        &mut self,
        o3_nav_mm: DVec3,
        rotation_nav: DMat3,
    ) -> Result<LegCommand, TestbedError> {
        self.command_chaser_moving(o3_nav_mm, rotation_nav, None)
    }

    /// [`Self::command_chaser`] with the legs' speeds of the set point's motion (mm/s, the
    /// motion controller's velocity feed-forward; `None` is zero).
    pub fn command_chaser_moving(
        &mut self,
        o3_nav_mm: DVec3,
        rotation_nav: DMat3,
        leg_velocity_mm_s: Option<[f64; 6]>,
    ) -> Result<LegCommand, TestbedError> {
        let pose = chaser_platform_pose(&self.chaser_cfg, o3_nav_mm, rotation_nav);
        self.chaser
            .set_pose_target(&mut self.world.impulse_joints, &pose, leg_velocity_mm_s)
            .map_err(|error| TestbedError::Platform {
                platform: "chaser",
                error,
            })
    }

    /// The rotation O1 ← body frame and the body origin in O1 (mm).
    fn body_in_nav(&self, body: RigidBodyHandle) -> (DQuat, DVec3) {
        let b = &self.world.bodies[body];
        let w_inv = world_from_nav().inverse();
        (
            (w_inv * b.rotation().as_dquat()).normalize(),
            w_inv * to_mm(b.translation()),
        )
    }

    /// The gear's true pose (O2 in O1, from the target top body; ground truth).
    pub fn gear_pose(&self) -> GearPose {
        let (q, p) = self.body_in_nav(self.target.top());
        let (yaw, pitch, roll) = q.to_euler(EulerRot::ZYX);
        GearPose {
            position_mm: p + q * (DVec3::Z * self.target_cfg.gear_drop_mm),
            roll_deg: roll.to_degrees(),
            pitch_deg: pitch.to_degrees(),
            yaw_deg: yaw.to_degrees(),
        }
    }

    /// The gripper's true pose, O3 in O1 (ground truth).
    pub fn o3(&self) -> NavFromGripper {
        let (q, p) = self.body_in_nav(self.chaser.top());
        let o3 = p + q * (DVec3::Z * self.chaser_cfg.gripper.height_mm);
        let r = DMat3::from_quat(q) * DMat3::from_rotation_x(std::f64::consts::PI);
        NavFromGripper::new(r, o3)
    }

    /// The target platform and gear this testbed was built from.
    pub fn target_config(&self) -> &TargetRig {
        &self.target_cfg
    }

    /// The scene's chaser section this testbed was built from.
    pub fn chaser_config(&self) -> &ChaserConfig {
        &self.chaser_cfg
    }

    /// The chaser's own estimate of its gripper's pose (O3 in O1): its six
    /// leg encoders ([`StewartRig::measured_lengths`]) through the forward kinematics from
    /// `guess`. This is the chaser's own state, what its controller may use; `None` when
    /// the forward kinematics does not converge.
    pub fn chaser_encoder_o3(&self, guess: &PlatformPose) -> Option<NavFromGripper> {
        let lengths = self.chaser.measured_lengths(&self.world.bodies);
        let pose = self.chaser_cfg.platform.forward(&lengths, guess).ok()?;
        Some(crate::mount::chaser_o3_of(&self.chaser_cfg, &pose))
    }

    /// [`Self::chaser_encoder_o3`] with each leg's reading passed through `read` (the
    /// encoders' noise).
    pub fn chaser_encoder_o3_noisy(
        &self,
        guess: &PlatformPose,
        mut read: impl FnMut(f64) -> f64,
    ) -> Option<NavFromGripper> {
        let lengths = self
            .chaser
            .measured_lengths(&self.world.bodies)
            .map(&mut read);
        let pose = self.chaser_cfg.platform.forward(&lengths, guess).ok()?;
        Some(crate::mount::chaser_o3_of(&self.chaser_cfg, &pose))
    }

    /// O3 at the chaser's home pose (O1, mm).
    pub fn home_o3(&self) -> DVec3 {
        chaser_home_o3(&self.chaser_cfg)
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Physics steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The step.
    pub fn timing(&self) -> PhysicsTiming {
        self.timing
    }

    /// The Rapier world (bodies, colliders, joints; for renderers and logs).
    pub fn world(&self) -> &PhysicsWorld {
        &self.world
    }

    /// The target platform.
    pub fn target(&self) -> &StewartRig {
        &self.target
    }

    /// The chaser platform.
    pub fn chaser(&self) -> &StewartRig {
        &self.chaser
    }

    /// A collider's name and role (every collider of the testbed has one).
    pub fn collider_info(&self, h: ColliderHandle) -> Option<&ColliderInfo> {
        self.names.get(&h)
    }

    /// The four tire colliders (`TireId::ALL` order).
    pub fn tires(&self) -> [ColliderHandle; 4] {
        self.tires
    }

    /// The three cradle colliders (A, B, C).
    pub fn cradles(&self) -> [ColliderHandle; 3] {
        self.cradles
    }

    /// The three capture-zone sensors (A, B, C).
    pub fn zones(&self) -> [ColliderHandle; 3] {
        self.zones
    }

    /// Whether the gear is clamped to the gripper.
    pub fn is_locked(&self) -> bool {
        self.lock.is_some()
    }

    /// Each keypoint's (A, B, C) distance from its capture zone's centre, mm.
    pub fn keypoint_errors_mm(&self) -> [f64; 3] {
        let t = *self.world.bodies[self.target.top()].position();
        let c = *self.world.bodies[self.chaser.top()].position();
        std::array::from_fn(|k| {
            let kp = to_mm(t.transform_point(to_m(self.keypoints_top_mm[k])));
            let zc = to_mm(c.transform_point(to_m(self.zone_centres_top_mm[k])));
            kp.distance(zc)
        })
    }

    /// Microcontroller 2 (paper II-B): clamps the gear to the gripper when every keypoint
    /// is in its capture zone (sensor intersection and distance within
    /// `capture_tolerance_mm`); see the module docs. Already locked: `Locked` again.
    pub fn try_lock(&mut self) -> LockResult {
        let errors_mm = self.keypoint_errors_mm();
        let tol = self.chaser_cfg.gripper.capture_tolerance_mm;
        let out: Vec<(&'static str, f64)> = (0..3)
            .filter(|&k| {
                let sensed = self
                    .world
                    .narrow_phase
                    .intersection_pair(self.zones[k], self.markers[k])
                    .unwrap_or(false);
                !(sensed && errors_mm[k] <= tol)
            })
            .map(|k| (KEYPOINT_NAMES[k], errors_mm[k]))
            .collect();
        if self.lock.is_some() {
            return LockResult::Locked { errors_mm };
        }
        if !out.is_empty() {
            return LockResult::Missed { errors_mm, out };
        }
        // One fixed joint at O3, keeping the current relative pose.
        let t = *self.world.bodies[self.target.top()].position();
        let c = *self.world.bodies[self.chaser.top()].position();
        let o3_world = c * Pose::from_parts(
            to_m(DVec3::Z * self.chaser_cfg.gripper.height_mm),
            Quat::IDENTITY,
        );
        let joint = FixedJointBuilder::new()
            .local_frame1(t.inverse() * o3_world)
            .local_frame2(c.inverse() * o3_world)
            .contacts_enabled(false);
        self.lock = Some(self.world.impulse_joints.insert(
            self.target.top(),
            self.chaser.top(),
            joint,
            true,
        ));
        LockResult::Locked { errors_mm }
    }

    /// Every body's translation and rotation bits (f32), in handle order: for determinism
    /// checks.
    pub fn state_bits(&self) -> Vec<[u32; 7]> {
        let mut v: Vec<(RigidBodyHandle, [u32; 7])> = self
            .world
            .bodies
            .iter()
            .map(|(h, b)| {
                let t = b.translation();
                let q = *b.rotation();
                (
                    h,
                    [
                        t.x.to_bits(),
                        t.y.to_bits(),
                        t.z.to_bits(),
                        q.x.to_bits(),
                        q.y.to_bits(),
                        q.z.to_bits(),
                        q.w.to_bits(),
                    ],
                )
            })
            .collect();
        v.sort_by_key(|(h, _)| h.into_raw_parts());
        v.into_iter().map(|(_, b)| b).collect()
    }
}

#[cfg(test)]
mod tests;
