//! docksim's batch work: Monte Carlo batches of episodes (`batch`: drawn parameters,
//! parallel runs, resumable `runs.jsonl`, `summary.json`, shards and merges, the paired
//! prediction on/off comparison of paper V-A), labelled synthetic datasets (`dataset`:
//! BOP and COCO), an episode's written report (`report`: CSV and the paper's Fig. 18-21),
//! plots (`plot`) and safe output (`output`: atomic writes, folder locks, progress).

pub mod batch;
pub mod dataset;
pub mod output;
pub mod plot;
pub mod report;

pub use docksim_episode as episode;
pub use docksim_episode::frames;
pub use docksim_render as render;
pub use docksim_scene::{Scene, SceneError, check, distributions, input, motion, scene};
pub use docksim_world as world;
