//! Tire vision (paper III-B): frame → grey → closing → binary → edges → tire outlines →
//! sub-pixel midpoints → labelled keypoints A, B, C.

pub mod binary;
pub mod config;
pub mod detect;
pub mod frame;
pub mod tires;

pub use config::{Threshold, VisionConfig};
pub use detect::{Detection, TireDetector};
pub use frame::{Frame, PixelFormat, PixelRect};
pub use tires::TireBlob;
