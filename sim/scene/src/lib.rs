//! docksim's scene: the scene file format (`scene`: camera, gear, target with its motion,
//! chaser, controller, physics, episode, camera effects, randomization), the target's
//! motion profiles (`motion`, paper V-A's z-motion and compound motion, turbulence),
//! Monte Carlo distributions (`distributions`), bounded input (`input`), and the scene's
//! geometric proof (`check`: the target follows its motion, the chaser reaches every pose
//! of the paper's plan, III-A2, and the camera sees the gear at the start). A scene builds
//! the world's plain configuration ([`scene::Scene::world`]).

pub mod check;
pub mod distributions;
pub mod input;
pub mod issue;
pub mod motion;
pub mod scene;

pub use scene::{Scene, SceneError};
