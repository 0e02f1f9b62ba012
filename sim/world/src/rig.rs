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
//! [`PhysicsTiming::default`]: dt = 2 ms, one solver substep (Rapier's
//! `num_solver_iterations`), six Gauss-Seidel sweeps (`num_internal_pgs_iterations`).
//!
//! - The 14 ms settling of paper II-B bounds the step from above: with ζ ≈ 0.6 the loop
//!   rings at about 380 rad/s (a 16 ms period), so 2 ms steps sample it 8 times a period
//!   and place the 2 % settling time to within a step (the samples are interpolated), inside
//!   the ±20 % tolerance (2.8 ms). Commands (every 0.04 s, II-B) and the camera are far
//!   slower, and every period of the scenes is a whole number of 2 ms steps.
//! - The cost is per step, per substep and per sweep, not per simulated time, and a
//!   substep costs far more than a sweep: 2 ms steps halve the cost of a simulated second
//!   against 1 ms (`cargo bench -p sim --bench physics`, README). Sweeps are what close the
//!   12-joint loop. Measured with the default geometry (this module's tests and an
//!   episode-like motion: the target heaving 19 mm at 0.3 Hz with feed-forward while the
//!   chaser climbs toward it):
//!
//!   | dt / substeps / sweeps | static error | worst joint gap, episode-like | joint gap, 10 mm / 3° step |
//!   |---|---|---|---|
//!   | 2 ms / 1 / 6 (default) | 4.1 µm | 5.0 µm | 0.11 mm |
//!   | 2 ms / 1 / 8 | 2.0 µm | 2.0 µm | 0.05 mm |
//!   | 1 ms / 1 / 6 | 1.1 µm | 1.2 µm | 0.018 mm |
//!
//!   Five micrometres are two orders below the vision's errors and the docking tolerance;
//!   the step's transient opening is the 250 N saturation of a command no episode sends
//!   (the controller's set points are ramped, with feed-forward).
//! - Coarser solving softens the mechanism, so the gains are tuned for each timing, by
//!   measurement ([`step_response`], the ignored `tune` test).
//! - The feed-forward convention: Rapier's motor is implicit Euler of
//!   `k·(x_t + dt·v_t − x') + c·(v_t − v')`, so a command is the pose at the step's *start*
//!   with its leg speeds (what `Testbed` sends); the end-of-step pose with feed-forward
//!   would lead by `dt·v`.
//!
//! Which timings are cheap enough is measured, not stated here: the ignored `cost` test
//! and `results/README.md` (one platform's µs per step by leg model and solver timing) chose
//! one-body legs at one substep. Tuned gains (default geometry and [`RigConfig`], 1 mm z step,
//! 9.6 % / 14.0 ms; [`MotorGains::tuned`]):
//!
//! | leg model, dt / substeps / sweeps | k, N/m | c, N·s/m |
//! |---|---|---|
//! | one-body, 2 ms / 1 / 6 (default) | 209 000 | 251.0 |
//! | one-body, 1 ms / 1 / 6 | 171 400 | 338.4 |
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
//! the sag drops to a few micrometres, the unconverged joint solve of the table above
//! (0.02 mm with the two-body legs at 4 substeps of one sweep). A zero `gravity_m_s2`
//! turns it off.
//!
//! # Actuator force
//!
//! Each motor is saturated at [`RigConfig::max_force_n`] (250 N): the paper's 1 mm step
//! peaks at `k · 1 mm` ≈ 170 N and is untouched, while a 10 mm step no longer hits the
//! solver with a 1.7 kN impulse in one step (which opened the joints by 0.2 mm).

use glam::{DQuat, DVec3, Quat, Vec3};
use rapier3d::prelude::{
    ColliderHandle, ColliderSet, GenericJointBuilder, Group, ImpulseJointHandle, ImpulseJointSet,
    IntegrationParameters, InteractionGroups, InteractionTestMode, JointAxesMask, JointAxis,
    MassProperties, MotorModel, PhysicsWorld, Pose, PrismaticJointBuilder, RigidBodyBuilder,
    RigidBodyHandle, RigidBodySet, SphericalJointBuilder,
};

use super::stewart::{
    JointCircles, LegCommand, LimitEvent, LimitKind, PlatformPose, StewartError, StewartGeometry,
    solve6,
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

mod config;
pub use config::*;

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
    /// Base joint centres (base frame) and top joint centres (top frame), mm.
    circles: JointCircles,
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
            crate::cylinder::cylinder_collider(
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
            circles: JointCircles {
                base: base_points_mm,
                top: top_points_mm,
            },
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
            Some(period) => self.geometry.check_with(
                target,
                Some(&self.last_lengths_mm),
                period,
                &self.circles,
            )?,
            None => self.geometry.check_with(target, None, 0.0, &self.circles)?,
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

    /// [`StewartGeometry::leg_lengths`] of this rig's geometry at `pose`, mm (the same
    /// numbers, from the joint centres the rig keeps).
    pub fn leg_lengths(&self, pose: &PlatformPose) -> [f64; 6] {
        self.geometry.leg_lengths_with(pose, &self.circles)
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
        let top_in_base = self.geometry.top_in_base(pose, &self.circles.top);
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
            let d = (top_in_base[leg] - self.circles.base[leg]) / MM_PER_M;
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
                .transform_point(to_m(self.circles.top[leg])),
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
                let anchor = base.transform_point(to_m(self.circles.base[leg]));
                return (to_mm(anchor) - to_mm(cylinder.translation())).length();
            }
            let anchor = to_mm(top.transform_point(to_m(self.circles.top[leg])));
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

mod step;
pub use step::*;

#[cfg(test)]
mod tests;
