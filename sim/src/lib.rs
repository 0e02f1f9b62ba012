//! docksim: the simulator of the visual docking testbed and its CLI. This crate owns the
//! scene files (and, as they land, the Rapier world, the wgpu renderer and the episodes);
//! it depends on `controller`, never the reverse.

pub mod batch;
pub mod check;
pub mod dataset;
pub mod distributions;
pub mod episode;
pub mod frames;
pub mod input;
pub mod motion;
pub mod output;
pub mod plot;
pub mod report;
pub mod scene;

pub use scene::{Scene, SceneError};

/// The renderer (the `docksim-render` crate).
pub use docksim_render as render;
/// The testbed world (the `docksim-world` crate).
pub use docksim_world as world;
