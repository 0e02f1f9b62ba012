//! The simulated testbed world (paper II): the Stewart platforms' kinematics, their
//! articulated Rapier model, the whole testbed (both platforms, gear, gripper, lock) and
//! its classified contact events.
pub mod contacts;
pub mod gear_parts;
pub mod rig;
pub mod stewart;
pub mod testbed;
