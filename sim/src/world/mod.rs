//! The simulated testbed world (paper II): the Stewart platforms' kinematics, for now.
pub mod stewart;
