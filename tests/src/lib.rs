//! Shared helpers of the end-to-end tests.

use std::path::{Path, PathBuf};

use sim::Scene;

/// The path of the shipped scene file `name` (in the repository's `scenes/`).
pub fn scene_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenes")
        .join(name)
}

/// The shipped scene `name`, loaded and checked as `docksim` loads it; panics with the
/// loader's message when it is refused.
pub fn scene(name: &str) -> Scene {
    Scene::load(&scene_path(name)).unwrap_or_else(|e| panic!("{e}"))
}
