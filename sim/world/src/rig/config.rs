//! A rig's configuration: its geometry's mount, masses, leg model, physics timing and the
//! motor gains tuned to the paper's step response (II-B).

use super::*;

/// Gains tuned with [`step_response`] to 9.6 % / 14.0 ms for the default geometry and
/// [`RigConfig`] masses: leg model, dt (µs), substeps, PGS sweeps, k (N/m), c (N·s/m).
pub(super) const TUNED: [(LegModel, i64, usize, usize, f64, f64); 4] = [
    (LegModel::OneBody, 2000, 1, 6, 209_000.0, 251.0),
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
    /// ([`LegModel::OneBody`]) at [`PhysicsTiming::default`] (dt 2 ms, 1 substep, 6
    /// sweeps): k = 209.0 kN/m, c = 251.0 N·s/m; a 1 mm z step overshoots 9.6 % and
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
    /// 2 ms, 1 substep, 6 sweeps (see the module docs for why).
    fn default() -> Self {
        Self {
            dt_s: 2e-3,
            substeps: 1,
            pgs_iterations: 6,
        }
    }
}

/// Contact prediction distance, m. Rapier's default (0.02 m, for metre-sized bodies)
/// made the gripper's front wall push on a tire 9 mm away at 100 mm/s (measured in the
/// docking test): 2 mm suits this millimetre-scale testbed, whose closing speeds stay below
/// 0.5 m/s (1 mm a 2 ms step).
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
    pub(super) fn pose_m(&self, p_base_mm: DVec3, rotation_base: DQuat) -> Pose {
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
