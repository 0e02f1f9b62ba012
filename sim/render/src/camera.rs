//! The navigation camera's pinhole model as a wgpu projection (paper III-A1).
//!
//! Camera frame as in [`controller::camera`] (OpenCV): x right, y down, z forward, mm.
//! A point p = (x, y, z) projects to the pixel u = fx·x/z + cx, v = fy·y/z + cy, with
//! pixel centres at integer + 0.5 (the image's top-left corner is (0, 0)). wgpu's
//! normalized device coordinates run x_ndc ∈ [−1, 1] left to right and y_ndc ∈ [−1, 1]
//! bottom to top, and its rasterizer also samples pixel (i, j) at (i + 0.5, j + 0.5) in
//! framebuffer coordinates, so the map is exact with no half-pixel shift:
//!
//! x_ndc = 2·u/W − 1, y_ndc = 1 − 2·v/H, depth z_ndc = f/(f − n)·(1 − n/z) ∈ [0, 1]
//! between the near plane n and the far plane f.
//!
//! As a matrix on homogeneous camera-frame points (w_clip = z):
//!
//! ```text
//! [ 2fx/W   0       2cx/W − 1   0        ]
//! [ 0      −2fy/H   1 − 2cy/H   0        ]
//! [ 0       0       f/(f−n)    −f·n/(f−n) ]
//! [ 0       0       1           0        ]
//! ```
//!
//! Lens distortion is NOT rendered in this first version: the image is the ideal pinhole
//! one, exact for a camera whose `distortion` is all zero.
//!
//! ```
//! use controller::camera::Camera;
//! use glam::{DVec3, DVec4};
//! let cam = Camera::default();
//! let m = docksim_render::projection(&cam, 10.0, 1.0e5);
//! let p = DVec3::new(40.0, -25.0, 500.0); // camera frame, mm
//! let clip = m * DVec4::new(p.x, p.y, p.z, 1.0);
//! let px = cam.project_cam(p).unwrap();
//! let u = (clip.x / clip.w + 1.0) * 0.5 * cam.width_px as f64;
//! let v = (1.0 - clip.y / clip.w) * 0.5 * cam.height_px as f64;
//! assert!((u - px.x).abs() < 1e-9 && (v - px.y).abs() < 1e-9);
//! ```

use controller::camera::Camera;
use controller::gear::GearPose;
use glam::{DMat3, DMat4, DVec3, DVec4};

/// The projection from the camera frame (mm) to wgpu's clip space for `camera`'s
/// intrinsics and image size, with depth between `near_mm` and `far_mm`.
pub fn projection(camera: &Camera, near_mm: f64, far_mm: f64) -> DMat4 {
    let (w, h) = (camera.width_px as f64, camera.height_px as f64);
    let (n, f) = (near_mm, far_mm);
    let a = f / (f - n);
    // Columns of the matrix in the module doc.
    DMat4::from_cols(
        DVec4::new(2.0 * camera.fx_px / w, 0.0, 0.0, 0.0),
        DVec4::new(0.0, -2.0 * camera.fy_px / h, 0.0, 0.0),
        DVec4::new(
            2.0 * camera.cx_px / w - 1.0,
            1.0 - 2.0 * camera.cy_px / h,
            a,
            1.0,
        ),
        DVec4::new(0.0, 0.0, -a * n, 0.0),
    )
}

/// The model → camera-frame transform of a body whose frame has rotation `rot_nav`
/// (body → navigation frame O1) and origin `origin_nav` (mm, in O1):
/// p_cam = cam_from_nav · (rot_nav · p_body + origin_nav).
pub fn view_model(camera: &Camera, rot_nav: DMat3, origin_nav: DVec3) -> DMat4 {
    let n2c = camera.cam_from_nav();
    let r = n2c * rot_nav;
    let t = n2c * origin_nav;
    DMat4::from_cols(
        r.x_axis.extend(0.0),
        r.y_axis.extend(0.0),
        r.z_axis.extend(0.0),
        t.extend(1.0),
    )
}

/// The model → camera transform of one tire of the gear at `pose`: the tire's frame is
/// the gear's (axle along y2) moved to the tire's centre `centre_gear` (mm, gear frame).
pub fn tire_model(camera: &Camera, pose: &GearPose, centre_gear: DVec3) -> DMat4 {
    view_model(camera, pose.nav_from_gear(), pose.to_nav(centre_gear))
}

/// A 4×4 f64 matrix as the column-major f32 array the shader takes.
pub fn to_f32_cols(m: &DMat4) -> [[f32; 4]; 4] {
    m.as_mat4().to_cols_array_2d()
}
