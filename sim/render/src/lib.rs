//! docksim's renderer: the wgpu offscreen renderer (the README's layout): one device and pipeline
//! for every frame, meshes of the scene's bodies in the camera frame, the navigation
//! camera's pinhole projection (paper III-A1), ambient plus one directional light, and a
//! single readback helper that returns an [`image::RgbaImage`].
//!
//! With no GPU, wgpu finds Mesa's llvmpipe through EGL (the GL backend) or lavapipe
//! through Vulkan; `WGPU_BACKEND=gl|vulkan` and `WGPU_ADAPTER_NAME` pick one.

pub mod camera;
pub mod config;
pub mod device;
pub mod effects;
pub mod error;
pub mod gear;
pub mod mesh;
pub mod raycast;
pub mod readback;
pub mod testbed;

pub use camera::{projection, tire_model, view_model};
pub use device::{DrawList, Instance, Light, MeshId, Pattern, PatternKind, Renderer};
pub use effects::{CameraEffects, Developed, EffectsProcessor};
pub use error::RenderError;
pub use gear::GearStyle;
pub use mesh::Mesh;
pub use testbed::{Prop, PropShape, TestbedStyle, View};
