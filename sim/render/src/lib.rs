//! docksim's renderer: the camera of paper III-A1 as wgpu offscreen frames of the testbed.
//! One device and pipeline for every frame (`device`), meshes of the world's colliders
//! placed in the camera frame (`testbed`, `gear`, `mesh`), the navigation camera's exact
//! pinhole projection (`camera`), ambient plus one directional light, a readback to an
//! [`image::RgbaImage`] (`readback`); then the camera's effects on the CPU (`effects`: motion
//! blur, lens distortion, defocus, exposure, counter-based pixel noise, computed only in a
//! controller's region of interest when it gives one), label passes for datasets, and a CPU
//! ray caster for exact depth (`raycast`).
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
