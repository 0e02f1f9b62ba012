//! Where each platform stands in the navigation frame O1, and the platform poses that put
//! the gear's O2 and the gripper's O3 where they are wanted (paper Fig. 6 frames: O1 the
//! camera, Z1 down; the target's base frame z down, the chaser's z up).

use controller::frames::NavFromGripper;
use controller::gear::GearPose;
use glam::{DMat3, DQuat, DVec3};

use crate::config::{ChaserConfig, TargetRig};
use crate::stewart::PlatformPose;

/// The target platform's base origin in O1.
pub fn target_base(t: &TargetRig) -> DVec3 {
    let rest = t.rest_pose().position_mm;
    rest - DVec3::Z * (t.platform.home_height_mm + t.gear_drop_mm)
}

/// The target platform's pose (relative to home, in its base frame) that puts the gear at
/// `gear`.
pub fn target_platform_pose(t: &TargetRig, gear: &GearPose) -> PlatformPose {
    let r = gear.nav_from_gear();
    let top = gear.position_mm - r * DVec3::new(0.0, 0.0, t.gear_drop_mm);
    let home = target_base(t) + DVec3::Z * t.platform.home_height_mm;
    PlatformPose::new(top - home, DQuat::from_mat3(&r))
}

/// Rotation from the chaser's base frame to O1 (180° about X1).
pub fn nav_from_chaser_base() -> DMat3 {
    DMat3::from_rotation_x(std::f64::consts::PI)
}

/// The chaser platform's pose that puts the gripper's O3 at `o3` (O1, mm) with the
/// gripper's frame turned by `rotation_nav` (O1) from its home attitude.
pub fn chaser_platform_pose(c: &ChaserConfig, o3: DVec3, rotation_nav: DMat3) -> PlatformPose {
    let to_base = nav_from_chaser_base().transpose();
    let base = DVec3::from_array(c.base_position_mm);
    // In the base frame, z is up; O3 sits `height` above the top plate.
    let o3_base = to_base * (o3 - base);
    let r_base = to_base * rotation_nav * nav_from_chaser_base();
    let top = o3_base - r_base * DVec3::new(0.0, 0.0, c.gripper.height_mm);
    let home = DVec3::new(0.0, 0.0, c.platform.home_height_mm);
    PlatformPose::new(top - home, DQuat::from_mat3(&r_base))
}

/// The inverse of [`chaser_platform_pose`]: the gripper's pose, O3 in O1 (its rotation
/// the gripper's axes in O1, the identity at home), for the chaser platform at `pose`.
pub fn chaser_o3_of(c: &ChaserConfig, pose: &PlatformPose) -> NavFromGripper {
    let b = nav_from_chaser_base();
    let base = DVec3::from_array(c.base_position_mm);
    let r_base = DMat3::from_quat(pose.rotation);
    let home = DVec3::new(0.0, 0.0, c.platform.home_height_mm);
    let top = pose.translation_mm + home;
    let o3_base = top + r_base * DVec3::new(0.0, 0.0, c.gripper.height_mm);
    NavFromGripper::new(b * r_base * b.transpose(), base + b * o3_base)
}

/// O3 at the chaser's home pose, in O1.
pub fn chaser_home_o3(c: &ChaserConfig) -> DVec3 {
    DVec3::from_array(c.base_position_mm)
        + nav_from_chaser_base()
            * DVec3::new(0.0, 0.0, c.platform.home_height_mm + c.gripper.height_mm)
}
