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

    fn top_in_base(&self, pose: &PlatformPose, top: &[DVec3; 6]) -> [DVec3; 6] {
        let origin = DVec3::Z * self.home_height_mm + pose.translation_mm;
        top.map(|p| origin + pose.rotation * p)
    }

    /// Inverse kinematics: the six leg lengths (joint centre to joint centre) at `pose`,
    /// mm, exact. `pose.rotation` must be a unit quaternion; a non-finite pose gives
    /// non-finite lengths, so use [`Self::check`] or [`Self::reachable`] on poses that
    /// are not known to be good.
    pub fn leg_lengths(&self, pose: &PlatformPose) -> [f64; 6] {
        let base = self.base_joints();
        let top = self.top_joints_in_base(pose);
        std::array::from_fn(|i| (top[i] - base[i]).length())
    }

    /// [`Self::leg_lengths`], or an error when one is not finite (a geometry that was
    /// never validated).
    fn finite_leg_lengths(&self, pose: &PlatformPose) -> Result<[f64; 6], StewartError> {
        let lengths = self.leg_lengths(pose);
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
        let requested = self.finite_leg_lengths(pose)?;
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
        pose.check("pose")?;
        let lengths = self.finite_leg_lengths(pose)?;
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
mod tests {
    use super::*;
    use glam::DMat3;

    /// The angle of the rotation between two unit quaternions, degrees.
    fn rotation_angle_deg(a: DQuat, b: DQuat) -> f64 {
        let d = a * b.conjugate();
        // atan2 of the vector part against |w|: accurate near zero, unlike acos(w).
        2.0 * d.xyz().length().atan2(d.w.abs()).to_degrees()
    }

    /// xorshift64*: a small deterministic generator for the property tests.
    struct Rng(u64);

    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        /// Uniform in [-1, 1).
        fn unit(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
        fn sym(&mut self, half: f64) -> f64 {
            half * self.unit()
        }
        /// A direction uniform on the sphere (rejection from the cube).
        fn direction(&mut self) -> DVec3 {
            loop {
                let v = DVec3::new(self.unit(), self.unit(), self.unit());
                let n = v.length();
                if n > 1e-3 && n <= 1.0 {
                    return v / n;
                }
            }
        }
        fn pose(&mut self, mm: f64, deg: f64) -> PlatformPose {
            let t = DVec3::new(self.sym(mm), self.sym(mm), self.sym(mm));
            PlatformPose::from_rpy_deg(t, self.sym(deg), self.sym(deg), self.sym(deg))
        }
    }

    fn g() -> StewartGeometry {
        StewartGeometry::default()
    }

    fn assert_close_pose(a: &PlatformPose, b: &PlatformPose, what: &str) {
        let dt = (a.translation_mm - b.translation_mm).length();
        let da = rotation_angle_deg(a.rotation, b.rotation);
        assert!(
            dt < 1e-6 && da < 1e-6,
            "{what}: {dt:e} mm, {da:e}°: {a:?} vs {b:?}"
        );
    }

    #[test]
    fn default_geometry_is_valid() {
        g().validate("chaser.platform").unwrap();
        assert!((g().home_leg_length_mm() - 385.2998833626763).abs() < 1e-9);
    }

    #[test]
    fn joint_layout_is_the_classic_6_6() {
        let g = g();
        let (b, t) = (g.base_joints(), g.top_joints());
        for i in 0..6 {
            assert!((b[i].length() - 250.0).abs() < 1e-12 && b[i].z == 0.0);
            assert!((t[i].length() - 180.0).abs() < 1e-12 && t[i].z == 0.0);
        }
        let az = |v: DVec3| v.y.atan2(v.x).to_degrees().rem_euclid(360.0);
        // Base pairs centred on 0°, 120°, 240°; top pairs on 60°, 180°, 300°.
        for k in 0..3 {
            let base_mid = az(b[2 * k] + b[2 * k + 1]);
            let top_mid = az(t[2 * k + 1] + t[(2 * k + 2) % 6]);
            assert!((base_mid - 120.0 * k as f64).abs() < 1e-9, "{base_mid}");
            assert!(
                (top_mid - (120.0 * k as f64 + 60.0)).abs() < 1e-9,
                "{top_mid}"
            );
            let sep = (az(b[2 * k + 1]) - az(b[2 * k])).rem_euclid(360.0);
            assert!((sep - 20.0).abs() < 1e-9, "{sep}");
        }
    }

    #[test]
    fn home_pose_gives_equal_leg_lengths() {
        let g = g();
        let l = g.leg_lengths(&PlatformPose::HOME);
        for &x in &l {
            assert!((x - l[0]).abs() < 1e-12, "{l:?}");
            assert!((x - g.home_leg_length_mm()).abs() < 1e-12);
        }
        let odd = StewartGeometry {
            base_pair_half_angle_deg: 7.0,
            top_pair_half_angle_deg: 23.0,
            ..g
        };
        let lo = odd.leg_lengths(&PlatformPose::HOME);
        assert!(lo.iter().all(|x| (x - lo[0]).abs() < 1e-12), "{lo:?}");
        // Leg vectors are unit, point up, and join the joints.
        let base = g.base_joints();
        let top = g.top_joints_in_base(&PlatformPose::HOME);
        for (i, u) in g.leg_vectors(&PlatformPose::HOME).iter().enumerate() {
            assert!((u.length() - 1.0).abs() < 1e-12 && u.z > 0.0);
            assert!((base[i] + *u * l[0] - top[i]).length() < 1e-9);
        }
    }

    #[test]
    fn rpy_is_zyx_and_round_trips() {
        let mut rng = Rng(0x1234_5678_9abc_def1);
        for _ in 0..500 {
            let (r, p, y) = (rng.sym(170.0), rng.sym(85.0), rng.sym(170.0));
            let pose = PlatformPose::from_rpy_deg(DVec3::ZERO, r, p, y);
            let m = DMat3::from_rotation_z(y.to_radians())
                * DMat3::from_rotation_y(p.to_radians())
                * DMat3::from_rotation_x(r.to_radians());
            let q = DMat3::from_quat(pose.rotation);
            for c in 0..3 {
                assert!((q.col(c) - m.col(c)).length() < 1e-12);
            }
            let (r2, p2, y2) = pose.rpy_deg();
            assert!(
                (r - r2).abs() < 1e-9 && (p - p2).abs() < 1e-9 && (y - y2).abs() < 1e-9,
                "{r} {p} {y} vs {r2} {p2} {y2}"
            );
        }
    }

    #[test]
    fn inverse_kinematics_matches_the_pose_definition() {
        // A pure rise by dz: every leg is the hypotenuse of the home horizontal offset
        // and the new height.
        let g = g();
        let b = g.base_joints()[0];
        let t = g.top_joints()[0];
        let horizontal = (t - b).length();
        let l = g.leg_lengths(&PlatformPose::new(DVec3::Z * 25.0, DQuat::IDENTITY));
        let expect = (horizontal * horizontal + 375.0f64 * 375.0).sqrt();
        assert!(
            l.iter().all(|x| (x - expect).abs() < 1e-9),
            "{l:?} vs {expect}"
        );
        // A yaw is a rotation of the top joints about z.
        let pose = PlatformPose::from_rpy_deg(DVec3::ZERO, 0.0, 0.0, 30.0);
        let top = g.top_joints_in_base(&pose);
        let rot = DMat3::from_rotation_z(30f64.to_radians());
        for (got, p) in top.iter().zip(g.top_joints()) {
            let want = rot * p + DVec3::Z * 350.0;
            assert!((*got - want).length() < 1e-9);
        }
    }

    #[test]
    fn ik_fk_round_trip_within_40_mm_and_10_deg_from_home() {
        let g = g();
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut poses: Vec<PlatformPose> = (0..2000).map(|_| rng.pose(40.0, 10.0)).collect();
        // The 64 corners of the box.
        for bits in 0..64u32 {
            let s = |k: u32| if bits & (1 << k) != 0 { 1.0 } else { -1.0 };
            poses.push(PlatformPose::from_rpy_deg(
                DVec3::new(40.0 * s(0), 40.0 * s(1), 40.0 * s(2)),
                10.0 * s(3),
                10.0 * s(4),
                10.0 * s(5),
            ));
        }
        for pose in &poses {
            let lengths = g.leg_lengths(pose);
            let back = g.forward(&lengths, &PlatformPose::HOME).unwrap();
            assert_close_pose(&back, pose, "from home");
            let again = g.leg_lengths(&back);
            for i in 0..6 {
                assert!((again[i] - lengths[i]).abs() < FK_TOLERANCE_MM);
            }
        }
    }

    #[test]
    fn fk_tracks_from_the_previous_pose_over_the_design_envelope() {
        // The envelope the default stroke is sized for: 60 mm any way, 15° about any axis.
        let g = g();
        let mut rng = Rng(42);
        for _ in 0..1000 {
            let t = rng.direction() * 60.0 * rng.unit().abs();
            let q = DQuat::from_axis_angle(rng.direction(), rng.sym(15f64.to_radians()));
            let pose = PlatformPose::new(t, q);
            g.reachable(&pose).unwrap();
            let lengths = g.leg_lengths(&pose);
            let back = g.forward(&lengths, &PlatformPose::HOME).unwrap();
            assert_close_pose(&back, &pose, "envelope from home");
            // A guess 2 mm / 0.5° off, as when tracking at 0.04 s.
            let near = PlatformPose::new(
                t + rng.direction() * 2.0,
                DQuat::from_axis_angle(rng.direction(), 0.5f64.to_radians()) * q,
            );
            let back = g.forward(&lengths, &near).unwrap();
            assert_close_pose(&back, &pose, "envelope from near");
        }
    }

    #[test]
    fn default_workspace_covers_60_mm_and_15_deg() {
        let g = g();
        let mut rng = Rng(7);
        // Corner cases: 60 mm along each axis with 15° about each axis, both signs.
        for a in 0..3 {
            for b in 0..3 {
                for s in [-1.0, 1.0] {
                    for s2 in [-1.0, 1.0] {
                        let t = DVec3::AXES[a] * 60.0 * s;
                        let q = DQuat::from_axis_angle(DVec3::AXES[b], s2 * 15f64.to_radians());
                        g.reachable(&PlatformPose::new(t, q)).unwrap();
                    }
                }
            }
        }
        // Full sphere of 60 mm, full 15° rotations about random axes.
        for _ in 0..20_000 {
            let t = rng.direction() * 60.0;
            let q = DQuat::from_axis_angle(rng.direction(), 15f64.to_radians());
            g.reachable(&PlatformPose::new(t, q)).unwrap();
        }
        // Single-axis reach, found by bisection (printed with --nocapture).
        let reach = |f: &dyn Fn(f64) -> PlatformPose, hi: f64| {
            let (mut lo, mut hi) = (0.0, hi);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if g.reachable(&f(mid)).is_ok() {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            lo
        };
        for (a, name) in ["x", "y", "z"].iter().enumerate() {
            for (s, sign) in [(1.0, '+'), (-1.0, '-')] {
                let mm = reach(
                    &|v| PlatformPose::new(DVec3::AXES[a] * v * s, DQuat::IDENTITY),
                    400.0,
                );
                let deg = reach(
                    &|v| {
                        PlatformPose::new(
                            DVec3::ZERO,
                            DQuat::from_axis_angle(DVec3::AXES[a], (v * s).to_radians()),
                        )
                    },
                    120.0,
                );
                eprintln!("reach along {sign}{name}: {mm:.1} mm, about it: {deg:.1}°");
                assert!(mm >= 60.0 && deg >= 15.0);
            }
        }
    }

    #[test]
    fn check_reports_stroke_clamps() {
        let g = g();
        // 200 mm up: every leg past the maximum.
        let pose = PlatformPose::new(DVec3::Z * 200.0, DQuat::IDENTITY);
        let cmd = g.check(&pose, None, 0.0).unwrap();
        assert_eq!(cmd.events.len(), 6);
        for (leg, e) in cmd.events.iter().enumerate() {
            assert_eq!(e.leg, leg);
            match e.kind {
                LimitKind::Stroke {
                    requested_mm,
                    limit_mm,
                } => {
                    assert_eq!(limit_mm, 500.0);
                    assert_eq!(requested_mm, cmd.requested_mm[leg]);
                    assert!(requested_mm > 500.0);
                }
                other => panic!("{other:?}"),
            }
            assert_eq!(cmd.lengths_mm[leg], 500.0);
        }
        // 200 mm down: every leg below the minimum.
        let pose = PlatformPose::new(DVec3::Z * -200.0, DQuat::IDENTITY);
        let cmd = g.check(&pose, None, 0.0).unwrap();
        assert!(cmd.lengths_mm.iter().all(|&l| l == 270.0));
        assert!(cmd.events.iter().all(|e| matches!(
            e.kind,
            LimitKind::Stroke { limit_mm, requested_mm } if limit_mm == 270.0 && requested_mm < 270.0
        )));
        // A big yaw: some legs long, some short; each clamped leg reported once.
        let pose = PlatformPose::from_rpy_deg(DVec3::ZERO, 0.0, 0.0, 80.0);
        let cmd = g.check(&pose, None, 0.0).unwrap();
        assert!(cmd.is_clamped());
        for leg in 0..6 {
            let r = cmd.requested_mm[leg];
            let clamped = r.clamp(270.0, 500.0);
            assert_eq!(cmd.lengths_mm[leg], clamped);
            assert_eq!(cmd.events.iter().any(|e| e.leg == leg), r != clamped);
        }
        // Inside the stroke: no events, the command is the request.
        let pose = PlatformPose::from_rpy_deg(DVec3::new(30.0, -20.0, 40.0), 5.0, -5.0, 10.0);
        let cmd = g.check(&pose, None, 0.0).unwrap();
        assert!(!cmd.is_clamped());
        assert_eq!(cmd.lengths_mm, cmd.requested_mm);
        assert_eq!(cmd.requested_mm, g.leg_lengths(&pose));
    }

    #[test]
    fn check_reports_speed_clamps() {
        let g = g();
        let home = g.leg_lengths(&PlatformPose::HOME);
        // 10 mm up in 10 ms needs ~900 mm/s per leg; the limit allows 1 mm per step.
        let pose = PlatformPose::new(DVec3::Z * 10.0, DQuat::IDENTITY);
        let cmd = g.check(&pose, Some(&home), 0.01).unwrap();
        assert_eq!(cmd.events.len(), 6);
        for (leg, e) in cmd.events.iter().enumerate() {
            assert_eq!(e.leg, leg);
            let want = (cmd.requested_mm[leg] - home[leg]) / 0.01;
            match e.kind {
                LimitKind::Speed {
                    requested_mm_s,
                    limit_mm_s,
                } => {
                    assert!((requested_mm_s - want).abs() < 1e-9 && requested_mm_s > 100.0);
                    assert_eq!(limit_mm_s, 100.0);
                }
                other => panic!("{other:?}"),
            }
            assert!((cmd.lengths_mm[leg] - (home[leg] + 1.0)).abs() < 1e-12);
        }
        // Retracting is clamped the same way, with a negative requested speed.
        let pose = PlatformPose::new(DVec3::Z * -10.0, DQuat::IDENTITY);
        let cmd = g.check(&pose, Some(&home), 0.01).unwrap();
        assert!(
            cmd.lengths_mm
                .iter()
                .zip(&home)
                .all(|(l, h)| (l - (h - 1.0)).abs() < 1e-12)
        );
        assert!(cmd.events.iter().all(
            |e| matches!(e.kind, LimitKind::Speed { requested_mm_s, .. } if requested_mm_s < -100.0)
        ));
        // Slow enough: no events.
        let pose = PlatformPose::new(DVec3::Z * 0.5, DQuat::IDENTITY);
        let cmd = g.check(&pose, Some(&home), 0.01).unwrap();
        assert!(!cmd.is_clamped());
        // Out of stroke and too fast: both reported, stroke first, and the command stays
        // inside the stroke.
        let near_max = [499.5; 6];
        let pose = PlatformPose::new(DVec3::Z * 200.0, DQuat::IDENTITY);
        let cmd = g.check(&pose, Some(&near_max), 0.01).unwrap();
        assert_eq!(cmd.events.len(), 6);
        assert!(
            cmd.events
                .iter()
                .all(|e| matches!(e.kind, LimitKind::Stroke { .. }))
        );
        assert!(cmd.lengths_mm.iter().all(|&l| l == 500.0));
        let far = [300.0; 6];
        let cmd = g.check(&pose, Some(&far), 0.001).unwrap();
        assert_eq!(cmd.events.len(), 12);
        for leg in 0..6 {
            assert!(matches!(cmd.events[2 * leg].kind, LimitKind::Stroke { .. }));
            assert!(matches!(
                cmd.events[2 * leg + 1].kind,
                LimitKind::Speed { requested_mm_s, .. } if (requested_mm_s - 200_000.0).abs() < 1e-6
            ));
            assert!((cmd.lengths_mm[leg] - 300.1).abs() < 1e-9);
        }
    }

    #[test]
    fn reachable_names_the_worst_leg_and_the_excess() {
        let g = g();
        g.reachable(&PlatformPose::HOME).unwrap();
        let pose = PlatformPose::from_rpy_deg(DVec3::new(250.0, 0.0, 0.0), 0.0, 0.0, 20.0);
        let lengths = g.leg_lengths(&pose);
        let err = g.reachable(&pose).unwrap_err();
        let StewartError::OutOfStroke {
            leg,
            length_mm,
            limit_mm,
            end,
            excess_mm,
            legs_out,
        } = err.clone()
        else {
            panic!("{err}");
        };
        let expected_out = lengths
            .iter()
            .filter(|&&l| !(270.0..=500.0).contains(&l))
            .count();
        assert_eq!(legs_out, expected_out);
        assert_eq!(length_mm, lengths[leg]);
        let max_excess = lengths
            .iter()
            .map(|&l| (270.0 - l).max(l - 500.0))
            .fold(f64::MIN, f64::max);
        assert!((excess_mm - max_excess).abs() < 1e-12 && excess_mm > 0.0);
        match end {
            StrokeEnd::Min => assert!(limit_mm == 270.0 && length_mm < 270.0),
            StrokeEnd::Max => assert!(limit_mm == 500.0 && length_mm > 500.0),
        }
        let msg = err.to_string();
        assert!(
            msg.contains(&format!("leg {leg}")) && msg.contains("mm"),
            "{msg}"
        );
    }

    #[test]
    fn validate_names_fields_and_reasons() {
        let base = g();
        let cases: Vec<(StewartGeometry, &str, &str)> = vec![
            (
                StewartGeometry {
                    base_radius_mm: f64::NAN,
                    ..base
                },
                "base_radius_mm",
                "finite",
            ),
            (
                StewartGeometry {
                    top_radius_mm: -1.0,
                    ..base
                },
                "top_radius_mm",
                "positive",
            ),
            (
                StewartGeometry {
                    home_height_mm: 0.0,
                    ..base
                },
                "home_height_mm",
                "positive",
            ),
            (
                StewartGeometry {
                    min_length_mm: 0.0,
                    ..base
                },
                "min_length_mm",
                "positive",
            ),
            (
                StewartGeometry {
                    max_length_mm: f64::INFINITY,
                    ..base
                },
                "max_length_mm",
                "finite",
            ),
            (
                StewartGeometry {
                    max_leg_speed_mm_s: -5.0,
                    ..base
                },
                "max_leg_speed_mm_s",
                "positive",
            ),
            (
                StewartGeometry {
                    base_pair_half_angle_deg: 0.0,
                    ..base
                },
                "base_pair_half_angle_deg",
                "60°",
            ),
            (
                StewartGeometry {
                    top_pair_half_angle_deg: 60.0,
                    ..base
                },
                "top_pair_half_angle_deg",
                "60°",
            ),
            (
                StewartGeometry {
                    top_pair_half_angle_deg: f64::NAN,
                    ..base
                },
                "top_pair_half_angle_deg",
                "finite",
            ),
            (
                StewartGeometry {
                    min_length_mm: 500.0,
                    ..base
                },
                "min_length_mm",
                "less than",
            ),
            (
                StewartGeometry {
                    min_length_mm: 600.0,
                    ..base
                },
                "min_length_mm",
                "less than",
            ),
            (
                StewartGeometry {
                    home_height_mm: 600.0,
                    ..base
                },
                "home_height_mm",
                "stroke",
            ),
            (
                StewartGeometry {
                    home_height_mm: 100.0,
                    ..base
                },
                "home_height_mm",
                "stroke",
            ),
        ];
        for (geom, field, reason) in cases {
            let err = geom.validate("chaser.platform").unwrap_err();
            let msg = err.to_string();
            match &err {
                StewartError::InvalidGeometry { field: f, .. } => {
                    assert_eq!(f, &format!("chaser.platform.{field}"), "{msg}");
                }
                other => panic!("{other:?}"),
            }
            assert!(msg.contains(reason), "{msg}");
        }
        let err = StewartGeometry {
            base_radius_mm: -3.0,
            ..base
        }
        .validate("")
        .unwrap_err();
        assert!(err.to_string().starts_with("`base_radius_mm`"), "{err}");
    }

    #[test]
    fn serde_uses_unit_keys_and_rejects_unknown_fields() {
        let json = serde_json::to_string(&g()).unwrap();
        for key in [
            "base_radius_mm",
            "top_radius_mm",
            "base_pair_half_angle_deg",
            "top_pair_half_angle_deg",
            "home_height_mm",
            "min_length_mm",
            "max_length_mm",
            "max_leg_speed_mm_s",
        ] {
            assert!(json.contains(key), "{json}");
        }
        let back: StewartGeometry = serde_json::from_str(&json).unwrap();
        assert_eq!(back, g());
        let extra = json.replace('}', ",\"stroke_mm\":3}");
        let err = serde_json::from_str::<StewartGeometry>(&extra).unwrap_err();
        assert!(err.to_string().contains("stroke_mm"), "{err}");
    }

    #[test]
    fn nan_inputs_give_errors_not_panics() {
        let g = g();
        let home = g.leg_lengths(&PlatformPose::HOME);
        let mut bad = home;
        bad[3] = f64::NAN;
        assert_eq!(
            g.forward(&bad, &PlatformPose::HOME),
            Err(StewartError::NonFinite {
                input: "lengths[3]".into()
            })
        );
        bad[3] = -1.0;
        assert!(matches!(
            g.forward(&bad, &PlatformPose::HOME),
            Err(StewartError::InvalidInput { input, .. }) if input == "lengths[3]"
        ));
        let nan_t = PlatformPose::new(DVec3::new(0.0, f64::NAN, 0.0), DQuat::IDENTITY);
        let nan_q = PlatformPose::new(DVec3::ZERO, DQuat::from_xyzw(0.0, f64::NAN, 0.0, 1.0));
        let zero_q = PlatformPose::new(DVec3::ZERO, DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0));
        assert!(matches!(
            g.forward(&home, &nan_t),
            Err(StewartError::NonFinite { .. })
        ));
        assert!(matches!(
            g.forward(&home, &nan_q),
            Err(StewartError::NonFinite { .. })
        ));
        assert!(matches!(
            g.forward(&home, &zero_q),
            Err(StewartError::InvalidInput { .. })
        ));
        for pose in [nan_t, nan_q] {
            assert!(matches!(
                g.check(&pose, None, 0.04),
                Err(StewartError::NonFinite { .. })
            ));
            assert!(matches!(
                g.reachable(&pose),
                Err(StewartError::NonFinite { .. })
            ));
        }
        assert!(matches!(
            g.check(&zero_q, None, 0.04),
            Err(StewartError::InvalidInput { .. })
        ));
        let p = PlatformPose::HOME;
        let mut prev = home;
        prev[5] = f64::INFINITY;
        assert_eq!(
            g.check(&p, Some(&prev), 0.04),
            Err(StewartError::NonFinite {
                input: "previous_lengths[5]".into()
            })
        );
        assert!(matches!(
            g.check(&p, Some(&home), f64::NAN),
            Err(StewartError::NonFinite { .. })
        ));
        assert!(matches!(
            g.check(&p, Some(&home), 0.0),
            Err(StewartError::InvalidInput { .. })
        ));
        // With no previous lengths the time step is unused.
        assert!(g.check(&p, None, f64::NAN).is_ok());
        // A NaN geometry is caught by validate and does not panic anywhere.
        let nan_g = StewartGeometry {
            top_radius_mm: f64::NAN,
            ..g
        };
        assert!(nan_g.validate("p").is_err());
        assert!(nan_g.forward(&home, &PlatformPose::HOME).is_err());
        assert!(matches!(
            nan_g.reachable(&p),
            Err(StewartError::NonFinite { .. })
        ));
        assert!(matches!(
            nan_g.check(&p, None, 0.04),
            Err(StewartError::NonFinite { .. })
        ));
    }

    #[test]
    fn singular_and_unreachable_inputs_fail_cleanly() {
        let g = g();
        let home = g.leg_lengths(&PlatformPose::HOME);
        // Top plate in the base plane: every leg horizontal, the Jacobian has no z column.
        let flat = PlatformPose::new(DVec3::Z * -350.0, DQuat::IDENTITY);
        assert!(matches!(
            g.forward(&home, &flat),
            Err(StewartError::SingularJacobian { iteration: 0, .. })
        ));
        // Legs of 10 mm cannot join circles of 250 mm and 180 mm.
        let err = g.forward(&[10.0; 6], &PlatformPose::HOME).unwrap_err();
        assert!(
            matches!(
                err,
                StewartError::NoConvergence {
                    iterations: FK_MAX_ITERATIONS,
                    ..
                }
            ),
            "{err}"
        );
        assert!(solve6([[0.0; 6]; 6], [1.0; 6]).is_err());
    }

    #[test]
    fn solver_matches_a_known_system() {
        let mut rng = Rng(99);
        for _ in 0..200 {
            let a: [[f64; 6]; 6] = std::array::from_fn(|_| std::array::from_fn(|_| rng.unit()));
            let x: [f64; 6] = std::array::from_fn(|_| rng.sym(10.0));
            let b: [f64; 6] = std::array::from_fn(|i| (0..6).map(|k| a[i][k] * x[k]).sum());
            if let Ok(y) = solve6(a, b) {
                let r: [f64; 6] =
                    std::array::from_fn(|i| (0..6).map(|k| a[i][k] * y[k]).sum::<f64>() - b[i]);
                assert!(sum_squares(&r).sqrt() < 1e-9, "{r:?}");
            }
        }
        // A permutation needs pivoting: a zero on the diagonal.
        let mut p = [[0.0; 6]; 6];
        for i in 0..6 {
            p[i][(i + 1) % 6] = 1.0;
        }
        let y = solve6(p, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]).unwrap();
        assert_eq!(y, [6.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
    }
}
