//! The docking chaser's brain: it turns camera frames into the target's pose and the pose
//! into chaser commands, as the paper's Console 2 does (Fig. 4). It knows no simulator: no
//! rapier3d, no wgpu, no ground truth.
//!
//! - [`camera`]: intrinsics, distortion, the mount at elevation λ (paper III-A1);
//! - [`frames`]: the frames O1, O2, O3 and the camera's, and typed `a_from_b` maps;
//! - [`gear`]: the landing gear's triangle and the pose of its frame O2 (II-A);
//! - [`vision`]: frame → tire blobs → keypoints A, B, C (paper III-B);
//! - [`pose`]: keypoints → P3P candidates → selected pose (paper III-A1, eq. 1-2), and the
//!   outline fit that polishes and tracks it;
//! - [`locate`]: the whole chain, frame to pose, as one call;
//! - [`guidance`]: chase plan (eq. 4), pose prediction (eq. 5-8), Z speed (eq. 9-10);
//! - [`docking`]: the seam an episode drives ([`docking::DockingController`]) and the
//!   paper's controller behind it;
//! - [`synthetic`]: a CPU ray caster of the tires, for tests without a renderer.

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
