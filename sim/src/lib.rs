//! docksim: the simulator of the visual docking testbed (Wang et al., IEEE Access 2019).
//! This package is the `docksim` command line (`src/main.rs` and `src/cli/`, one module
//! per command, the binary's alone: clap, anyhow and indicatif live here only) and a
//! facade re-exporting the crates it is built from, in the order the data flows (see
//! ARCHITECTURE.md):
//! `controller` ← [`world`] ← [`render`] ← [`scene`] ← [`episode`] ← [`batch`].

/// The batch work (the `docksim-batch` crate).
pub use docksim_batch::{batch, dataset, output, plot, report};
/// The closed-loop episode and camera frames (the `docksim-episode` crate).
pub use docksim_episode as episode;
pub use docksim_episode::frames;
/// The renderer (the `docksim-render` crate).
pub use docksim_render as render;
/// The scene files, motion, distributions, input and check (the `docksim-scene` crate).
pub use docksim_scene::{Scene, SceneError, check, distributions, input, motion, scene};
/// The testbed world (the `docksim-world` crate).
pub use docksim_world as world;
