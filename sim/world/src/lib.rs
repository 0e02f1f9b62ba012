//! docksim's world: the testbed of paper II as a Rapier simulation. The Stewart platforms'
//! kinematics (`stewart`), their articulated Rapier model (`rig`), the whole testbed
//! (`testbed`: both platforms, the landing gear with its struts (`gear_parts`), the
//! gripper, the lock), where the platforms stand (`mount`) and the classified contact
//! events that score a docking (`contacts`). It is built from a plain [`WorldConfig`]
//! (`config`) and knows nothing of the scene file format, the renderer or the controller's
//! loop; it depends on `controller` only for the gear's geometry and pose types.

pub mod config;
pub mod contacts;
pub mod cylinder;
pub mod gear_parts;
pub mod mount;
pub mod rig;
pub mod stewart;
pub mod testbed;

pub use config::WorldConfig;
