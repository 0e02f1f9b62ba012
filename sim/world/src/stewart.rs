//! Kinematics of the testbed's two 6-6 Stewart platforms (paper II, Fig. 2-4): the
//! target platform, hung upside down, that carries the landing gear (II-A), and the
//! chaser platform, standing on the floor, that carries the docking mechanism (II-B).
//! This module is pure geometry: joint layout, inverse kinematics (pose → leg lengths),
//! forward kinematics (leg lengths → pose, the chaser's own attitude feedback, the role of
//! the paper's Gyroscope 2 in Fig. 4), and the stroke and leg-speed limits. The Rapier
//! model of the mechanism builds on it and drives each leg's prismatic motor toward the
//! lengths that [`StewartGeometry::check`] returns.
//!
//! # Frames
//!
//! Everything here is in the platform's *own* frames, z up in each; mapping them into the
//! world (the target's base hangs with its z pointing down, the chaser's base stands
//! with z up; the navigation frame O1 has Z1 down) is the caller's job.
//!
//! - **Base frame**: origin at the centre of the base joint circle, z normal to the base
//!   toward the top plate, x through the middle of base joint pair 0.
//! - **Top frame**: origin at the centre of the top joint circle, z normal to the plate,
//!   pointing away from the base at home. At the home pose it is the base frame raised by
//!   [`StewartGeometry::home_height_mm`] along z, axes parallel.
//! - **Pose** ([`PlatformPose`]): the top frame relative to its home pose, expressed in the
//!   base frame: a top-frame point `p` sits in the base frame at
//!   `home_height_mm·ẑ + translation_mm + rotation·p`. Rotation is about the top joint
//!   circle's centre. Roll, pitch, yaw are ZYX: `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
//!
//! # Joint layout
//!
//! The classic 6-6 layout: three joint pairs on each plate, 120° apart; the top pairs are
//! rotated 60° from the base pairs, so each leg runs from a base pair to the neighbouring
//! top pair and the legs zig-zag around the platform. With `αb`, `αt` the pairs' half
//! separations, base joint `i` (pair `k = i / 2`) sits at azimuth `120°·k − αb` for even
//! `i`, `120°·k + αb` for odd `i`; top joint `i` at `120°·k − 60° + αt` for even `i`,
//! `120°·k + 60° − αt` for odd `i`. Leg `i` joins base joint `i` to top joint `i`. The
//! layout is symmetric, so at home all six legs have one length.
//!
//! # Units
//!
//! Millimetres for lengths, mm/s for leg speeds, seconds for time steps; degrees only at
//! the edges (the geometry's `_deg` fields, [`PlatformPose::from_rpy_deg`] and
//! [`PlatformPose::rpy_deg`]); radians inside the quaternion.
//!
//! # Example
//!
//! ```
//! use glam::DVec3;
//! use docksim_world::stewart::{LimitKind, PlatformPose, StewartGeometry};
//!
//! let g = StewartGeometry::default();
//! g.validate("chaser.platform")?;
//! let pose = PlatformPose::from_rpy_deg(DVec3::new(10.0, -5.0, 20.0), 2.0, -3.0, 5.0);
//! let lengths = g.leg_lengths(&pose);
//! let back = g.forward(&lengths, &PlatformPose::HOME)?;
//! assert!((back.translation_mm - pose.translation_mm).length() < 1e-6);
//! // Inside the stroke: the command is the request.
//! let cmd = g.check(&pose, None, 0.0)?;
//! assert!(!cmd.is_clamped());
//! // From home in one 0.04 s command a leg may move only 100 mm/s · 0.04 s = 4 mm:
//! // the command is clamped, and says so.
//! let cmd = g.check(&pose, Some(&g.leg_lengths(&PlatformPose::HOME)), 0.04)?;
//! assert!(cmd.events.iter().any(|e| matches!(e.kind, LimitKind::Speed { .. })));
//! # Ok::<(), docksim_world::stewart::StewartError>(())
//! ```

use glam::{DQuat, DVec3, EulerRot};
use serde::{Deserialize, Serialize};

/// Forward kinematics stops when every leg's length residual is below this, mm.
pub const FK_TOLERANCE_MM: f64 = 1e-9;

/// Forward kinematics gives up after this many Newton steps.
pub const FK_MAX_ITERATIONS: usize = 50;

/// How far a pose's quaternion may be from unit length before it is rejected.
const UNIT_TOLERANCE: f64 = 1e-6;

/// A pivot smaller than this (the Jacobian is scaled to dimensionless entries of order 1)
/// makes the Jacobian singular.
const PIVOT_TOLERANCE: f64 = 1e-10;

/// The line search halves a Newton step at most this many times.
const MAX_STEP_HALVINGS: u32 = 30;

/// The joint layout, home pose, stroke and leg speed of one 6-6 Stewart platform: a scene
/// file's `platform` section (mm, degrees, mm/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StewartGeometry {
    /// Radius of the circle through the six base joint centres, mm.
    pub base_radius_mm: f64,
    /// Radius of the circle through the six top joint centres, mm.
    pub top_radius_mm: f64,
    /// Half the angular separation of the two joints of a base pair, degrees, in (0°, 60°).
    pub base_pair_half_angle_deg: f64,
    /// Half the angular separation of the two joints of a top pair, degrees, in (0°, 60°).
    pub top_pair_half_angle_deg: f64,
    /// Height of the top joint plane above the base joint plane at the home pose, mm.
    pub home_height_mm: f64,
    /// Shortest leg, joint centre to joint centre (fully retracted), mm.
    pub min_length_mm: f64,
    /// Longest leg, joint centre to joint centre (fully extended), mm.
    pub max_length_mm: f64,
    /// Fastest a leg may extend or retract, mm/s.
    pub max_leg_speed_mm_s: f64,
}

impl Default for StewartGeometry {
    /// A desktop platform for a gear of about 300 mm (rear track 200 mm, A to D 240 mm):
    ///
    /// - base joint circle r = 250 mm, top r = 180 mm, both pairs 2 × 10° apart;
    /// - home height 350 mm, which makes every leg 385.30 mm at home, the middle of the
    ///   stroke 270-500 mm (230 mm of travel, ±115 mm around home);
    /// - legs at most 100 mm/s: 4 mm per leg per 0.04 s command (paper II-B), five times
    ///   what the chaser's 20 mm/s default speed (paper IV-B) asks for.
    ///
    /// This reaches any translation of up to 60 mm in any direction combined with any
    /// rotation of up to 15° about any axis through the top plate's centre. Along single
    /// axes from home: x +203.9/−213.8 mm, y ±196.4 mm, z +123.3/−133.3 mm; roll ±42.8°,
    /// pitch +43.7/−51.4°, yaw ±71.2° (leg lengths only: leg collisions and joint cone
    /// limits are not modelled here).
    fn default() -> Self {
        Self {
            base_radius_mm: 250.0,
            top_radius_mm: 180.0,
            base_pair_half_angle_deg: 10.0,
            top_pair_half_angle_deg: 10.0,
            home_height_mm: 350.0,
            min_length_mm: 270.0,
            max_length_mm: 500.0,
            max_leg_speed_mm_s: 100.0,
        }
    }
}

/// The top frame relative to its home pose, expressed in the base frame (see the module
/// docs): a top-frame point `p` sits at `home_height_mm·ẑ + translation_mm + rotation·p`
/// in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformPose {
    /// Displacement of the top joint circle's centre from its home position, base frame, mm.
    pub translation_mm: DVec3,
    /// Rotation of the top plate from its home attitude (a unit quaternion), base frame.
    pub rotation: DQuat,
}

impl Default for PlatformPose {
    fn default() -> Self {
        Self::HOME
    }
}

impl PlatformPose {
    /// The home pose: no displacement, no rotation.
    pub const HOME: Self = Self {
        translation_mm: DVec3::ZERO,
        rotation: DQuat::IDENTITY,
    };

    /// A pose from a translation (mm) and a rotation.
    pub fn new(translation_mm: DVec3, rotation: DQuat) -> Self {
        Self {
            translation_mm,
            rotation,
        }
    }

    /// A pose from a translation (mm) and roll, pitch, yaw in degrees, ZYX:
    /// `R = Rz(yaw)·Ry(pitch)·Rx(roll)`.
    pub fn from_rpy_deg(
        translation_mm: DVec3,
        roll_deg: f64,
        pitch_deg: f64,
        yaw_deg: f64,
    ) -> Self {
        Self {
            translation_mm,
            rotation: DQuat::from_euler(
                EulerRot::ZYX,
                yaw_deg.to_radians(),
                pitch_deg.to_radians(),
                roll_deg.to_radians(),
            ),
        }
    }

    /// Roll, pitch, yaw in degrees (ZYX, the inverse of [`Self::from_rpy_deg`]); pitch in
    /// [−90°, 90°], roll and yaw in (−180°, 180°].
    pub fn rpy_deg(&self) -> (f64, f64, f64) {
        let (yaw, pitch, roll) = self.rotation.to_euler(EulerRot::ZYX);
        (roll.to_degrees(), pitch.to_degrees(), yaw.to_degrees())
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.translation_mm.is_finite() && self.rotation.is_finite()
    }

    /// `Ok` when the pose is finite and its quaternion of unit length; `name` labels errors.
    fn check(&self, name: &str) -> Result<(), StewartError> {
        if !self.translation_mm.is_finite() {
            return Err(StewartError::NonFinite {
                input: format!("{name}.translation_mm"),
            });
        }
        if !self.rotation.is_finite() {
            return Err(StewartError::NonFinite {
                input: format!("{name}.rotation"),
            });
        }
        let norm = self.rotation.length();
        if (norm - 1.0).abs() > UNIT_TOLERANCE {
            return Err(StewartError::InvalidInput {
                input: format!("{name}.rotation"),
                reason: format!("must be a unit quaternion, its length is {norm}"),
            });
        }
        Ok(())
    }
}

/// Which end of the stroke a leg ran into.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StrokeEnd {
    /// Shorter than [`StewartGeometry::min_length_mm`].
    Min,
    /// Longer than [`StewartGeometry::max_length_mm`].
    Max,
}

impl std::fmt::Display for StrokeEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Min => "below the minimum",
            Self::Max => "above the maximum",
        })
    }
}

/// Why a kinematic computation failed; each names the field, input or leg at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StewartError {
    /// A geometry field is out of range.
    #[error("`{field}`: {reason}")]
    InvalidGeometry {
        /// The field's path, e.g. `chaser.platform.base_radius_mm`.
        field: String,
        /// Why.
        reason: String,
    },
    /// An input is NaN or infinite.
    #[error("`{input}` is not finite")]
    NonFinite {
        /// The input, e.g. `lengths[3]` or `pose.rotation`.
        input: String,
    },
    /// An input is finite but unusable (a non-positive length or time step, a quaternion
    /// that is not of unit length).
    #[error("`{input}`: {reason}")]
    InvalidInput {
        /// The input, e.g. `dt_s`.
        input: String,
        /// Why.
        reason: String,
    },
    /// A pose puts a leg outside its stroke (the worst leg is named).
    #[error(
        "leg {leg}: length {length_mm:.3} mm is {excess_mm:.3} mm {end} of the stroke \
         ({limit_mm:.3} mm); {legs_out} leg(s) out of stroke"
    )]
    OutOfStroke {
        /// The leg that is furthest out, 0-5.
        leg: usize,
        /// Its length at the pose, mm.
        length_mm: f64,
        /// The stroke end it passes, mm.
        limit_mm: f64,
        /// Which end.
        end: StrokeEnd,
        /// How far past it, mm (positive).
        excess_mm: f64,
        /// How many legs are out of stroke in all.
        legs_out: usize,
    },
    /// The forward-kinematics Jacobian is singular (the platform is at or near a
    /// singular configuration, or the guess is far from any solution).
    #[error(
        "forward kinematics: singular Jacobian at iteration {iteration} \
         (column {column}, pivot {pivot:e})"
    )]
    SingularJacobian {
        /// The Newton iteration, from 0.
        iteration: usize,
        /// The unknown that could not be solved for: 0-2 translation x, y, z, 3-5 rotation.
        column: usize,
        /// The largest pivot candidate in that column (dimensionless).
        pivot: f64,
    },
    /// Forward kinematics did not reach [`FK_TOLERANCE_MM`] in [`FK_MAX_ITERATIONS`].
    #[error(
        "forward kinematics did not converge in {iterations} iterations: \
         leg {leg} is still {residual_mm:e} mm off"
    )]
    NoConvergence {
        /// Newton steps taken.
        iterations: usize,
        /// The leg with the largest residual.
        leg: usize,
        /// Its residual (pose's leg length minus the measured one), mm.
        residual_mm: f64,
    },
}

/// Which limit clamped a leg command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LimitKind {
    /// The requested length was outside the stroke; the command is the stroke end.
    Stroke {
        /// The length the pose asked for, mm.
        requested_mm: f64,
        /// The stroke end it was clamped to, mm.
        limit_mm: f64,
    },
    /// Reaching the (stroke-clamped) length within `dt_s` needed more than the leg speed
    /// limit; the command moves at the limit toward it.
    Speed {
        /// The signed speed the command would have needed, mm/s.
        requested_mm_s: f64,
        /// The leg speed limit, mm/s (positive).
        limit_mm_s: f64,
    },
}

/// One clamp applied to one leg's command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LimitEvent {
    /// The leg, 0-5.
    pub leg: usize,
    /// Which limit and by how much.
    pub kind: LimitKind,
}

/// Leg lengths to send to the motors, and every clamp that shaped them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LegCommand {
    /// The lengths the pose asks for (exact inverse kinematics), mm.
    pub requested_mm: [f64; 6],
    /// The commanded lengths after the stroke and speed clamps, mm.
    pub lengths_mm: [f64; 6],
    /// Every clamp, by leg, a leg's stroke clamp before its speed clamp; empty when the
    /// command is the request.
    pub events: Vec<LimitEvent>,
}

impl LegCommand {
    /// True when some leg was clamped.
    pub fn is_clamped(&self) -> bool {
        !self.events.is_empty()
    }
}

/// A geometry's six base and six top joint centres ([`StewartGeometry::base_joints`],
/// [`StewartGeometry::top_joints`], from [`StewartGeometry::joints`]), kept by a rig that
/// commands every step and by checks that sweep many poses: the `_with` methods then
/// give the same numbers without the 24 sines and cosines of the circles each call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointCircles {
    /// The base joint centres, base frame, mm.
    pub base: [DVec3; 6],
    /// The top joint centres, top-plate frame, mm.
    pub top: [DVec3; 6],
}

/// Six points at the given azimuths (degrees) on a circle of radius `r` in the z = 0 plane.
fn circle_points(r: f64, azimuths_deg: [f64; 6]) -> [DVec3; 6] {
    azimuths_deg.map(|a| {
        let a = a.to_radians();
        DVec3::new(r * a.cos(), r * a.sin(), 0.0)
    })
}

fn sum_squares(v: &[f64; 6]) -> f64 {
    v.iter().map(|x| x * x).sum()
}

/// The leg with the largest |value| and that value.
fn worst(v: &[f64; 6]) -> (usize, f64) {
    let mut best = (0, v[0]);
    for (i, &x) in v.iter().enumerate().skip(1) {
        // A NaN is reported rather than skipped.
        if x.is_nan() || x.abs() > best.1.abs() {
            best = (i, x);
        }
    }
    best
}

/// Solves `a·x = b` by Gaussian elimination with partial pivoting. On a singular matrix,
/// the error carries the column and the largest pivot candidate found there.
pub(crate) fn solve6(mut a: [[f64; 6]; 6], mut b: [f64; 6]) -> Result<[f64; 6], (usize, f64)> {
    for col in 0..6 {
        let mut pivot_row = col;
        for row in col + 1..6 {
            if a[row][col].abs() > a[pivot_row][col].abs() {
                pivot_row = row;
            }
        }
        let pivot = a[pivot_row][col];
        if pivot.is_nan() || pivot.abs() <= PIVOT_TOLERANCE {
            return Err((col, pivot.abs()));
        }
        a.swap(col, pivot_row);
        b.swap(col, pivot_row);
        let (pivot_vals, pivot_b) = (a[col], b[col]);
        for row in col + 1..6 {
            let factor = a[row][col] / pivot;
            if factor != 0.0 {
                for (x, p) in a[row][col..].iter_mut().zip(&pivot_vals[col..]) {
                    *x -= factor * p;
                }
                b[row] -= factor * pivot_b;
            }
        }
    }
    let mut x = [0.0; 6];
    for row in (0..6).rev() {
        let mut s = b[row];
        for k in row + 1..6 {
            s -= a[row][k] * x[k];
        }
        x[row] = s / a[row][row];
    }
    Ok(x)
}

impl StewartGeometry {
    /// Checks the geometry; errors name the field under `prefix` (e.g.
    /// `chaser.platform` gives `chaser.platform.base_radius_mm`) and the reason. Rejects
    /// non-finite values, non-positive lengths and speed, angles outside (0°, 60°),
    /// `min_length_mm >= max_length_mm`, a home pose whose legs are not strictly inside
    /// the stroke, and a layout that is singular at home.
    pub fn validate(&self, prefix: &str) -> Result<(), StewartError> {
        let field = |name: &str| {
            if prefix.is_empty() {
                name.to_owned()
            } else {
                format!("{prefix}.{name}")
            }
        };
        let invalid = |name: &str, reason: String| StewartError::InvalidGeometry {
            field: field(name),
            reason,
        };
        let positive = [
            ("base_radius_mm", self.base_radius_mm),
            ("top_radius_mm", self.top_radius_mm),
            ("home_height_mm", self.home_height_mm),
            ("min_length_mm", self.min_length_mm),
            ("max_length_mm", self.max_length_mm),
            ("max_leg_speed_mm_s", self.max_leg_speed_mm_s),
        ];
        for (name, v) in positive {
            if !v.is_finite() {
                return Err(invalid(name, format!("must be a finite number, got {v}")));
            }
            if v <= 0.0 {
                return Err(invalid(name, format!("must be positive, got {v}")));
            }
        }
        let angles = [
            ("base_pair_half_angle_deg", self.base_pair_half_angle_deg),
            ("top_pair_half_angle_deg", self.top_pair_half_angle_deg),
        ];
        for (name, v) in angles {
            if !v.is_finite() {
                return Err(invalid(name, format!("must be a finite number, got {v}")));
            }
            if !(v > 0.0 && v < 60.0) {
                return Err(invalid(
                    name,
                    format!("must lie strictly between 0° and 60° (or joints coincide), got {v}°"),
                ));
            }
        }
        if self.min_length_mm >= self.max_length_mm {
            return Err(invalid(
                "min_length_mm",
                format!(
                    "must be less than max_length_mm ({} mm), got {} mm",
                    self.max_length_mm, self.min_length_mm
                ),
            ));
        }
        let home = self.home_leg_length_mm();
        if !(home > self.min_length_mm && home < self.max_length_mm) {
            return Err(invalid(
                "home_height_mm",
                format!(
                    "puts the legs at {home:.3} mm at home, outside the stroke \
                     ({} mm, {} mm)",
                    self.min_length_mm, self.max_length_mm
                ),
            ));
        }
        let (base, top) = (self.base_joints(), self.top_joints());
        let jac = self.jacobian(&PlatformPose::HOME, &base, &top);
        if let Err((column, pivot)) = solve6(jac, [0.0; 6]) {
            return Err(StewartError::InvalidGeometry {
                field: if prefix.is_empty() {
                    ".".to_owned()
                } else {
                    prefix.to_owned()
                },
                reason: format!(
                    "the layout is singular at the home pose (column {column}, pivot {pivot:e})"
                ),
            });
        }
        Ok(())
    }

    /// The base joint centres in the base frame (z = 0, z up toward the top plate), mm;
    /// layout in the module docs.
    pub fn base_joints(&self) -> [DVec3; 6] {
        let a = self.base_pair_half_angle_deg;
        circle_points(
            self.base_radius_mm,
            [-a, a, 120.0 - a, 120.0 + a, 240.0 - a, 240.0 + a],
        )
    }

    /// The top joint centres in the top-plate frame (z = 0, z away from the base at
    /// home), mm; each pair is rotated 60° from a base pair (module docs).
    pub fn top_joints(&self) -> [DVec3; 6] {
        let a = self.top_pair_half_angle_deg;
        circle_points(
            self.top_radius_mm,
            [
                -60.0 + a,
                60.0 - a,
                60.0 + a,
                180.0 - a,
                180.0 + a,
                300.0 - a,
            ],
        )
    }

    /// The length of every leg at the home pose, mm.
    pub fn home_leg_length_mm(&self) -> f64 {
        let b = self.base_joints()[0];
        let t = self.top_joints()[0] + DVec3::Z * self.home_height_mm;
        (t - b).length()
    }

    /// The top joint centres at `pose`, in the base frame, mm.
    pub fn top_joints_in_base(&self, pose: &PlatformPose) -> [DVec3; 6] {
        self.top_in_base(pose, &self.top_joints())
    }

    /// [`Self::top_joints_in_base`] with the top joints given (from [`Self::top_joints`]:
    /// callers that command every step keep them rather than recompute their sines).
    pub(crate) fn top_in_base(&self, pose: &PlatformPose, top: &[DVec3; 6]) -> [DVec3; 6] {
        let origin = DVec3::Z * self.home_height_mm + pose.translation_mm;
        top.map(|p| origin + pose.rotation * p)
    }

    /// Inverse kinematics: the six leg lengths (joint centre to joint centre) at `pose`,
    /// mm, exact. `pose.rotation` must be a unit quaternion; a non-finite pose gives
    /// non-finite lengths, so use [`Self::check`] or [`Self::reachable`] on poses that
    /// are not known to be good.
    pub fn leg_lengths(&self, pose: &PlatformPose) -> [f64; 6] {
        self.leg_lengths_with(pose, &self.joints())
    }

    /// [`Self::base_joints`] and [`Self::top_joints`].
    pub fn joints(&self) -> JointCircles {
        JointCircles {
            base: self.base_joints(),
            top: self.top_joints(),
        }
    }

    /// [`Self::leg_lengths`] with the joint circles given (the same numbers).
    pub fn leg_lengths_with(&self, pose: &PlatformPose, joints: &JointCircles) -> [f64; 6] {
        let top = self.top_in_base(pose, &joints.top);
        std::array::from_fn(|i| (top[i] - joints.base[i]).length())
    }

    /// [`Self::leg_lengths_with`], or an error when one is not finite (a geometry that was
    /// never validated).
    fn finite_leg_lengths(
        &self,
        pose: &PlatformPose,
        joints: &JointCircles,
    ) -> Result<[f64; 6], StewartError> {
        let lengths = self.leg_lengths_with(pose, joints);
        match lengths.iter().position(|l| !l.is_finite()) {
            None => Ok(lengths),
            Some(i) => Err(StewartError::NonFinite {
                input: format!("leg_lengths[{i}] (is the geometry validated?)"),
            }),
        }
    }

    /// Unit leg directions from base joint to top joint at `pose`, base frame (a leg of
    /// zero length, which no valid geometry reaches, gives the zero vector).
    pub fn leg_vectors(&self, pose: &PlatformPose) -> [DVec3; 6] {
        let base = self.base_joints();
        let top = self.top_joints_in_base(pose);
        std::array::from_fn(|i| (top[i] - base[i]).normalize_or_zero())
    }

    /// `L_i(pose) − lengths_i`, mm.
    fn residuals(
        &self,
        pose: &PlatformPose,
        lengths: &[f64; 6],
        base: &[DVec3; 6],
        top: &[DVec3; 6],
    ) -> [f64; 6] {
        let p = self.top_in_base(pose, top);
        std::array::from_fn(|i| (p[i] - base[i]).length() - lengths[i])
    }

    /// The Jacobian of the leg lengths with respect to `(Δt, ρ·Δθ)`, with Δt the
    /// translation (mm), Δθ a small rotation vector applied in the base frame on the left
    /// of the pose's rotation (rad) and ρ the top radius, so all entries are dimensionless
    /// and at most 1: row `i` is `[u_i, (r_i × u_i)/ρ]`, `u_i` the unit leg vector, `r_i`
    /// the top joint's offset from the top frame origin in the base frame.
    fn jacobian(&self, pose: &PlatformPose, base: &[DVec3; 6], top: &[DVec3; 6]) -> [[f64; 6]; 6] {
        let rho = self.top_radius_mm;
        std::array::from_fn(|i| {
            let r = pose.rotation * top[i];
            let p = DVec3::Z * self.home_height_mm + pose.translation_mm + r;
            let u = (p - base[i]).normalize_or_zero();
            let m = r.cross(u) / rho;
            [u.x, u.y, u.z, m.x, m.y, m.z]
        })
    }

    /// Forward kinematics: the pose whose legs have `lengths` (mm), found by
    /// Newton-Raphson from `guess` (the previous pose when tracking, else
    /// [`PlatformPose::HOME`]). Each step solves the 6×6 linear system of the leg-length
    /// Jacobian (translation and a small rotation, [`Self::leg_vectors`]), applies the
    /// rotation on the left and renormalizes the quaternion; a step that does not reduce
    /// the residuals is halved. Stops when every leg is within [`FK_TOLERANCE_MM`], or
    /// fails after [`FK_MAX_ITERATIONS`] steps.
    ///
    /// A 6-6 platform has several assembly modes for one set of lengths: this returns the
    /// one Newton reaches from `guess`, which is the nearby one for a nearby guess.
    pub fn forward(
        &self,
        lengths: &[f64; 6],
        guess: &PlatformPose,
    ) -> Result<PlatformPose, StewartError> {
        for (i, &l) in lengths.iter().enumerate() {
            if !l.is_finite() {
                return Err(StewartError::NonFinite {
                    input: format!("lengths[{i}]"),
                });
            }
            if l <= 0.0 {
                return Err(StewartError::InvalidInput {
                    input: format!("lengths[{i}]"),
                    reason: format!("must be positive, got {l} mm"),
                });
            }
        }
        if !guess.translation_mm.is_finite() {
            return Err(StewartError::NonFinite {
                input: "guess.translation_mm".to_owned(),
            });
        }
        if !guess.rotation.is_finite() {
            return Err(StewartError::NonFinite {
                input: "guess.rotation".to_owned(),
            });
        }
        let norm = guess.rotation.length();
        if norm <= 1e-12 {
            return Err(StewartError::InvalidInput {
                input: "guess.rotation".to_owned(),
                reason: format!("must be a non-zero quaternion, its length is {norm}"),
            });
        }
        let (base, top) = (self.base_joints(), self.top_joints());
        let rho = self.top_radius_mm;
        let mut pose = PlatformPose::new(guess.translation_mm, guess.rotation / norm);
        let mut res = self.residuals(&pose, lengths, &base, &top);
        for iteration in 0..FK_MAX_ITERATIONS {
            if worst(&res).1.abs() < FK_TOLERANCE_MM {
                return Ok(pose);
            }
            let jac = self.jacobian(&pose, &base, &top);
            let step = solve6(jac, res.map(|r| -r)).map_err(|(column, pivot)| {
                StewartError::SingularJacobian {
                    iteration,
                    column,
                    pivot,
                }
            })?;
            if let Some(column) = step.iter().position(|x| !x.is_finite()) {
                return Err(StewartError::SingularJacobian {
                    iteration,
                    column,
                    pivot: f64::NAN,
                });
            }
            let dt = DVec3::new(step[0], step[1], step[2]);
            let dtheta = DVec3::new(step[3], step[4], step[5]) / rho;
            let before = sum_squares(&res);
            let mut scale = 1.0;
            for halving in 0..=MAX_STEP_HALVINGS {
                let rotation =
                    (DQuat::from_scaled_axis(dtheta * scale) * pose.rotation).normalize();
                let candidate = PlatformPose::new(pose.translation_mm + dt * scale, rotation);
                let r = self.residuals(&candidate, lengths, &base, &top);
                if sum_squares(&r) < before || halving == MAX_STEP_HALVINGS {
                    pose = candidate;
                    res = r;
                    break;
                }
                scale *= 0.5;
            }
        }
        let (leg, residual_mm) = worst(&res);
        if residual_mm.abs() < FK_TOLERANCE_MM {
            return Ok(pose);
        }
        Err(StewartError::NoConvergence {
            iterations: FK_MAX_ITERATIONS,
            leg,
            residual_mm,
        })
    }

    /// The leg command for `pose`: the inverse-kinematics lengths clamped to the stroke,
    /// then, when `previous_lengths` (the last command, mm) is given, to
    /// `max_leg_speed_mm_s · dt_s` from it. Every clamp is listed in
    /// [`LegCommand::events`]; none is silent. When the previous lengths are inside the
    /// stroke, so is the command. `dt_s` (s) must be positive when `previous_lengths` is
    /// given and is ignored otherwise.
    ///
    /// Errors on a non-finite pose or previous length, a non-unit quaternion, or a bad
    /// `dt_s`: a NaN never reaches a motor.
    pub fn check(
        &self,
        pose: &PlatformPose,
        previous_lengths: Option<&[f64; 6]>,
        dt_s: f64,
    ) -> Result<LegCommand, StewartError> {
        self.check_with(pose, previous_lengths, dt_s, &self.joints())
    }

    /// [`Self::check`] with the joint circles given (the same numbers).
    pub(crate) fn check_with(
        &self,
        pose: &PlatformPose,
        previous_lengths: Option<&[f64; 6]>,
        dt_s: f64,
        joints: &JointCircles,
    ) -> Result<LegCommand, StewartError> {
        pose.check("pose")?;
        if let Some(prev) = previous_lengths {
            for (i, p) in prev.iter().enumerate() {
                if !p.is_finite() {
                    return Err(StewartError::NonFinite {
                        input: format!("previous_lengths[{i}]"),
                    });
                }
            }
            if !dt_s.is_finite() {
                return Err(StewartError::NonFinite {
                    input: "dt_s".to_owned(),
                });
            }
            if dt_s <= 0.0 {
                return Err(StewartError::InvalidInput {
                    input: "dt_s".to_owned(),
                    reason: format!("must be positive, got {dt_s} s"),
                });
            }
        }
        let requested = self.finite_leg_lengths(pose, joints)?;
        let mut lengths = requested;
        let mut events = Vec::new();
        for (leg, l) in lengths.iter_mut().enumerate() {
            let limit = if *l < self.min_length_mm {
                Some(self.min_length_mm)
            } else if *l > self.max_length_mm {
                Some(self.max_length_mm)
            } else {
                None
            };
            if let Some(limit_mm) = limit {
                events.push(LimitEvent {
                    leg,
                    kind: LimitKind::Stroke {
                        requested_mm: *l,
                        limit_mm,
                    },
                });
                *l = limit_mm;
            }
            if let Some(prev) = previous_lengths {
                let max_step = self.max_leg_speed_mm_s * dt_s;
                let delta = *l - prev[leg];
                if delta.abs() > max_step {
                    events.push(LimitEvent {
                        leg,
                        kind: LimitKind::Speed {
                            requested_mm_s: delta / dt_s,
                            limit_mm_s: self.max_leg_speed_mm_s,
                        },
                    });
                    *l = prev[leg] + max_step.copysign(delta);
                }
            }
        }
        Ok(LegCommand {
            requested_mm: requested,
            lengths_mm: lengths,
            events,
        })
    }

    /// `Ok` when every leg at `pose` is within the stroke (ends included); otherwise
    /// [`StewartError::OutOfStroke`] names the leg furthest out, by how much, and how many
    /// legs are out.
    pub fn reachable(&self, pose: &PlatformPose) -> Result<(), StewartError> {
        self.reachable_with(pose, &self.joints())
    }

    /// [`Self::reachable`] with the joint circles given ([`Self::joints`]; the same
    /// answer).
    pub fn reachable_with(
        &self,
        pose: &PlatformPose,
        joints: &JointCircles,
    ) -> Result<(), StewartError> {
        pose.check("pose")?;
        let lengths = self.finite_leg_lengths(pose, joints)?;
        let mut worst: Option<(usize, f64, f64, StrokeEnd, f64)> = None;
        let mut legs_out = 0;
        for (leg, &l) in lengths.iter().enumerate() {
            let out = if l < self.min_length_mm {
                Some((self.min_length_mm, StrokeEnd::Min, self.min_length_mm - l))
            } else if l > self.max_length_mm {
                Some((self.max_length_mm, StrokeEnd::Max, l - self.max_length_mm))
            } else {
                None
            };
            if let Some((limit, end, excess)) = out {
                legs_out += 1;
                if worst.is_none_or(|w| excess > w.4) {
                    worst = Some((leg, l, limit, end, excess));
                }
            }
        }
        match worst {
            None => Ok(()),
            Some((leg, length_mm, limit_mm, end, excess_mm)) => Err(StewartError::OutOfStroke {
                leg,
                length_mm,
                limit_mm,
                end,
                excess_mm,
                legs_out,
            }),
        }
    }
}

#[cfg(test)]
mod tests;
