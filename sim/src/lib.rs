//! docksim: the simulator of the visual docking testbed and its CLI. This crate owns the
//! scene files (and, as they land, the Rapier world, the wgpu renderer and the episodes);
//! it depends on `controller`, never the reverse.

pub mod batch;
pub mod dataset;
pub mod output;
pub mod plot;
pub mod report;

/// The scene files, motion, distributions, input and check (the `docksim-scene` crate).
pub use docksim_scene::{Scene, SceneError, check, distributions, input, motion, scene};

/// The closed-loop episode and camera frames (the `docksim-episode` crate).
pub use docksim_episode as episode;
pub use docksim_episode::frames;
/// The renderer (the `docksim-render` crate).
pub use docksim_render as render;
/// The testbed world (the `docksim-world` crate).
pub use docksim_world as world;
