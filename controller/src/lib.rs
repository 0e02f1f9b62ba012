//! The docking chaser's brain: it turns camera frames into the target's pose and, later,
//! into chaser commands. It knows no simulator: no rapier3d, no wgpu, no ground truth.
//!
//! - [`camera`]: intrinsics, distortion, the mount at elevation λ (paper III-A1);
//! - [`gear`]: the landing gear's triangle and the pose of its frame O2;
//! - [`vision`]: frame → tire blobs → keypoints A, B, C (paper III-B);
//! - [`pose`]: keypoints → P3P candidates → selected pose (paper III-A1, eq. 1-2);
//! - [`locate`]: the whole chain, frame to pose, as one call;
//! - [`guidance`]: chase plan (eq. 4), pose prediction (eq. 5-8), Z speed (eq. 9-10).

pub mod camera;
pub mod docking;
pub mod error;
pub mod frames;
pub mod gear;
pub mod guidance;
pub mod pose;

pub use error::{Error, Result};
pub mod locate;
pub mod synthetic;
pub mod vision;

pub use locate::{Location, Locator};
