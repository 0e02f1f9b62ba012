//! The simulated testbed world (paper II): the Stewart platforms' kinematics and their
//! articulated Rapier model, for now.
pub mod rig;
pub mod stewart;
