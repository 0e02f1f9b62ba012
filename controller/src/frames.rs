//! The frames of the testbed and the one convention for maps between them (paper II-A,
//! III-A1, Fig. 6-7): a [`Transform<A, B>`] is `a_from_b`, it takes the coordinates of a
//! point in frame B to its coordinates in frame A, `p_a = R·p_b + t` (as cv-core's
//! `WorldToCamera` and rerun's `world_from_view` name theirs). Composition reads right to
//! left and the types check it: `nav_from_gear = nav_from_cam * cam_from_gear`.
//!
//! The frames, each a marker type:
//! - [`Nav`]: O1, the navigation frame, fixed to the chaser's base at the camera's optical
//!   centre: X1 toward the target, Z1 down (mm).
//! - [`Gear`]: O2, the landing gear's frame (the tire model's frame): origin at the
//!   circumcentre of the keypoints A, B, C, x2 from A toward the rear track, y2 toward B,
//!   z2 = x2 × y2 ([`crate::gear`]).
//! - [`Gripper`]: O3, the chaser's gripper frame ([`crate::guidance::ChaserPose`]).
//! - [`Cam`]: the camera frame, OpenCV's: x right, y down, z along the optical axis
//!   ([`crate::camera::Camera`]).
//! - [`Mount`]: the camera's true mount when it is off its nominal one (an extrinsic
//!   calibration error the controller does not know of); nominally it is O1.
//!
//! Poses keep the paper's parameters (position and the angles φ, θ, ψ) and give their map
//! with [`rotation_zyx_deg`], the one Rz(ψ)·Ry(θ)·Rx(φ) of both the gear's and the
//! chaser's pose.

use std::marker::PhantomData;
use std::ops::Mul;

use glam::{DMat3, DVec3};

/// O1, the navigation frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nav {}
/// O2, the landing gear's (and the tire model's) frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gear {}
/// O3, the chaser's gripper frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gripper {}
/// The camera frame (OpenCV: x right, y down, z forward).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cam {}
/// The camera's true (displaced) mount.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mount {}

/// `a_from_b`: a point's coordinates in B to its coordinates in A, `p_a = R·p_b + t`, with
/// `R` a rotation and `t` (mm) the origin of B in A.
pub struct Transform<A, B> {
    /// R: B's axes in A (column k is B's k-th axis).
    pub rotation: DMat3,
    /// t: B's origin in A, mm.
    pub translation_mm: DVec3,
    frames: PhantomData<fn(B) -> A>,
}

/// O2 in O1: the gear's pose.
pub type NavFromGear = Transform<Nav, Gear>;
/// O3 in O1: the chaser gripper's pose.
pub type NavFromGripper = Transform<Nav, Gripper>;
/// The model (gear frame) seen from the camera: what P3P solves.
pub type CamFromGear = Transform<Cam, Gear>;
/// O1 in the camera frame: the camera's mount (a rotation; the origins coincide).
pub type CamFromNav = Transform<Cam, Nav>;
/// The camera's true mount in O1 (nominally the identity).
pub type NavFromMount = Transform<Nav, Mount>;

impl<A, B> Clone for Transform<A, B> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<A, B> Copy for Transform<A, B> {}

impl<A, B> PartialEq for Transform<A, B> {
    fn eq(&self, other: &Self) -> bool {
        self.rotation == other.rotation && self.translation_mm == other.translation_mm
    }
}

impl<A, B> std::fmt::Debug for Transform<A, B> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Transform")
            .field("rotation", &self.rotation)
            .field("translation_mm", &self.translation_mm)
            .finish()
    }
}

impl<A, B> Default for Transform<A, B> {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl<A, B> Transform<A, B> {
    /// The identity (B coincides with A).
    pub const IDENTITY: Self = Self::new(DMat3::IDENTITY, DVec3::ZERO);

    /// `a_from_b` with rotation `rotation` and B's origin at `translation_mm` in A.
    pub const fn new(rotation: DMat3, translation_mm: DVec3) -> Self {
        Self {
            rotation,
            translation_mm,
            frames: PhantomData,
        }
    }

    /// A point given in B, in A.
    #[inline]
    pub fn point(&self, p_b: DVec3) -> DVec3 {
        self.rotation * p_b + self.translation_mm
    }

    /// A direction given in B, in A (rotated, not moved).
    #[inline]
    pub fn vector(&self, v_b: DVec3) -> DVec3 {
        self.rotation * v_b
    }

    /// `b_from_a`.
    pub fn inverse(&self) -> Transform<B, A> {
        let r = self.rotation.transpose();
        Transform::new(r, -(r * self.translation_mm))
    }

    /// True when every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.rotation.is_finite() && self.translation_mm.is_finite()
    }
}

/// `a_from_b * b_from_c = a_from_c`.
impl<A, B, C> Mul<Transform<B, C>> for Transform<A, B> {
    type Output = Transform<A, C>;

    fn mul(self, rhs: Transform<B, C>) -> Transform<A, C> {
        Transform::new(
            self.rotation * rhs.rotation,
            self.rotation * rhs.translation_mm + self.translation_mm,
        )
    }
}

/// Rz(yaw)·Ry(pitch)·Rx(roll), angles in degrees: the rotation of a pose given by the
/// paper's angles (the gear's φ2, θ2, ψ2 and the chaser's), body axes into the parent's.
pub fn rotation_zyx_deg(roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> DMat3 {
    DMat3::from_rotation_z(yaw_deg.to_radians())
        * DMat3::from_rotation_y(pitch_deg.to_radians())
        * DMat3::from_rotation_x(roll_deg.to_radians())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-9
    }

    #[test]
    fn composition_and_inverse_map_points_as_their_names_say() {
        let nav_from_gear = NavFromGear::new(
            rotation_zyx_deg(5.0, -10.0, 30.0),
            DVec3::new(400.0, 10.0, -111.2),
        );
        let cam_from_nav = CamFromNav::new(rotation_zyx_deg(-70.0, 0.0, 90.0), DVec3::ZERO);
        let cam_from_gear: CamFromGear = cam_from_nav * nav_from_gear;
        let p = DVec3::new(-140.8, 25.0, 3.0);
        assert!(close(
            cam_from_gear.point(p),
            cam_from_nav.point(nav_from_gear.point(p))
        ));
        let gear_from_nav = nav_from_gear.inverse();
        assert!(close(gear_from_nav.point(nav_from_gear.point(p)), p));
        assert!(close(
            (nav_from_gear * gear_from_nav).point(p),
            Transform::<Nav, Nav>::IDENTITY.point(p)
        ));
        // B's origin is at t in A; a direction is only rotated.
        assert!(close(
            nav_from_gear.point(DVec3::ZERO),
            nav_from_gear.translation_mm
        ));
        assert!(close(
            nav_from_gear.vector(DVec3::X),
            nav_from_gear.rotation.x_axis
        ));
    }

    #[test]
    fn the_paper_angles_turn_in_z_y_x_order() {
        // Yaw 90° turns x to y; positive pitch turns x toward −z; positive roll turns y
        // toward +z.
        assert!(close(rotation_zyx_deg(0.0, 0.0, 90.0) * DVec3::X, DVec3::Y));
        assert!(close(
            rotation_zyx_deg(0.0, 90.0, 0.0) * DVec3::X,
            -DVec3::Z
        ));
        assert!(close(rotation_zyx_deg(90.0, 0.0, 0.0) * DVec3::Y, DVec3::Z));
        let (r, p, y) = (7.0, -3.0, 12.0);
        let m = rotation_zyx_deg(r, p, y);
        let by_parts = DMat3::from_rotation_z(y.to_radians())
            * DMat3::from_rotation_y(p.to_radians())
            * DMat3::from_rotation_x(r.to_radians());
        assert!((m - by_parts).abs_diff_eq(DMat3::ZERO, 1e-15));
    }
}
