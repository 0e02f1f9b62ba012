//! What can go wrong while rendering.

use std::time::Duration;

/// How to get a software adapter on a machine without a GPU.
pub const SOFTWARE_ADAPTER_HINT: &str = "no GPU is needed: install Mesa's llvmpipe through EGL \
(`apt-get install libegl-mesa0`, then `WGPU_BACKEND=gl`) or lavapipe through Vulkan \
(`apt-get install mesa-vulkan-drivers`, then `WGPU_BACKEND=vulkan`)";

/// An error of the renderer.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter at all on the backends tried.
    #[error("no graphics adapter found (backends {backends}): {reason}; {SOFTWARE_ADAPTER_HINT}")]
    NoAdapter {
        /// The backends that were searched.
        backends: String,
        /// wgpu's reason.
        reason: String,
    },
    /// `WGPU_ADAPTER_NAME` named an adapter that is not there.
    #[error(
        "WGPU_ADAPTER_NAME={wanted:?} matches none of the adapters found ({found}); {SOFTWARE_ADAPTER_HINT}"
    )]
    AdapterNotNamed {
        /// The requested name (a case-insensitive substring).
        wanted: String,
        /// The adapters that exist.
        found: String,
    },
    /// The adapter would not give a device.
    #[error("the adapter {adapter} refused a device: {error}")]
    Device {
        /// The adapter's name.
        adapter: String,
        /// wgpu's error (not a `source`: a printed error chain would say it twice).
        error: wgpu::RequestDeviceError,
    },
    /// A target size the adapter cannot hold.
    #[error("a {width}×{height} target is not possible here: {reason}")]
    BadSize {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Why.
        reason: String,
    },
    /// The camera's image size differs from the renderer's target.
    #[error(
        "the camera is {camera_w}×{camera_h} but the renderer's target is {target_w}×{target_h}"
    )]
    SizeMismatch {
        /// Camera width, pixels.
        camera_w: u32,
        /// Camera height, pixels.
        camera_h: u32,
        /// Target width, pixels.
        target_w: u32,
        /// Target height, pixels.
        target_h: u32,
    },
    /// A draw list named a mesh the renderer does not hold.
    #[error("mesh {0} is not registered with this renderer")]
    UnknownMesh(usize),
    /// A camera-effect value out of range.
    #[error("invalid `{field}`: {reason}")]
    BadEffect {
        /// The field's path.
        field: String,
        /// Why.
        reason: String,
    },
    /// A non-finite number in a pose, transform or mesh.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// The GPU did not finish the frame in time.
    #[error("the frame was not read back within {0:?} (a software rasterizer may need longer)")]
    Timeout(Duration),
    /// Mapping the readback buffer failed.
    #[error("mapping the readback buffer failed: {0}")]
    Map(String),
    /// Waiting on the device failed.
    #[error("waiting on the device failed: {0}")]
    Poll(String),
    /// The controller's model refused the inputs (e.g. an invalid camera).
    #[error(transparent)]
    Controller(#[from] controller::Error),
}
