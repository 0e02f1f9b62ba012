//! The articulated Rapier model of one 6-6 Stewart platform (paper II, Fig. 2-4) and its
//! 1 mm step response. Paper II-B: "the measured overshoot of the 6-DOF platform when
//! moving 1 mm is 9.6%, and the measured settling time is 0.014 second"; the motor gains
//! here are tuned, by measurement with [`step_response`], to reproduce both, and
//! [`StepVerdict`] holds a measured response against them ([`PAPER_TOLERANCE`]: ±20 %).
//!
//! A real mechanism, not a teleported box: a fixed base body, six legs, a dynamic top
//! plate, all bodies awake for good (`can_sleep(false)`: a sleeping body ignores motor
//! changes). Every joint is a Rapier *impulse* joint (multibody legs were slower and
//! drifted in the prototype, DESIGN.md). Two leg models ([`LegModel`]):
//!
//! - [`LegModel::OneBody`] (the default): each leg is one body (the cylinder) with a
//!   spherical joint at its base joint; the top joint slides along the leg's axis
//!   (a generic joint locking the two translations across the leg, all rotations free)
//!   and that slide is the motorized degree of freedom. 7 dynamic bodies, 12 joints.
//! - [`LegModel::TwoBody`]: a cylinder body and a piston body joined by a motorized
//!   prismatic joint, spherical joints base↔cylinder and piston↔top. 13 bodies, 18 joints;
//!   it costs about twice as much per step for the same response (see below).
//!
//! Each leg's motor is [`MotorModel::ForceBased`], so the gains are physical (N/m,
//! N·s/m; the default acceleration-based model scales them by an effective mass). It is
//! driven toward the leg length that the inverse kinematics gives for the commanded pose
//! after [`StewartGeometry::check`] has clamped it to the stroke (and, with
//! [`RigConfig::command_period_s`], to the leg speed) and reported every clamp, with the
//! commanded motion's leg speeds as feed-forward. The leg joints also carry the stroke as
//! end stops ([`RigConfig::end_stops`]).
//!
//! STYLE: state in, scratch out. [`StewartRig`] remembers only handles, its geometry and
//! its last command; the caller owns the `RigidBodySet`, `ColliderSet`,
//! `ImpulseJointSet` and the pipeline, so the target and the chaser live in one world.
//!
//! # Units
//!
//! This module's API speaks the scene's units: millimetres and mm/s in f64, angles
//! through [`PlatformPose`]. Rapier's world unit is the **metre** (f32: 0.1 µm resolution
//! at 1 m, DESIGN.md), with kg, s, N. The conversion ([`MM_PER_M`]) happens only here, at
//! the edge: lengths are divided by 1000 going into Rapier and multiplied by 1000, in
//! f64, coming out.
//!
//! # Frames
//!
//! - **World**: Rapier's frame, metres, chosen by the caller (the testbed puts z up:
//!   gravity −9.81 m/s² along world −z).
//! - **Base frame** (the [`crate::stewart`] one: z toward the top plate) sits in
//!   the world at the [`RigMount`]: `p_world = mount.rotation · p_base +
//!   mount.translation_mm`. The chaser stands upright ([`RigMount::upright`]); the target
//!   hangs upside down, its base frame rotated 180° about x ([`RigMount::hanging`]), its
//!   top plate below its base.
//! - **Bodies**: the base body's frame is the base frame; the top body's frame is the top
//!   frame (origin at the top joint circle's centre). Each leg body's local +z runs along
//!   the leg; a cylinder body's origin is its base joint centre, a piston body's origin
//!   its top joint centre. The leg joint's anchors sit at the joint centres, so its
//!   coordinate (the top joint centre's offset from the base joint centre along the leg
//!   axis) *is* the leg length of [`StewartGeometry::leg_lengths`]: no offset between
//!   joint coordinate and leg length.
//!
//! # Time step
//!
//! [`PhysicsTiming::default`]: dt = 1 ms, one solver substep (Rapier's
//! `num_solver_iterations`), six Gauss-Seidel sweeps (`num_internal_pgs_iterations`).
//!
//! - The 14 ms settling of paper II-B bounds the step from above: with ζ ≈ 0.6 the loop
//!   rings at about 380 rad/s (a 16 ms period), so 1 ms steps sample it 16 times a
//!   period and place the 2 % settling time to a few per cent (the samples are
//!   interpolated), well inside the ±20 % tolerance. Commands (every 0.04 s, II-B) and
//!   the camera are far slower.
//! - The cost is per substep and per sweep, not per simulated time, and a substep costs
//!   far more than a sweep. Sweeps are what close the 12-joint loop: at 2 substeps of one
//!   sweep the static error that the gravity offset cannot remove is ~15 µm; at one
//!   substep a 250 N leg transient opens the joints by 0.05 mm with four sweeps, 0.02 mm
//!   with six (and a static error of ~1 µm), 0.008 mm with eight.
//! - Coarser solving softens the mechanism, so the gains are tuned for each timing, by
//!   measurement ([`step_response`], the ignored `tune` test).
//!
//! µs per 1 ms physics step of one platform holding home (`cargo test --release`, the
//! ignored `cost` test, this 2-core machine shared with other builds): one-body legs
//! 13.2 at 1 ms / 1 substep / 6 sweeps (15.6 with colliders, 19.0 with colliders and a new
//! pose and feed-forward every step), 11.7 at 1/4, 16.4 at 2 substeps / 2 sweeps, 26.0 at
//! 4 / 1; two-body legs 23.6, 20.5, 29.5 and 46.9. For the testbed's 20× real time with
//! two platforms, one must cost well under 25 µs per simulated millisecond: one-body
//! legs at one substep. Tuned gains (default geometry and [`RigConfig`], 1 mm z step,
//! 9.6 % / 14.0 ms; [`MotorGains::tuned`]):
//!
//! | leg model, dt / substeps / sweeps | k, N/m | c, N·s/m |
//! |---|---|---|
//! | one-body, 1 ms / 1 / 6 (default) | 171 400 | 338.4 |
//! | one-body, 1 ms / 2 / 2 | 163 200 | 392.7 |
//! | two-body, 1 ms / 4 / 1 | 209 100 | 556.4 |
//!
//! The ideal mass-spring-damper formula ([`MotorGains::for_step_response`]) gives
//! k ≈ 180 kN/m, c ≈ 450 N·s/m for the 3.9 kg that rides on the legs: the same order.
//! Sideways the same leg gains damp less (ζ scales with √Σ(u·d)², and the legs lean only
//! 25° from vertical): a 1 mm x step overshoots ~50 % and settles in ~0.12 s.
//!
//! # Gravity offset
//!
//! A position-controlled leg sags by `force / stiffness` under its static load (about
//! 0.05 mm here). [`StewartRig::set_pose_target`] adds to each motor's target the static
//! leg force that holds the top plate (and the pistons, and the legs' own weight moments)
//! at the commanded pose against [`RigConfig::gravity_m_s2`], divided by the stiffness;
//! the sag drops to about a micrometre (0.02 mm with the two-body legs at 4 substeps of
//! one sweep, whose solve does not converge). A zero `gravity_m_s2` turns it off.
//!
//! # Actuator force
//!
//! Each motor is saturated at [`RigConfig::max_force_n`] (250 N): the paper's 1 mm step
//! peaks at `k · 1 mm` ≈ 170 N and is untouched, while a 10 mm step no longer hits the
//! solver with a 1.7 kN impulse in one step (which opened the joints by 0.2 mm).

use glam::{DQuat, DVec3, Quat, Vec3};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, ColliderSet, GenericJointBuilder, Group, ImpulseJointHandle,
    ImpulseJointSet, IntegrationParameters, InteractionGroups, InteractionTestMode, JointAxesMask,
    JointAxis, MassProperties, MotorModel, PhysicsWorld, Pose, PrismaticJointBuilder,
    RigidBodyBuilder, RigidBodyHandle, RigidBodySet, SphericalJointBuilder,
};

use super::stewart::{
    LegCommand, LimitEvent, LimitKind, PlatformPose, StewartError, StewartGeometry, solve6,
};

/// Thickness of the top plate's collider, mm: it spans 0..this along the top body's z
/// (toward the payload).
pub const PLATE_THICKNESS_MM: f64 = 10.0;

/// Millimetres per metre: the scene speaks mm, Rapier m.
pub const MM_PER_M: f64 = 1000.0;

/// A base-frame point or vector in mm (f64) as a Rapier vector in m (f32).
fn to_m(v_mm: DVec3) -> Vec3 {
    (v_mm / MM_PER_M).as_vec3()
}

/// A Rapier vector in m (f32) in mm (f64).
fn to_mm(v_m: Vec3) -> DVec3 {
    v_m.as_dvec3() * MM_PER_M
}

/// Gains tuned with [`step_response`] to 9.6 % / 14.0 ms for the default geometry and
/// [`RigConfig`] masses: leg model, dt (µs), substeps, PGS sweeps, k (N/m), c (N·s/m).
const TUNED: [(LegModel, i64, usize, usize, f64, f64); 3] = [
    (LegModel::OneBody, 1000, 1, 6, 171_400.0, 338.4),
    (LegModel::OneBody, 1000, 2, 2, 163_200.0, 392.7),
    (LegModel::TwoBody, 1000, 4, 1, 209_100.0, 556.4),
];

/// Stiffness and damping of every leg's prismatic motor ([`MotorModel::ForceBased`]):
/// the motor's force is `k·(target − length) + c·(target speed − speed)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorGains {
    /// `k`, N/m.
    pub stiffness_n_per_m: f64,
    /// `c`, N·s/m.
    pub damping_n_s_per_m: f64,
}

impl Default for MotorGains {
    /// Tuned by [`step_response`] for the default geometry and [`RigConfig`]
    /// ([`LegModel::OneBody`]) at [`PhysicsTiming::default`] (dt 1 ms, 1 substep, 6
    /// sweeps): k = 171.4 kN/m, c = 338.4 N·s/m; a 1 mm z step overshoots 9.6 % and
    /// settles in 14.0 ms (paper II-B). Other timings and leg models need other gains
    /// ([`Self::tuned`]).
    fn default() -> Self {
        Self {
            stiffness_n_per_m: TUNED[0].4,
            damping_n_s_per_m: TUNED[0].5,
        }
    }
}

impl MotorGains {
    /// The gains tuned (module docs) for the default geometry and masses with `leg_model`
    /// at `timing`, where one was tuned; `None` elsewhere (tune with [`step_response`]
    /// and the ignored `tune` test).
    pub fn tuned(leg_model: LegModel, timing: PhysicsTiming) -> Option<Self> {
        let dt_us = (timing.dt_s * 1e6).round() as i64;
        let key = (leg_model, dt_us, timing.substeps, timing.pgs_iterations);
        let (k, c) = TUNED
            .iter()
            .find(|(m, dt, sub, pgs, _, _)| (*m, *dt, *sub, *pgs) == key)
            .map(|t| (t.4, t.5))?;
        Some(Self {
            stiffness_n_per_m: k,
            damping_n_s_per_m: c,
        })
    }

    /// The damping ratio ζ of a second-order system whose step overshoots by
    /// `overshoot_pct` (%): `ζ = −ln(M) / √(π² + ln²M)`, `M = overshoot_pct / 100`
    /// (9.6 % gives 0.598).
    pub fn damping_ratio_for_overshoot(overshoot_pct: f64) -> f64 {
        let l = (overshoot_pct / 100.0).ln();
        -l / (std::f64::consts::PI.powi(2) + l * l).sqrt()
    }

    /// The ideal mass-spring-damper gains (DESIGN.md) for a platform of `moving_mass_kg`
    /// whose six legs all have the vertical direction cosine `u_z`, for a vertical natural
    /// frequency `omega_n` (rad/s) and damping ratio `zeta`:
    /// `k = m·ωn² / (6·u_z²)`, `c = 2ζ·ωn·m / (6·u_z²)`. A first guess: coarse solving
    /// softens the mechanism, so confirm with [`step_response`].
    pub fn second_order(moving_mass_kg: f64, u_z: f64, omega_n: f64, zeta: f64) -> Self {
        let d = 6.0 * u_z * u_z;
        Self {
            stiffness_n_per_m: moving_mass_kg * omega_n * omega_n / d,
            damping_n_s_per_m: 2.0 * zeta * omega_n * moving_mass_kg / d,
        }
    }

    /// [`Self::second_order`] for a step response with `overshoot_pct` (%) and a 2 %
    /// settling time `settling_s`, taking `ωn = 4 / (ζ·t_s)`.
    pub fn for_step_response(
        moving_mass_kg: f64,
        u_z: f64,
        overshoot_pct: f64,
        settling_s: f64,
    ) -> Self {
        let zeta = Self::damping_ratio_for_overshoot(overshoot_pct);
        Self::second_order(moving_mass_kg, u_z, 4.0 / (zeta * settling_s), zeta)
    }
}

/// The physics step: `dt_s` per `PhysicsPipeline::step`, split into `substeps` solver
/// substeps (Rapier's `IntegrationParameters::num_solver_iterations`), each running
/// `pgs_iterations` Gauss-Seidel sweeps over the constraints
/// (`num_internal_pgs_iterations`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicsTiming {
    /// Step length, s.
    pub dt_s: f64,
    /// Solver substeps per step.
    pub substeps: usize,
    /// Gauss-Seidel sweeps per substep.
    pub pgs_iterations: usize,
}

impl Default for PhysicsTiming {
    /// 1 ms, 1 substep, 6 sweeps (see the module docs for why).
    fn default() -> Self {
        Self {
            dt_s: 1e-3,
            substeps: 1,
            pgs_iterations: 6,
        }
    }
}

/// Contact prediction distance, m. Rapier's default (0.02 m, for metre-sized bodies)
/// made the gripper's front wall push on a tire 9 mm away at 100 mm/s (measured in the
/// docking test): 2 mm suits this millimetre-scale testbed, whose closing speeds stay below
/// 0.5 m/s (0.5 mm a step).
pub const PREDICTION_DISTANCE_M: f32 = 0.002;

impl PhysicsTiming {
    /// Rapier's integration parameters for this timing, with a contact prediction
    /// distance of [`PREDICTION_DISTANCE_M`] (everything else at its default).
    pub fn integration_parameters(&self) -> IntegrationParameters {
        IntegrationParameters {
            dt: self.dt_s as f32,
            num_solver_iterations: self.substeps.max(1),
            num_internal_pgs_iterations: self.pgs_iterations.max(1),
            normalized_prediction_distance: PREDICTION_DISTANCE_M,
            ..IntegrationParameters::default()
        }
    }
}

/// Where a platform's base frame sits in the world: `p_world = rotation · p_base +
/// translation_mm` (mm; the rotation a unit quaternion).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigMount {
    /// The base frame's origin in the world, mm.
    pub translation_mm: DVec3,
    /// The base frame's attitude in the world.
    pub rotation: DQuat,
}

impl Default for RigMount {
    fn default() -> Self {
        Self::upright(DVec3::ZERO)
    }
}

impl RigMount {
    /// Standing on the floor: base z along world z.
    pub fn upright(translation_mm: DVec3) -> Self {
        Self {
            translation_mm,
            rotation: DQuat::IDENTITY,
        }
    }

    /// Hanging upside down (the target platform): the base frame rotated 180° about the
    /// world x axis, so base z points down and the top plate hangs below the base.
    pub fn hanging(translation_mm: DVec3) -> Self {
        Self {
            translation_mm,
            rotation: DQuat::from_rotation_x(std::f64::consts::PI),
        }
    }

    /// A base-frame point (mm) in the world (mm).
    pub fn to_world(&self, p_base_mm: DVec3) -> DVec3 {
        self.rotation * p_base_mm + self.translation_mm
    }

    /// A world point (mm) in the base frame (mm).
    pub fn to_base(&self, p_world_mm: DVec3) -> DVec3 {
        self.rotation.inverse() * (p_world_mm - self.translation_mm)
    }

    /// `Ok` when the translation is finite and the rotation a unit quaternion.
    pub fn validate(&self) -> Result<(), StewartError> {
        if !self.translation_mm.is_finite() || !self.rotation.is_finite() {
            return Err(StewartError::NonFinite {
                input: "mount".to_owned(),
            });
        }
        let norm = self.rotation.length();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(StewartError::InvalidInput {
                input: "mount.rotation".to_owned(),
                reason: format!("must be a unit quaternion, its length is {norm}"),
            });
        }
        Ok(())
    }

    /// A base-frame pose (point mm, rotation) as a Rapier pose in the world (m).
    fn pose_m(&self, p_base_mm: DVec3, rotation_base: DQuat) -> Pose {
        Pose::from_parts(
            to_m(self.to_world(p_base_mm)),
            (self.rotation * rotation_base).normalize().as_quat(),
        )
    }
}

/// The rig's physical make-up besides the joint layout: masses, leg bodies, colliders,
/// motor gains, and the gravity its legs compensate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigConfig {
    /// The top plate's mass, kg (payloads such as the gripper come later as their own
    /// bodies or colliders).
    pub top_mass_kg: f64,
    /// The top plate's principal moments of inertia about its centre of mass along the
    /// top frame's axes, kg·m².
    pub top_inertia_kg_m2: DVec3,
    /// The top plate's centre of mass in the top frame, mm.
    pub top_com_mm: DVec3,
    /// Each cylinder (the leg's outer tube, hinged at the base), kg.
    pub cylinder_mass_kg: f64,
    /// Each cylinder's length from the base joint centre along the leg, mm (its centre of
    /// mass at half of it).
    pub cylinder_length_mm: f64,
    /// Each cylinder's radius, mm (inertia and collider).
    pub cylinder_radius_mm: f64,
    /// Each piston (the leg's rod, hinged at the top plate), kg.
    pub piston_mass_kg: f64,
    /// Each piston's length from the top joint centre back along the leg, mm (centre of
    /// mass at half of it).
    pub piston_length_mm: f64,
    /// Each piston's radius, mm.
    pub piston_radius_mm: f64,
    /// How each leg is built.
    pub leg_model: LegModel,
    /// Give the leg joints hard limits at the stroke ends (end stops), besides the
    /// command clamp.
    pub end_stops: bool,
    /// The leg motors' gains.
    pub gains: MotorGains,
    /// The most force a leg's motor exerts, N (an actuator's saturation). It bounds the
    /// transient of a large step (and the joint gaps it opens in the solver); the paper's
    /// 1 mm step peaks at `k · 1 mm` ≈ 175 N, below the default.
    pub max_force_n: f64,
    /// World gravity (m/s²) that the gravity offset of each leg compensates; zero turns
    /// the offset off. It should match the pipeline's gravity.
    pub gravity_m_s2: DVec3,
    /// When set, [`StewartRig::set_pose_target`] also clamps each leg to
    /// `max_leg_speed_mm_s · command_period_s` from the previous command (paper II-B
    /// commands every 0.04 s); `None` clamps to the stroke only.
    pub command_period_s: Option<f64>,
    /// Build colliders (base and top plates, cylinders, and with [`LegModel::TwoBody`] the
    /// pistons) for rendering and for contacts with other objects. They have zero density
    /// (the masses above are the bodies' masses) and never collide with each other. A
    /// one-body leg has no piston body to carry a collider: a renderer draws the rod from
    /// the cylinder to the top joint.
    pub colliders: bool,
    /// The collision group of this rig's colliders: members of it, colliding with every
    /// group but it.
    pub collision_group: Group,
}

impl Default for RigConfig {
    /// A desktop platform with a moving mass of a few kg, like the prototype's: a 3 kg top
    /// plate (a disc of 200 mm radius, 10 mm thick), 0.4 kg cylinders of 200 mm, 0.15 kg
    /// pistons of 200 mm; one-body legs with end stops; the default gains; 250 N per leg;
    /// gravity −9.81 m/s² along world z; no speed clamp; colliders in group 1.
    fn default() -> Self {
        let (m, r, h) = (3.0, 0.2, 0.01);
        let ixy = m * (3.0 * r * r + h * h) / 12.0;
        Self {
            top_mass_kg: m,
            top_inertia_kg_m2: DVec3::new(ixy, ixy, m * r * r / 2.0),
            top_com_mm: DVec3::ZERO,
            cylinder_mass_kg: 0.4,
            cylinder_length_mm: 200.0,
            cylinder_radius_mm: 16.0,
            piston_mass_kg: 0.15,
            piston_length_mm: 200.0,
            piston_radius_mm: 8.0,
            leg_model: LegModel::OneBody,
            end_stops: true,
            gains: MotorGains::default(),
            max_force_n: 250.0,
            gravity_m_s2: DVec3::new(0.0, 0.0, -9.81),
            command_period_s: None,
            colliders: true,
            collision_group: Group::GROUP_1,
        }
    }
}

impl RigConfig {
    /// Checks that every mass, inertia, length, radius, gain, force and period is finite
    /// and positive (the damping may be zero) and the gravity finite; errors name the
    /// field.
    pub fn validate(&self) -> Result<(), StewartError> {
        let invalid = |name: &str, reason: String| StewartError::InvalidInput {
            input: format!("rig.{name}"),
            reason,
        };
        let i = self.top_inertia_kg_m2;
        let positive = [
            ("top_mass_kg", self.top_mass_kg),
            ("top_inertia_kg_m2.x", i.x),
            ("top_inertia_kg_m2.y", i.y),
            ("top_inertia_kg_m2.z", i.z),
            ("cylinder_mass_kg", self.cylinder_mass_kg),
            ("cylinder_length_mm", self.cylinder_length_mm),
            ("cylinder_radius_mm", self.cylinder_radius_mm),
            ("piston_mass_kg", self.piston_mass_kg),
            ("piston_length_mm", self.piston_length_mm),
            ("piston_radius_mm", self.piston_radius_mm),
            ("gains.stiffness_n_per_m", self.gains.stiffness_n_per_m),
            ("max_force_n", self.max_force_n),
            (
                "command_period_s",
                self.command_period_s.unwrap_or(f64::MIN_POSITIVE),
            ),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    name,
                    format!("must be finite and positive, got {v}"),
                ));
            }
        }
        let c = self.gains.damping_n_s_per_m;
        if !(c.is_finite() && c >= 0.0) {
            return Err(invalid(
                "gains.damping_n_s_per_m",
                format!("must be finite and not negative, got {c}"),
            ));
        }
        if !self.top_com_mm.is_finite() {
            return Err(invalid("top_com_mm", "must be finite".to_owned()));
        }
        if !self.gravity_m_s2.is_finite() {
            return Err(invalid("gravity_m_s2", "must be finite".to_owned()));
        }
        Ok(())
    }
}

/// How a leg is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegModel {
    /// A cylinder body (spherical joint at the base) and a piston body (spherical joint at
    /// the top plate) joined by a motorized prismatic joint: 13 bodies, 18 joints.
    TwoBody,
    /// One leg body (the cylinder; spherical joint at the base) whose axis the top joint
    /// slides along: a generic joint that keeps the top joint centre on the leg axis
    /// (two locked translations), motorized along it, all rotations free. The pistons'
    /// mass rides on the top plate. 7 bodies, 12 joints.
    OneBody,
}

/// Mass properties of a rod of `mass_kg`, `length_mm`, `radius_mm` along local z, its
/// centre of mass at `com_z_mm` on the axis.
fn rod_mass(mass_kg: f64, length_mm: f64, radius_mm: f64, com_z_mm: f64) -> MassProperties {
    let (l, r) = (length_mm / MM_PER_M, radius_mm / MM_PER_M);
    let perp = mass_kg * (3.0 * r * r + l * l) / 12.0;
    let axial = mass_kg * r * r / 2.0;
    MassProperties::new(
        Vec3::new(0.0, 0.0, (com_z_mm / MM_PER_M) as f32),
        mass_kg as f32,
        DVec3::new(perp, perp, axial).as_vec3(),
    )
}

/// One articulated Stewart platform in a caller's Rapier sets: handles, geometry and the
/// last command. See the module docs for frames and units.
#[derive(Debug, Clone)]
pub struct StewartRig {
    geometry: StewartGeometry,
    config: RigConfig,
    mount: RigMount,
    base: RigidBodyHandle,
    top: RigidBodyHandle,
    cylinders: [RigidBodyHandle; 6],
    pistons: [RigidBodyHandle; 6],
    base_joints: [ImpulseJointHandle; 6],
    leg_joints: [ImpulseJointHandle; 6],
    top_joints: [ImpulseJointHandle; 6],
    colliders: Vec<ColliderHandle>,
    /// Base joint centres, base frame, mm.
    base_points_mm: [DVec3; 6],
    /// Top joint centres, top frame, mm.
    top_points_mm: [DVec3; 6],
    /// The last commanded leg lengths (after clamps), mm.
    last_lengths_mm: [f64; 6],
}

impl StewartRig {
    /// Builds the platform at its home pose; see [`Self::new_at`].
    pub fn new(
        geometry: &StewartGeometry,
        config: &RigConfig,
        mount: &RigMount,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
        joints: &mut ImpulseJointSet,
    ) -> Result<Self, StewartError> {
        Self::new_at(
            geometry,
            config,
            mount,
            &PlatformPose::HOME,
            bodies,
            colliders,
            joints,
        )
    }

    /// Builds the platform with its top plate at `pose` (which must be inside the stroke)
    /// and its motors holding it there: the base (fixed), six cylinders, with
    /// [`LegModel::TwoBody`] six pistons, and the top plate (dynamic, never sleeping);
    /// 12 or 18 impulse joints; with [`RigConfig::colliders`], 8 or 14 colliders. Errors
    /// (before anything is inserted) on an invalid geometry, configuration or mount, or a
    /// pose out of stroke.
    pub fn new_at(
        geometry: &StewartGeometry,
        config: &RigConfig,
        mount: &RigMount,
        pose: &PlatformPose,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
        joints: &mut ImpulseJointSet,
    ) -> Result<Self, StewartError> {
        geometry.validate("")?;
        config.validate()?;
        mount.validate()?;
        geometry.reachable(pose)?;
        let base_points_mm = geometry.base_joints();
        let top_points_mm = geometry.top_joints();
        let top_in_base = geometry.top_joints_in_base(pose);
        let groups = InteractionGroups::new(
            config.collision_group,
            !config.collision_group,
            InteractionTestMode::And,
        );
        let mut collider_handles = Vec::new();
        // A disc collider of `radius_mm`, `thickness_mm` whose axis is the body's z,
        // centred at `z_mm` on it.
        let disc = |radius_mm: f64, thickness_mm: f64, z_mm: f64| {
            ColliderBuilder::cylinder(
                (thickness_mm / 2.0 / MM_PER_M) as f32,
                (radius_mm / MM_PER_M) as f32,
            )
            .position(Pose::from_parts(
                Vec3::new(0.0, 0.0, (z_mm / MM_PER_M) as f32),
                Quat::from_rotation_x(std::f32::consts::FRAC_PI_2),
            ))
            .density(0.0)
            .collision_groups(groups)
            .build()
        };

        let base = bodies.insert(
            RigidBodyBuilder::fixed()
                .pose(mount.pose_m(DVec3::ZERO, DQuat::IDENTITY))
                .can_sleep(false),
        );
        let top_mprops = match config.leg_model {
            LegModel::TwoBody => MassProperties::new(
                to_m(config.top_com_mm),
                config.top_mass_kg as f32,
                config.top_inertia_kg_m2.as_vec3(),
            ),
            LegModel::OneBody => {
                // The six pistons ride on the plate, lumped at the top joints.
                let mp = config.piston_mass_kg;
                let rho = geometry.top_radius_mm / MM_PER_M;
                let m = config.top_mass_kg + 6.0 * mp;
                let com = config.top_com_mm * (config.top_mass_kg / m);
                let extra = DVec3::new(3.0, 3.0, 6.0) * mp * rho * rho;
                MassProperties::new(
                    to_m(com),
                    m as f32,
                    (config.top_inertia_kg_m2 + extra).as_vec3(),
                )
            }
        };
        let top = bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(mount.pose_m(
                    DVec3::Z * geometry.home_height_mm + pose.translation_mm,
                    pose.rotation,
                ))
                .additional_mass_properties(top_mprops)
                .can_sleep(false),
        );
        if config.colliders {
            collider_handles.push(colliders.insert_with_parent(
                disc(geometry.base_radius_mm + 20.0, 10.0, -5.0),
                base,
                bodies,
            ));
            collider_handles.push(colliders.insert_with_parent(
                disc(
                    geometry.top_radius_mm + 20.0,
                    PLATE_THICKNESS_MM,
                    PLATE_THICKNESS_MM / 2.0,
                ),
                top,
                bodies,
            ));
        }

        let lengths = geometry.leg_lengths(pose);
        let (k, c) = (
            config.gains.stiffness_n_per_m as f32,
            config.gains.damping_n_s_per_m as f32,
        );
        let stroke = [
            (geometry.min_length_mm / MM_PER_M) as f32,
            (geometry.max_length_mm / MM_PER_M) as f32,
        ];
        let mut cylinders = [base; 6];
        let mut pistons = [base; 6];
        let mut base_joints = Vec::with_capacity(6);
        let mut leg_joints = Vec::with_capacity(6);
        let mut top_joints = Vec::with_capacity(6);
        for leg in 0..6 {
            let (b, t) = (base_points_mm[leg], top_in_base[leg]);
            let leg_rotation = DQuat::from_rotation_arc(DVec3::Z, (t - b).normalize());
            let cylinder = bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(mount.pose_m(b, leg_rotation))
                    .additional_mass_properties(rod_mass(
                        config.cylinder_mass_kg,
                        config.cylinder_length_mm,
                        config.cylinder_radius_mm,
                        config.cylinder_length_mm / 2.0,
                    ))
                    .can_sleep(false),
            );
            cylinders[leg] = cylinder;
            if config.colliders {
                collider_handles.push(colliders.insert_with_parent(
                    disc(
                        config.cylinder_radius_mm,
                        config.cylinder_length_mm,
                        config.cylinder_length_mm / 2.0,
                    ),
                    cylinder,
                    bodies,
                ));
            }
            base_joints.push(
                joints.insert(
                    base,
                    cylinder,
                    SphericalJointBuilder::new()
                        .local_anchor1(to_m(b))
                        .local_anchor2(Vec3::ZERO)
                        .contacts_enabled(false),
                    true,
                ),
            );
            let target = (lengths[leg] / MM_PER_M) as f32;
            match config.leg_model {
                LegModel::TwoBody => {
                    let piston = bodies.insert(
                        RigidBodyBuilder::dynamic()
                            .pose(mount.pose_m(t, leg_rotation))
                            .additional_mass_properties(rod_mass(
                                config.piston_mass_kg,
                                config.piston_length_mm,
                                config.piston_radius_mm,
                                -config.piston_length_mm / 2.0,
                            ))
                            .can_sleep(false),
                    );
                    pistons[leg] = piston;
                    if config.colliders {
                        collider_handles.push(colliders.insert_with_parent(
                            disc(
                                config.piston_radius_mm,
                                config.piston_length_mm,
                                -config.piston_length_mm / 2.0,
                            ),
                            piston,
                            bodies,
                        ));
                    }
                    // Both anchors at the body origins (the joint centres): the joint
                    // coordinate is the leg length.
                    let mut prismatic = PrismaticJointBuilder::new(Vec3::Z)
                        .local_anchor1(Vec3::ZERO)
                        .local_anchor2(Vec3::ZERO)
                        .set_motor(target, 0.0, k, c)
                        .contacts_enabled(false)
                        .build();
                    prismatic
                        .data
                        .set_motor_model(JointAxis::LinX, MotorModel::ForceBased);
                    if config.end_stops {
                        prismatic.data.set_limits(JointAxis::LinX, stroke);
                    }
                    leg_joints.push(joints.insert(cylinder, piston, prismatic, true));
                    top_joints.push(
                        joints.insert(
                            piston,
                            top,
                            SphericalJointBuilder::new()
                                .local_anchor1(Vec3::ZERO)
                                .local_anchor2(to_m(top_points_mm[leg]))
                                .contacts_enabled(false),
                            true,
                        ),
                    );
                }
                LegModel::OneBody => {
                    // Frame 1 at the base joint centre, its x along the leg; frame 2 at
                    // the top joint centre. Locking frame 1's y and z keeps the top joint
                    // on the leg axis; the x offset is the leg length.
                    let axis_top = (pose.rotation.inverse() * leg_rotation * DVec3::Z).as_vec3();
                    let mut slide =
                        GenericJointBuilder::new(JointAxesMask::LIN_Y | JointAxesMask::LIN_Z)
                            .local_axis1(Vec3::Z)
                            .local_axis2(axis_top)
                            .local_anchor1(Vec3::ZERO)
                            .local_anchor2(to_m(top_points_mm[leg]))
                            .motor_model(JointAxis::LinX, MotorModel::ForceBased)
                            .set_motor(JointAxis::LinX, target, 0.0, k, c)
                            .contacts_enabled(false)
                            .build();
                    if config.end_stops {
                        slide.set_limits(JointAxis::LinX, stroke);
                    }
                    let handle = joints.insert(cylinder, top, slide, true);
                    leg_joints.push(handle);
                    top_joints.push(handle);
                }
            }
        }
        let handles = |v: Vec<ImpulseJointHandle>| -> [ImpulseJointHandle; 6] {
            std::array::from_fn(|i| v[i])
        };
        let mut rig = Self {
            geometry: *geometry,
            config: *config,
            mount: *mount,
            base,
            top,
            cylinders,
            pistons,
            base_joints: handles(base_joints),
            leg_joints: handles(leg_joints),
            top_joints: handles(top_joints),
            colliders: collider_handles,
            base_points_mm,
            top_points_mm,
            last_lengths_mm: lengths,
        };
        rig.set_pose_target(joints, pose, None)?;
        Ok(rig)
    }

    /// Commands the top plate to `target`: inverse kinematics, then
    /// [`StewartGeometry::check`] (stroke, and leg speed when
    /// [`RigConfig::command_period_s`] is set, from the previous command), then each leg's
    /// motor target = commanded length + gravity offset, with `leg_velocity_mm_s` (the
    /// inverse-kinematics leg speeds of the commanded motion, mm/s) as the motors' target
    /// velocity (feed-forward; `None` is zero). A leg whose length was clamped gets no
    /// feed-forward; a feed-forward faster than the leg speed limit is clamped to it and
    /// reported as a [`LimitKind::Speed`] event of that leg. Returns the command with every
    /// clamp; on an error (a NaN pose, a non-unit quaternion) no motor is touched.
    pub fn set_pose_target(
        &mut self,
        joints: &mut ImpulseJointSet,
        target: &PlatformPose,
        leg_velocity_mm_s: Option<[f64; 6]>,
    ) -> Result<LegCommand, StewartError> {
        let mut cmd = match self.config.command_period_s {
            Some(period) => self
                .geometry
                .check(target, Some(&self.last_lengths_mm), period)?,
            None => self.geometry.check(target, None, 0.0)?,
        };
        if let Some(v) = &leg_velocity_mm_s
            && let Some(leg) = v.iter().position(|x| !x.is_finite())
        {
            return Err(StewartError::NonFinite {
                input: format!("leg_velocity_mm_s[{leg}]"),
            });
        }
        let limit = self.geometry.max_leg_speed_mm_s;
        let mut velocity = leg_velocity_mm_s.unwrap_or([0.0; 6]);
        for (leg, v) in velocity.iter_mut().enumerate() {
            if cmd.events.iter().any(|e| e.leg == leg) {
                *v = 0.0;
            } else if v.abs() > limit {
                cmd.events.push(LimitEvent {
                    leg,
                    kind: LimitKind::Speed {
                        requested_mm_s: *v,
                        limit_mm_s: limit,
                    },
                });
                *v = limit.copysign(*v);
            }
        }
        // By leg, each leg's own clamps in the order they were applied.
        cmd.events.sort_by_key(|e| e.leg);
        let forces = self.static_leg_forces_n(target);
        let gains = self.config.gains;
        for leg in 0..6 {
            let offset_mm = forces[leg] / gains.stiffness_n_per_m * MM_PER_M;
            // The bodies never sleep: nothing to wake.
            if let Some(joint) = joints.get_mut(self.leg_joints[leg], false) {
                joint
                    .data
                    .set_motor_model(JointAxis::LinX, MotorModel::ForceBased)
                    .set_motor_max_force(JointAxis::LinX, self.config.max_force_n as f32)
                    .set_motor(
                        JointAxis::LinX,
                        ((cmd.lengths_mm[leg] + offset_mm) / MM_PER_M) as f32,
                        (velocity[leg] / MM_PER_M) as f32,
                        gains.stiffness_n_per_m as f32,
                        gains.damping_n_s_per_m as f32,
                    );
            }
        }
        self.last_lengths_mm = cmd.lengths_mm;
        Ok(cmd)
    }

    /// The force (N, positive pushing the legs apart) each leg's motor must exert to hold
    /// the platform still at `pose` against [`RigConfig::gravity_m_s2`]: the top plate's
    /// weight and the legs' weight moments about their base joints carried by the six leg
    /// forces (the static wrench balance through the transposed leg Jacobian), plus each
    /// piston's own weight along its leg. Zeros at a singular pose.
    fn static_leg_forces_n(&self, pose: &PlatformPose) -> [f64; 6] {
        let g = self.mount.rotation.inverse() * self.config.gravity_m_s2;
        if g == DVec3::ZERO {
            return [0.0; 6];
        }
        let c = &self.config;
        let top_in_base = self.geometry.top_joints_in_base(pose);
        let origin = DVec3::Z * self.geometry.home_height_mm + pose.translation_mm;
        let rho = self.geometry.top_radius_mm / MM_PER_M;
        // Forces on the top plate that are not the legs' axial forces, and their moment
        // about the top frame's origin (m, N, N·m).
        let (piston_mass, plate_mass) = match c.leg_model {
            LegModel::TwoBody => (c.piston_mass_kg, c.top_mass_kg),
            LegModel::OneBody => (0.0, c.top_mass_kg + 6.0 * c.piston_mass_kg),
        };
        let weight = g * plate_mass;
        let mut force = weight;
        let mut moment = ((pose.rotation * c.top_com_mm) / MM_PER_M).cross(g * c.top_mass_kg);
        let mut columns = [[0.0; 6]; 6];
        let mut piston_axial = [0.0; 6];
        for leg in 0..6 {
            let d = (top_in_base[leg] - self.base_points_mm[leg]) / MM_PER_M;
            let length = d.length();
            let u = d / length;
            let r = (top_in_base[leg] - origin) / MM_PER_M;
            // The legs' weight moment about the base joint; the top joint takes the
            // lateral force (u × τ)/L from the leg, and the plate the opposite.
            let tau = (u * (c.cylinder_length_mm / 2.0 / MM_PER_M)).cross(g * c.cylinder_mass_kg)
                + (u * (length - c.piston_length_mm / 2.0 / MM_PER_M)).cross(g * c.piston_mass_kg);
            let lateral = -u.cross(tau) / length;
            force += lateral;
            moment += r.cross(lateral);
            let m = r.cross(u) / rho;
            columns[leg] = [u.x, u.y, u.z, m.x, m.y, m.z];
            piston_axial[leg] = -piston_mass * g.dot(u);
        }
        let a: [[f64; 6]; 6] =
            std::array::from_fn(|row| std::array::from_fn(|leg| columns[leg][row]));
        let rhs = [
            -force.x,
            -force.y,
            -force.z,
            -moment.x / rho,
            -moment.y / rho,
            -moment.z / rho,
        ];
        match solve6(a, rhs) {
            Ok(f) => std::array::from_fn(|leg| f[leg] + piston_axial[leg]),
            Err(_) => [0.0; 6],
        }
    }

    /// The world position (m) of leg `leg`'s top joint centre: the piston's origin
    /// ([`LegModel::TwoBody`]) or the top plate's anchor ([`LegModel::OneBody`]).
    fn top_joint_m(&self, bodies: &RigidBodySet, leg: usize) -> Vec3 {
        match self.config.leg_model {
            LegModel::TwoBody => bodies[self.pistons[leg]].translation(),
            LegModel::OneBody => bodies[self.top]
                .position()
                .transform_point(to_m(self.top_points_mm[leg])),
        }
    }

    /// The six leg lengths as the leg encoders read them: the distance between each
    /// cylinder's origin (the base joint centre) and the top joint centre (the piston's
    /// origin, or the top plate's anchor with [`LegModel::OneBody`]), mm. This is the
    /// chaser's own pose feedback: feed it to [`StewartGeometry::forward`].
    pub fn measured_lengths(&self, bodies: &RigidBodySet) -> [f64; 6] {
        std::array::from_fn(|leg| {
            let c = bodies[self.cylinders[leg]].translation();
            (to_mm(self.top_joint_m(bodies, leg)) - to_mm(c)).length()
        })
    }

    /// Each leg's two joint centres in the world frame, mm: the base joint (the
    /// cylinder's origin) and the top joint (the piston's origin, or the top plate's
    /// anchor with [`LegModel::OneBody`]). A renderer draws the piston rod between them.
    pub fn leg_joints_world_mm(&self, bodies: &RigidBodySet) -> [(DVec3, DVec3); 6] {
        std::array::from_fn(|leg| {
            (
                to_mm(bodies[self.cylinders[leg]].translation()),
                to_mm(self.top_joint_m(bodies, leg)),
            )
        })
    }

    /// The top plate's actual pose (ground truth, for logs and tests), from the top
    /// body's position, in the platform's base frame ([`PlatformPose`] semantics).
    pub fn top_pose(&self, bodies: &RigidBodySet) -> PlatformPose {
        let body = &bodies[self.top];
        let origin = self.mount.to_base(to_mm(body.translation()));
        let rotation = (self.mount.rotation.inverse() * body.rotation().as_dquat()).normalize();
        PlatformPose::new(origin - DVec3::Z * self.geometry.home_height_mm, rotation)
    }

    /// How far each joint is from closing, mm: legs 0-5 at the base (the distance between
    /// the base anchor and the cylinder's origin), then legs 0-5 at the top (between the
    /// top plate's anchor and the piston's origin, or with [`LegModel::OneBody`] the top
    /// anchor's distance from the leg's axis). A few µm in a healthy mechanism.
    pub fn joint_gaps_mm(&self, bodies: &RigidBodySet) -> [f64; 12] {
        let base = bodies[self.base].position();
        let top = bodies[self.top].position();
        std::array::from_fn(|i| {
            let leg = i % 6;
            let cylinder = &bodies[self.cylinders[leg]];
            if i < 6 {
                let anchor = base.transform_point(to_m(self.base_points_mm[leg]));
                return (to_mm(anchor) - to_mm(cylinder.translation())).length();
            }
            let anchor = to_mm(top.transform_point(to_m(self.top_points_mm[leg])));
            match self.config.leg_model {
                LegModel::TwoBody => {
                    (anchor - to_mm(bodies[self.pistons[leg]].translation())).length()
                }
                LegModel::OneBody => {
                    let axis = (*cylinder.rotation() * Vec3::Z).as_dvec3();
                    let d = anchor - to_mm(cylinder.translation());
                    (d - axis * d.dot(axis)).length()
                }
            }
        })
    }

    /// The platform's geometry.
    pub fn geometry(&self) -> &StewartGeometry {
        &self.geometry
    }

    /// The platform's physical configuration.
    pub fn config(&self) -> &RigConfig {
        &self.config
    }

    /// Where the base frame sits in the world.
    pub fn mount(&self) -> &RigMount {
        &self.mount
    }

    /// The last commanded leg lengths (after clamps), mm.
    pub fn commanded_lengths(&self) -> [f64; 6] {
        self.last_lengths_mm
    }

    /// The fixed base body (its frame is the base frame; the chaser's camera rides on it).
    pub fn base(&self) -> RigidBodyHandle {
        self.base
    }

    /// The top plate body (its frame is the top frame; payloads attach to it).
    pub fn top(&self) -> RigidBodyHandle {
        self.top
    }

    /// The six cylinder bodies, by leg.
    pub fn cylinders(&self) -> [RigidBodyHandle; 6] {
        self.cylinders
    }

    /// The six piston bodies, by leg ([`LegModel::TwoBody`] only).
    pub fn pistons(&self) -> Option<[RigidBodyHandle; 6]> {
        (self.config.leg_model == LegModel::TwoBody).then_some(self.pistons)
    }

    /// The six motorized leg joints, by leg: prismatic ([`LegModel::TwoBody`]) or the
    /// sliding top joints ([`LegModel::OneBody`]).
    pub fn leg_joints(&self) -> [ImpulseJointHandle; 6] {
        self.leg_joints
    }

    /// The base spherical joints (base ↔ cylinder), by leg.
    pub fn base_joints(&self) -> [ImpulseJointHandle; 6] {
        self.base_joints
    }

    /// The top joints, by leg: spherical piston ↔ top plate ([`LegModel::TwoBody`]), or
    /// the sliding joints cylinder ↔ top plate ([`LegModel::OneBody`], the same handles as
    /// [`Self::leg_joints`]).
    pub fn top_joints(&self) -> [ImpulseJointHandle; 6] {
        self.top_joints
    }

    /// The rig's colliders (empty without [`RigConfig::colliders`]).
    pub fn colliders(&self) -> &[ColliderHandle] {
        &self.colliders
    }
}

/// A base-frame axis of the top plate's motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// Base x.
    X,
    /// Base y.
    Y,
    /// Base z (toward the top plate).
    Z,
}

impl Axis {
    /// The unit vector.
    pub fn unit(self) -> DVec3 {
        match self {
            Self::X => DVec3::X,
            Self::Y => DVec3::Y,
            Self::Z => DVec3::Z,
        }
    }
}

/// A measured step response of the top plate's centre along one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct StepResponse {
    /// `(peak − final) / final`, %.
    pub overshoot_pct: f64,
    /// The time after the step from which the displacement stays within 2 % of the final
    /// value, s (interpolated between samples).
    pub settling_s: f64,
    /// 10 % to 90 % of the final value, s (interpolated).
    pub rise_s: f64,
    /// The final value: the mean displacement over the last 10 % of the record, mm.
    pub final_mm: f64,
    /// `(t_s, displacement_mm)` after every physics step, from the step (t = 0, the
    /// settled position before the step) on.
    pub samples: Vec<(f64, f64)>,
}

/// The paper's measured overshoot of a 1 mm step (II-B), %.
pub const PAPER_OVERSHOOT_PCT: f64 = 9.6;

/// The paper's measured settling time of a 1 mm step (II-B), s.
pub const PAPER_SETTLING_S: f64 = 0.014;

/// The tolerance accepted around each of the paper's figures: ±20 % of the figure.
pub const PAPER_TOLERANCE: f64 = 0.2;

/// [`PAPER_TOLERANCE`] as it is printed (and written in `docksim step-response --json`).
pub const PAPER_TOLERANCE_TEXT: &str = "±20 %";

/// Whether `measured` lies within [`PAPER_TOLERANCE`] of the paper's figure `paper`
/// (bounds included; a NaN or infinite `measured` never does).
pub fn within_paper_tolerance(measured: f64, paper: f64) -> bool {
    (measured - paper).abs() <= PAPER_TOLERANCE * paper
}

/// A [`StepResponse`] held against the paper's figures (II-B), each within
/// [`PAPER_TOLERANCE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepVerdict {
    /// The overshoot is within ±20 % of [`PAPER_OVERSHOOT_PCT`].
    pub overshoot_within: bool,
    /// The settling time is within ±20 % of [`PAPER_SETTLING_S`].
    pub settling_within: bool,
}

impl StepVerdict {
    /// The verdict on a measured step response.
    pub fn of(r: &StepResponse) -> Self {
        Self {
            overshoot_within: within_paper_tolerance(r.overshoot_pct, PAPER_OVERSHOOT_PCT),
            settling_within: within_paper_tolerance(r.settling_s, PAPER_SETTLING_S),
        }
    }

    /// Both figures are within the tolerance.
    pub fn all_within(self) -> bool {
        self.overshoot_within && self.settling_within
    }
}

impl StepResponse {
    /// This response against the paper's figures: [`StepVerdict::of`].
    pub fn verdict(&self) -> StepVerdict {
        StepVerdict::of(self)
    }
}

/// How long the platform settles at home before the step, s.
pub const SETTLE_S: f64 = 0.1;

/// How long the step response is recorded, s.
pub const RECORD_S: f64 = 0.2;

/// The step response of a default-configured ([`RigConfig::default`] with `gains`)
/// upright platform: see [`step_response_with`].
pub fn step_response(
    geometry: &StewartGeometry,
    gains: MotorGains,
    dt_s: f64,
    substeps: usize,
    axis: Axis,
    step_mm: f64,
) -> Result<StepResponse, StewartError> {
    let config = RigConfig {
        gains,
        ..RigConfig::default()
    };
    step_response_with(
        geometry,
        &config,
        PhysicsTiming {
            dt_s,
            substeps,
            ..PhysicsTiming::default()
        },
        axis,
        step_mm,
    )
}

/// Builds a fresh world (gravity −9.81 m/s² along the platform's −z, no colliders), lets
/// the platform settle at home for [`SETTLE_S`], commands a step of `step_mm` of the top
/// plate along `axis` (no feed-forward, no speed clamp) and records [`RECORD_S`].
pub fn step_response_with(
    geometry: &StewartGeometry,
    config: &RigConfig,
    timing: PhysicsTiming,
    axis: Axis,
    step_mm: f64,
) -> Result<StepResponse, StewartError> {
    if !(step_mm.is_finite() && step_mm != 0.0) {
        return Err(StewartError::InvalidInput {
            input: "step_mm".to_owned(),
            reason: format!("must be finite and non-zero, got {step_mm}"),
        });
    }
    if !(timing.dt_s.is_finite() && timing.dt_s > 0.0) {
        return Err(StewartError::InvalidInput {
            input: "dt_s".to_owned(),
            reason: format!("must be positive, got {}", timing.dt_s),
        });
    }
    let config = RigConfig {
        gravity_m_s2: DVec3::new(0.0, 0.0, -9.81),
        command_period_s: None,
        colliders: false,
        ..*config
    };
    let mut world = PhysicsWorld {
        gravity: config.gravity_m_s2.as_vec3(),
        integration_parameters: timing.integration_parameters(),
        ..PhysicsWorld::default()
    };
    let mut rig = StewartRig::new(
        geometry,
        &config,
        &RigMount::default(),
        &mut world.bodies,
        &mut world.colliders,
        &mut world.impulse_joints,
    )?;
    let settle_steps = (SETTLE_S / timing.dt_s).round() as usize;
    for _ in 0..settle_steps {
        world.step();
    }
    let dir = axis.unit();
    let start = rig.top_pose(&world.bodies).translation_mm.dot(dir);
    rig.set_pose_target(
        &mut world.impulse_joints,
        &PlatformPose::new(dir * step_mm, DQuat::IDENTITY),
        None,
    )?;
    let record_steps = (RECORD_S / timing.dt_s).round() as usize;
    let mut samples = Vec::with_capacity(record_steps + 1);
    samples.push((0.0, 0.0));
    for k in 1..=record_steps {
        world.step();
        let x = rig.top_pose(&world.bodies).translation_mm.dot(dir) - start;
        samples.push((k as f64 * timing.dt_s, x));
    }
    Ok(analyse_step(samples))
}

/// Overshoot, 2 % settling and 10-90 % rise of a recorded step (`samples` from t = 0).
fn analyse_step(samples: Vec<(f64, f64)>) -> StepResponse {
    let n = samples.len();
    let tail = &samples[n - (n / 10).max(1)..];
    let final_mm = tail.iter().map(|s| s.1).sum::<f64>() / tail.len() as f64;
    // Work on the response normalized to a positive final value of 1.
    let y: Vec<(f64, f64)> = samples.iter().map(|&(t, x)| (t, x / final_mm)).collect();
    let peak = y.iter().map(|s| s.1).fold(f64::MIN, f64::max);
    let overshoot_pct = (peak - 1.0).max(0.0) * 100.0;
    // Interpolated time at which y crosses `level` between samples i-1 and i.
    let cross = |i: usize, level: f64| {
        let ((t0, y0), (t1, y1)) = (y[i - 1], y[i]);
        if y1 == y0 {
            t1
        } else {
            t0 + (t1 - t0) * (level - y0) / (y1 - y0)
        }
    };
    let settling_s = match y.iter().rposition(|s| (s.1 - 1.0).abs() > 0.02) {
        None => 0.0,
        Some(i) if i + 1 >= n => f64::INFINITY,
        Some(i) => {
            let level = if y[i].1 > 1.0 { 1.02 } else { 0.98 };
            cross(i + 1, level)
        }
    };
    let first_above = |level: f64| {
        y.iter()
            .position(|s| s.1 >= level)
            .map(|i| cross(i.max(1), level))
    };
    let rise_s = match (first_above(0.1), first_above(0.9)) {
        (Some(a), Some(b)) => b - a,
        _ => f64::INFINITY,
    };
    StepResponse {
        overshoot_pct,
        settling_s,
        rise_s,
        final_mm,
        samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world(timing: PhysicsTiming, gravity_m_s2: DVec3) -> PhysicsWorld {
        PhysicsWorld {
            gravity: gravity_m_s2.as_vec3(),
            integration_parameters: timing.integration_parameters(),
            ..PhysicsWorld::default()
        }
    }

    fn rig_in(world: &mut PhysicsWorld, config: &RigConfig, mount: &RigMount) -> StewartRig {
        StewartRig::new(
            &StewartGeometry::default(),
            config,
            mount,
            &mut world.bodies,
            &mut world.colliders,
            &mut world.impulse_joints,
        )
        .unwrap()
    }

    /// Position error (mm) and rotation error (degrees) between two poses.
    fn pose_error(a: &PlatformPose, b: &PlatformPose) -> (f64, f64) {
        let dt = (a.translation_mm - b.translation_mm).length();
        let dq = a.rotation * b.rotation.inverse();
        (dt, dq.angle_between(DQuat::IDENTITY).to_degrees())
    }

    /// The first tuned timing and its gains for `leg_model`.
    fn tuned_for(leg_model: LegModel) -> (PhysicsTiming, MotorGains) {
        let t = TUNED.iter().find(|t| t.0 == leg_model).unwrap();
        let timing = PhysicsTiming {
            dt_s: t.1 as f64 * 1e-6,
            substeps: t.2,
            pgs_iterations: t.3,
        };
        (timing, MotorGains::tuned(leg_model, timing).unwrap())
    }

    fn assert_paper_step(r: &StepResponse, what: &str) {
        let (os, ts) = (r.overshoot_pct, r.settling_s);
        let verdict = r.verdict();
        assert!(verdict.overshoot_within, "{what}: overshoot {os:.2} %");
        assert!(verdict.settling_within, "{what}: settling {ts:.4} s");
        assert!(verdict.all_within());
        assert!(
            (r.final_mm - 1.0).abs() < 0.005,
            "{what}: final {} mm",
            r.final_mm
        );
    }

    /// A response with the given overshoot and settling time (the rest unused).
    fn response(overshoot_pct: f64, settling_s: f64) -> StepResponse {
        StepResponse {
            overshoot_pct,
            settling_s,
            rise_s: 0.004,
            final_mm: 1.0,
            samples: vec![(0.0, 0.0)],
        }
    }

    #[test]
    fn step_verdict_holds_each_figure_within_twenty_per_cent_of_the_paper() {
        assert_eq!(
            PAPER_TOLERANCE_TEXT,
            format!("±{:.0} %", PAPER_TOLERANCE * 100.0)
        );
        let both = StepVerdict {
            overshoot_within: true,
            settling_within: true,
        };
        assert_eq!(response(9.6, 0.014).verdict(), both);
        // Just inside the band on either side (9.6 ± 1.92 %, 0.014 ± 0.0028 s).
        assert_eq!(response(7.7, 0.0113).verdict(), both);
        assert_eq!(response(11.5, 0.0167).verdict(), both);
        // Just outside, each figure on its own.
        let v = response(11.6, 0.014).verdict();
        assert!(!v.overshoot_within && v.settling_within && !v.all_within());
        let v = response(7.6, 0.014).verdict();
        assert!(!v.overshoot_within && v.settling_within);
        let v = response(9.6, 0.0169).verdict();
        assert!(v.overshoot_within && !v.settling_within && !v.all_within());
        let v = response(9.6, 0.0111).verdict();
        assert!(v.overshoot_within && !v.settling_within);
        // A response that never settles, or a NaN, is never within.
        let v = response(f64::NAN, f64::INFINITY).verdict();
        assert_eq!(
            v,
            StepVerdict {
                overshoot_within: false,
                settling_within: false,
            }
        );
        assert_eq!(StepVerdict::of(&response(9.6, 0.014)), both);
        // The bounds themselves are inside (the binary's old `within`: `<=`).
        assert!(within_paper_tolerance(12.0, 10.0));
        assert!(within_paper_tolerance(8.0, 10.0));
        assert!(!within_paper_tolerance(12.000001, 10.0));
    }

    #[test]
    fn step_response_matches_the_paper() {
        let g = StewartGeometry::default();
        let t = PhysicsTiming::default();
        let r = step_response(&g, MotorGains::default(), t.dt_s, t.substeps, Axis::Z, 1.0).unwrap();
        assert_paper_step(&r, "one-body, default timing");
        // Tight around the tuned values, so a drifting model shows up here first.
        assert!((r.overshoot_pct - 9.6).abs() < 0.5, "{}", r.overshoot_pct);
        assert!((r.settling_s - 0.014).abs() < 0.001, "{}", r.settling_s);
        assert!(r.rise_s > 0.002 && r.rise_s < 0.008, "{}", r.rise_s);
        assert_eq!(r.samples.len(), (RECORD_S / t.dt_s).round() as usize + 1);
        assert_eq!(r.samples[0], (0.0, 0.0));
        // Every tuned entry.
        for &(leg_model, ..) in &TUNED {
            let (timing, gains) = tuned_for(leg_model);
            let config = RigConfig {
                leg_model,
                gains,
                ..RigConfig::default()
            };
            let r = step_response_with(&g, &config, timing, Axis::Z, 1.0).unwrap();
            assert_paper_step(&r, &format!("{leg_model:?} at {timing:?}"));
        }
        // A lateral step rings more (the legs lean only 25° from vertical, so sideways the
        // same leg gains give ζ ≈ 0.6·√(Σu_x² / Σu_z²) ≈ 0.2) but settles on the command.
        let r = step_response(&g, MotorGains::default(), t.dt_s, t.substeps, Axis::X, 1.0).unwrap();
        assert!((r.final_mm - 1.0).abs() < 0.01, "{}", r.final_mm);
        assert!(
            (30.0..70.0).contains(&r.overshoot_pct),
            "{}",
            r.overshoot_pct
        );
        assert!(r.settling_s < 0.75 * RECORD_S, "{}", r.settling_s);
        // A negative step mirrors it.
        let r =
            step_response(&g, MotorGains::default(), t.dt_s, t.substeps, Axis::Z, -1.0).unwrap();
        assert!((r.final_mm + 1.0).abs() < 0.005, "{}", r.final_mm);
        assert!((r.overshoot_pct - 9.6).abs() < 1.0, "{}", r.overshoot_pct);
        assert!(step_response(&g, MotorGains::default(), 0.0, 2, Axis::Z, 1.0).is_err());
        assert!(step_response(&g, MotorGains::default(), 1e-3, 2, Axis::Z, f64::NAN).is_err());
    }

    #[test]
    fn gain_formulas_follow_the_second_order_model() {
        let zeta = MotorGains::damping_ratio_for_overshoot(9.6);
        assert!((zeta - 0.598).abs() < 5e-4, "{zeta}");
        // The prototype's numbers (DESIGN.md): ~3 kg, u_z of the default geometry.
        let g = StewartGeometry::default();
        let u_z = g.leg_vectors(&PlatformPose::HOME)[0].z;
        let gains = MotorGains::for_step_response(3.0, u_z, 9.6, 0.014);
        let wn = 4.0 / (zeta * 0.014);
        let m_eff = gains.stiffness_n_per_m * 6.0 * u_z * u_z / (wn * wn);
        assert!((m_eff - 3.0).abs() < 1e-9);
        let zeta_back = gains.damping_n_s_per_m * 6.0 * u_z * u_z / (2.0 * wn * 3.0);
        assert!((zeta_back - zeta).abs() < 1e-12);
        // Same order as the measured tuning (coarse solving only softens it).
        let tuned = MotorGains::default();
        let ratio = tuned.stiffness_n_per_m / gains.stiffness_n_per_m;
        assert!((0.7..2.0).contains(&ratio), "{ratio}");
        assert_eq!(
            MotorGains::tuned(LegModel::OneBody, PhysicsTiming::default()),
            Some(MotorGains::default())
        );
        assert_eq!(
            MotorGains::tuned(
                LegModel::OneBody,
                PhysicsTiming {
                    dt_s: 3e-3,
                    ..PhysicsTiming::default()
                }
            ),
            None
        );
    }

    /// Commands `target` as a step, runs `steps`, and returns the worst joint gap seen.
    fn run_to(
        world: &mut PhysicsWorld,
        rig: &mut StewartRig,
        target: &PlatformPose,
        steps: usize,
    ) -> f64 {
        let cmd = rig
            .set_pose_target(&mut world.impulse_joints, target, None)
            .unwrap();
        assert!(!cmd.is_clamped(), "{cmd:?}");
        let mut worst_gap = 0.0_f64;
        for _ in 0..steps {
            world.step();
            let gaps = rig.joint_gaps_mm(&world.bodies);
            worst_gap = gaps.iter().copied().fold(worst_gap, f64::max);
        }
        worst_gap
    }

    #[test]
    fn commanded_pose_is_reached_with_closed_joints_and_fk_agrees() {
        let g = StewartGeometry::default();
        let target = PlatformPose::from_rpy_deg(DVec3::new(6.0, -4.0, 6.93), 2.0, -2.0, 1.0);
        let (t_mm, r_deg) = pose_error(&target, &PlatformPose::HOME);
        assert!(
            (t_mm - 10.0).abs() < 0.01 && (r_deg - 3.0).abs() < 0.05,
            "{t_mm} {r_deg}"
        );
        let cases = [
            (LegModel::OneBody, RigMount::upright(DVec3::ZERO), true),
            (
                LegModel::OneBody,
                RigMount::hanging(DVec3::new(400.0, 0.0, 1200.0)),
                false,
            ),
            (
                LegModel::TwoBody,
                RigMount::upright(DVec3::new(0.0, 0.0, 50.0)),
                false,
            ),
        ];
        for (leg_model, mount, colliders) in cases {
            let what = format!("{leg_model:?} at {mount:?}");
            let (timing, gains) = tuned_for(leg_model);
            let config = RigConfig {
                leg_model,
                colliders,
                gains,
                ..RigConfig::default()
            };
            let mut w = world(timing, config.gravity_m_s2);
            let mut rig = rig_in(&mut w, &config, &mount);
            assert_eq!(
                rig.colliders().len(),
                if colliders { 8 } else { 0 },
                "{what}"
            );
            // Built at home, it holds home against gravity: to a micrometre or so with one
            // body per leg; the two-body legs' one sweep per substep leaves ~0.02 mm.
            let gap_home = run_to(&mut w, &mut rig, &PlatformPose::HOME, 200);
            let (sag, tilt) = pose_error(&rig.top_pose(&w.bodies), &PlatformPose::HOME);
            let sag_limit = match leg_model {
                LegModel::OneBody => 0.003,
                LegModel::TwoBody => 0.03,
            };
            assert!(
                sag < sag_limit && tilt < 0.001,
                "{what}: sag {sag} mm, tilt {tilt}°"
            );
            // 10 mm / 3° as a step: reached within 0.05 mm / 0.05° after 0.5 s.
            let steps = (0.5 / timing.dt_s).round() as usize;
            let gap = run_to(&mut w, &mut rig, &target, steps).max(gap_home);
            let actual = rig.top_pose(&w.bodies);
            let (e_mm, e_deg) = pose_error(&actual, &target);
            assert!(e_mm < 0.05 && e_deg < 0.05, "{what}: {e_mm} mm, {e_deg}°");
            assert!(gap < 0.05, "{what}: joint gap {gap} mm");
            // The leg encoders and forward kinematics give the same pose back.
            let lengths = rig.measured_lengths(&w.bodies);
            let ik = g.leg_lengths(&actual);
            for leg in 0..6 {
                assert!((lengths[leg] - ik[leg]).abs() < 0.01, "{what}: leg {leg}");
            }
            let fk = g.forward(&lengths, &target).unwrap();
            let (f_mm, f_deg) = pose_error(&fk, &actual);
            assert!(f_mm < 0.05 && f_deg < 0.05, "{what}: FK {f_mm} mm {f_deg}°");
            // The top body really is where the mount says: its world position.
            let top_world = to_mm(w.bodies[rig.top()].translation());
            let expected = mount.to_world(DVec3::Z * g.home_height_mm + actual.translation_mm);
            assert!((top_world - expected).length() < 1e-6, "{what}");
        }
    }

    #[test]
    fn gravity_offset_removes_the_sag() {
        let timing = PhysicsTiming::default();
        let sag = |offset: bool, mount: RigMount| {
            let config = RigConfig {
                gravity_m_s2: if offset {
                    DVec3::new(0.0, 0.0, -9.81)
                } else {
                    DVec3::ZERO
                },
                colliders: false,
                ..RigConfig::default()
            };
            let mut w = world(timing, DVec3::new(0.0, 0.0, -9.81));
            let mut rig = rig_in(&mut w, &config, &mount);
            run_to(&mut w, &mut rig, &PlatformPose::HOME, 300);
            rig.top_pose(&w.bodies).translation_mm
        };
        let upright = sag(false, RigMount::default());
        // Standing, it sinks along its own −z; hanging, it stretches along its +z (down).
        assert!(
            upright.z < -0.03 && upright.truncate().length() < 0.005,
            "{upright}"
        );
        let hanging = sag(false, RigMount::hanging(DVec3::ZERO));
        assert!(hanging.z > 0.03, "{hanging}");
        let (a, b) = (
            sag(true, RigMount::default()),
            sag(true, RigMount::hanging(DVec3::ZERO)),
        );
        assert!(a.length() < 0.005 && a.z.abs() < 0.002, "{a}");
        assert!(b.length() < 0.005 && b.z.abs() < 0.002, "{b}");
    }

    #[test]
    fn feed_forward_reduces_the_tracking_lag() {
        // The target's heave, paper IV-B: 19 mm at 0.15 Hz, commanded every step, speeded
        // up 4× so the lag is clear.
        let g = StewartGeometry::default();
        let timing = PhysicsTiming::default();
        let (amp, w_rad) = (19.0, 2.0 * std::f64::consts::PI * 0.6);
        let pose_at =
            |t: f64| PlatformPose::new(DVec3::Z * amp * (w_rad * t).sin(), DQuat::IDENTITY);
        let lag = |feed_forward: bool| {
            let config = RigConfig {
                colliders: false,
                ..RigConfig::default()
            };
            let mut w = world(timing, config.gravity_m_s2);
            let mut rig = rig_in(&mut w, &config, &RigMount::default());
            let mut worst = 0.0_f64;
            for k in 0..1000 {
                let t = (k + 1) as f64 * timing.dt_s;
                let h = 1e-4;
                let (a, b) = (
                    g.leg_lengths(&pose_at(t + h)),
                    g.leg_lengths(&pose_at(t - h)),
                );
                let v: [f64; 6] = std::array::from_fn(|i| (a[i] - b[i]) / (2.0 * h));
                rig.set_pose_target(
                    &mut w.impulse_joints,
                    &pose_at(t),
                    feed_forward.then_some(v),
                )
                .unwrap();
                w.step();
                if k > 200 {
                    let e = (rig.top_pose(&w.bodies).translation_mm - pose_at(t).translation_mm)
                        .length();
                    worst = worst.max(e);
                }
            }
            worst
        };
        let (without, with) = (lag(false), lag(true));
        assert!(with < 0.5 * without, "with {with} mm, without {without} mm");
        assert!(with < 0.1, "{with}");
    }

    #[test]
    fn stepping_is_deterministic() {
        let run = || {
            let config = RigConfig::default();
            let mut w = world(PhysicsTiming::default(), config.gravity_m_s2);
            let mut rig = rig_in(
                &mut w,
                &config,
                &RigMount::hanging(DVec3::new(0.0, 0.0, 900.0)),
            );
            let mut trace = Vec::new();
            for k in 0..500 {
                if k % 40 == 0 {
                    let s = k as f64 / 500.0;
                    let pose = PlatformPose::from_rpy_deg(
                        DVec3::new(5.0 * s, -3.0, 8.0 * s),
                        s,
                        -2.0 * s,
                        3.0,
                    );
                    rig.set_pose_target(&mut w.impulse_joints, &pose, None)
                        .unwrap();
                }
                w.step();
            }
            for h in [rig.top()].into_iter().chain(rig.cylinders()) {
                let p = w.bodies[h].position();
                trace.extend(p.translation.to_array().map(f32::to_bits));
                trace.extend(p.rotation.to_array().map(f32::to_bits));
            }
            trace
        };
        let (a, b) = (run(), run());
        assert_eq!(a.len(), 7 * 7);
        assert_eq!(a, b);
    }

    #[test]
    fn commands_beyond_the_limits_are_clamped_and_reported() {
        let g = StewartGeometry::default();
        let config = RigConfig {
            colliders: false,
            ..RigConfig::default()
        };
        let mut w = world(PhysicsTiming::default(), config.gravity_m_s2);
        let mut rig = rig_in(&mut w, &config, &RigMount::default());
        // 200 mm up: every leg past the maximum; the motors get the stroke end.
        let up = PlatformPose::new(DVec3::Z * 200.0, DQuat::IDENTITY);
        let cmd = rig
            .set_pose_target(&mut w.impulse_joints, &up, Some([50.0; 6]))
            .unwrap();
        assert_eq!(cmd.events.len(), 6, "{cmd:?}");
        assert!(
            cmd.events
                .iter()
                .all(|e| matches!(e.kind, LimitKind::Stroke { limit_mm, .. } if limit_mm == 500.0))
        );
        assert_eq!(cmd.lengths_mm, [500.0; 6]);
        assert_eq!(rig.commanded_lengths(), [500.0; 6]);
        for h in rig.leg_joints() {
            let motor = w
                .impulse_joints
                .get(h)
                .unwrap()
                .data
                .motor(JointAxis::LinX)
                .unwrap();
            // The target is the stroke end plus a gravity offset of well under a mm, and a
            // clamped leg gets no feed-forward.
            assert!(
                (motor.target_pos - 0.5).abs() < 1e-3,
                "{}",
                motor.target_pos
            );
            assert_eq!(motor.target_vel, 0.0);
            assert_eq!(motor.model, MotorModel::ForceBased);
        }
        for _ in 0..600 {
            w.step();
        }
        // It goes to the stroke end and stops there.
        for (leg, l) in rig.measured_lengths(&w.bodies).iter().enumerate() {
            assert!((l - 500.0).abs() < 0.05, "leg {leg}: {l}");
        }
        // Too-fast feed-forward is clamped to the leg speed and reported.
        let cmd = rig
            .set_pose_target(
                &mut w.impulse_joints,
                &PlatformPose::HOME,
                Some([0.0, 0.0, 150.0, 0.0, -120.0, 0.0]),
            )
            .unwrap();
        assert_eq!(cmd.events.len(), 2, "{cmd:?}");
        assert_eq!(cmd.events[0].leg, 2);
        assert!(
            matches!(cmd.events[1].kind, LimitKind::Speed { requested_mm_s, limit_mm_s } if requested_mm_s == -120.0 && limit_mm_s == 100.0)
        );
        let v = |leg: usize, w: &PhysicsWorld| {
            w.impulse_joints
                .get(rig.leg_joints()[leg])
                .unwrap()
                .data
                .motor(JointAxis::LinX)
                .unwrap()
                .target_vel
        };
        assert!((v(2, &w) - 0.1).abs() < 1e-7 && (v(4, &w) + 0.1).abs() < 1e-7);
        // With a command period, the speed clamp applies from the last command.
        let mut rig2 = {
            let config = RigConfig {
                command_period_s: Some(0.04),
                colliders: false,
                ..RigConfig::default()
            };
            let mut w2 = world(PhysicsTiming::default(), config.gravity_m_s2);
            let rig = rig_in(&mut w2, &config, &RigMount::default());
            (rig, w2)
        };
        let cmd = rig2
            .0
            .set_pose_target(
                &mut rig2.1.impulse_joints,
                &PlatformPose::new(DVec3::Z * 10.0, DQuat::IDENTITY),
                None,
            )
            .unwrap();
        let home = g.leg_lengths(&PlatformPose::HOME);
        assert_eq!(cmd.events.len(), 6);
        for (l, h) in cmd.lengths_mm.iter().zip(home) {
            assert!((l - (h + 4.0)).abs() < 1e-9);
        }
        // Bad input is an error and touches no motor.
        let before = rig.commanded_lengths();
        let motor_before = *w
            .impulse_joints
            .get(rig.leg_joints()[0])
            .unwrap()
            .data
            .motor(JointAxis::LinX)
            .unwrap();
        let nan = PlatformPose::new(DVec3::new(f64::NAN, 0.0, 0.0), DQuat::IDENTITY);
        assert!(
            rig.set_pose_target(&mut w.impulse_joints, &nan, None)
                .is_err()
        );
        let mut bad_v = [0.0; 6];
        bad_v[3] = f64::INFINITY;
        assert!(matches!(
            rig.set_pose_target(&mut w.impulse_joints, &PlatformPose::HOME, Some(bad_v)),
            Err(StewartError::NonFinite { input }) if input == "leg_velocity_mm_s[3]"
        ));
        assert_eq!(rig.commanded_lengths(), before);
        assert_eq!(
            *w.impulse_joints
                .get(rig.leg_joints()[0])
                .unwrap()
                .data
                .motor(JointAxis::LinX)
                .unwrap(),
            motor_before
        );
        // A geometry or start pose that cannot be built is refused.
        let mut w3 = world(PhysicsTiming::default(), config.gravity_m_s2);
        let bad = StewartGeometry {
            min_length_mm: 600.0,
            ..g
        };
        assert!(
            StewartRig::new(
                &bad,
                &config,
                &RigMount::default(),
                &mut w3.bodies,
                &mut w3.colliders,
                &mut w3.impulse_joints
            )
            .is_err()
        );
        assert!(
            StewartRig::new_at(
                &g,
                &config,
                &RigMount::default(),
                &up,
                &mut w3.bodies,
                &mut w3.colliders,
                &mut w3.impulse_joints
            )
            .is_err()
        );
        let bad_config = RigConfig {
            max_force_n: 0.0,
            ..config
        };
        let err = StewartRig::new(
            &g,
            &bad_config,
            &RigMount::default(),
            &mut w3.bodies,
            &mut w3.colliders,
            &mut w3.impulse_joints,
        )
        .unwrap_err();
        assert!(err.to_string().contains("rig.max_force_n"), "{err}");
        let bad_mount = RigMount {
            rotation: DQuat::from_xyzw(0.0, 0.0, 0.0, 2.0),
            ..RigMount::default()
        };
        assert!(
            StewartRig::new(
                &g,
                &config,
                &bad_mount,
                &mut w3.bodies,
                &mut w3.colliders,
                &mut w3.impulse_joints,
            )
            .is_err()
        );
        assert!(w3.bodies.is_empty() && w3.impulse_joints.is_empty() && w3.colliders.is_empty());
    }

    #[test]
    fn built_at_a_pose_it_starts_there() {
        let g = StewartGeometry::default();
        let pose = PlatformPose::from_rpy_deg(DVec3::new(-20.0, 15.0, -30.0), -4.0, 3.0, 10.0);
        for leg_model in [LegModel::OneBody, LegModel::TwoBody] {
            let config = RigConfig {
                leg_model,
                ..RigConfig::default()
            };
            let mut w = world(PhysicsTiming::default(), config.gravity_m_s2);
            let mount = RigMount::hanging(DVec3::new(10.0, 20.0, 800.0));
            let rig = StewartRig::new_at(
                &g,
                &config,
                &mount,
                &pose,
                &mut w.bodies,
                &mut w.colliders,
                &mut w.impulse_joints,
            )
            .unwrap();
            let (e_mm, e_deg) = pose_error(&rig.top_pose(&w.bodies), &pose);
            assert!(e_mm < 1e-3 && e_deg < 1e-3, "{leg_model:?}: {e_mm} {e_deg}");
            assert!(rig.joint_gaps_mm(&w.bodies).iter().all(|&d| d < 1e-3));
            let ik = g.leg_lengths(&pose);
            for (m, l) in rig.measured_lengths(&w.bodies).iter().zip(ik) {
                assert!((m - l).abs() < 1e-3);
            }
            assert_eq!(rig.commanded_lengths(), ik);
            let (bodies, joints) = match leg_model {
                LegModel::OneBody => (8, 12),
                LegModel::TwoBody => (14, 18),
            };
            assert_eq!((w.bodies.len(), w.impulse_joints.len()), (bodies, joints));
            assert_eq!(rig.pistons().is_some(), leg_model == LegModel::TwoBody);
            assert!(w.bodies.iter().all(|(_, b)| !b.is_sleeping()));
            assert!(w.bodies[rig.base()].is_fixed());
            assert_eq!(rig.mount(), &mount);
            assert_eq!(rig.geometry(), &g);
            assert_eq!(rig.config(), &config);
            let _ = (rig.base_joints(), rig.top_joints());
        }
    }

    fn env_timings(default: &str) -> Vec<PhysicsTiming> {
        std::env::var("RIG_TIMINGS")
            .unwrap_or(default.to_owned())
            .split(',')
            .map(|p| {
                let v: Vec<&str> = p.split('/').collect();
                PhysicsTiming {
                    dt_s: v[0].parse().unwrap(),
                    substeps: v[1].parse().unwrap(),
                    pgs_iterations: v[2].parse().unwrap(),
                }
            })
            .collect()
    }

    fn env_leg_model() -> LegModel {
        match std::env::var("RIG_LEGS").as_deref() {
            Ok("two") => LegModel::TwoBody,
            _ => LegModel::OneBody,
        }
    }

    /// Fixed-point tuning of the gains toward 9.6 % / 14 ms: `RIG_TIMINGS=dt/substeps/pgs,…
    /// RIG_LEGS=one|two cargo test -p sim --lib world::rig::tests::tune -- --ignored
    /// --nocapture`. Each round maps the measured overshoot and settling to (ζ, ωn) of a
    /// second-order model and scales k by (ωn target / ωn)² and c by ζωn target / ζωn.
    #[test]
    #[ignore]
    fn tune() {
        let g = StewartGeometry::default();
        let zeta_t = MotorGains::damping_ratio_for_overshoot(PAPER_OVERSHOOT_PCT);
        let wn_t = 4.0 / (zeta_t * PAPER_SETTLING_S);
        let leg_model = env_leg_model();
        for timing in env_timings("1e-3/2/2") {
            let mut gains = MotorGains::tuned(leg_model, timing).unwrap_or_default();
            for it in 0..10 {
                let config = RigConfig {
                    gains,
                    leg_model,
                    ..RigConfig::default()
                };
                let r = step_response_with(&g, &config, timing, Axis::Z, 1.0).unwrap();
                println!(
                    "{leg_model:?} {timing:?} it {it} k {:.0} c {:.1}: os {:.2}% ts {:.4}s \
                     rise {:.4}s final {:.5}mm",
                    gains.stiffness_n_per_m,
                    gains.damping_n_s_per_m,
                    r.overshoot_pct,
                    r.settling_s,
                    r.rise_s,
                    r.final_mm,
                );
                let zeta_m = MotorGains::damping_ratio_for_overshoot(r.overshoot_pct.max(0.5));
                let wn_m = 4.0 / (zeta_m * r.settling_s);
                gains.stiffness_n_per_m *= (wn_t / wn_m).powi(2);
                gains.damping_n_s_per_m *= (zeta_t * wn_t) / (zeta_m * wn_m);
            }
        }
    }

    /// µs per physics step of one platform holding home (best of 3 × 2000 steps), by leg
    /// model, timing and colliders: `cargo test --release -p sim --lib
    /// world::rig::tests::cost -- --ignored --nocapture` (`RIG_TIMINGS` as for `tune`).
    #[test]
    #[ignore]
    fn cost() {
        let g = StewartGeometry::default();
        for leg_model in [LegModel::OneBody, LegModel::TwoBody] {
            for (colliders, commanding) in [(false, false), (true, false), (true, true)] {
                for timing in env_timings("1e-3/1/6,1e-3/1/4,1e-3/2/2,1e-3/4/1") {
                    let config = RigConfig {
                        colliders,
                        leg_model,
                        ..RigConfig::default()
                    };
                    let mut best = f64::MAX;
                    for _ in 0..3 {
                        let mut w = world(timing, config.gravity_m_s2);
                        let mut rig = rig_in(&mut w, &config, &RigMount::default());
                        for _ in 0..100 {
                            w.step();
                        }
                        let n = 2000;
                        let t0 = std::time::Instant::now();
                        for k in 0..n {
                            if commanding {
                                // A new pose and feed-forward every step (the target's
                                // heave), which also costs the IK and the offsets.
                                let t = k as f64 * timing.dt_s;
                                let pose = PlatformPose::new(
                                    DVec3::Z * 19.0 * (0.94 * t).sin(),
                                    DQuat::IDENTITY,
                                );
                                let v = g.leg_vectors(&pose).map(|u| u.z * 17.9 * (0.94 * t).cos());
                                rig.set_pose_target(&mut w.impulse_joints, &pose, Some(v))
                                    .unwrap();
                            }
                            w.step();
                        }
                        best = best.min(t0.elapsed().as_secs_f64() / n as f64 * 1e6);
                    }
                    println!(
                        "{leg_model:?} colliders {colliders} commanded every step {commanding} \
                         {timing:?}: {best:.1} µs/step, {:.1} µs per simulated ms",
                        best / (timing.dt_s * 1e3)
                    );
                }
            }
        }
    }
}
