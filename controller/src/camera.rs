//! The navigation camera: pinhole intrinsics, Brown-Conrady distortion and the mount at
//! elevation λ on the chaser's base (paper III-A1, Fig. 6 and 7).
//!
//! Frames (as the README's layout section states them):
//! - camera frame (OpenCV): x right, y down, z along the optical axis; pixel centres at
//!   integer + 0.5, so the image's top-left corner is (0, 0);
//! - navigation frame O1x1y1z1: origin at the optical centre, X1 horizontal and forward,
//!   Z1 down, Y1 = Z1 × X1. The optical axis is pitched up from X1 by λ, so with λ = 0 the
//!   camera's x is Y1 and its y is Z1.
//!
//! ```
//! use controller::camera::Camera;
//! use glam::DVec3;
//! let cam = Camera::default(); // 1280×1024, fx = fy = 1250 px, λ = 20°
//! let p_nav = DVec3::new(400.0, 0.0, -111.2); // mm, the gear's rest centre
//! let px = cam.project_nav(p_nav).unwrap();
//! let ray = cam.pixel_to_nav_ray(px).unwrap();
//! assert!(ray.angle_between(p_nav) < 1e-9);
//! ```

use glam::{DMat3, DVec2, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, check_finite, check_positive};

/// Brown-Conrady lens distortion on normalized image coordinates (OpenCV's model and
/// coefficient order): radial k1, k2, k3 and tangential p1, p2. All zero means none.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distortion {
    #[serde(default)]
    pub k1: f64,
    #[serde(default)]
    pub k2: f64,
    #[serde(default)]
    pub p1: f64,
    #[serde(default)]
    pub p2: f64,
    #[serde(default)]
    pub k3: f64,
}

impl Distortion {
    /// True when every coefficient is zero.
    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    /// Ideal normalized coordinates (x/z, y/z) to distorted ones.
    pub fn distort(&self, p: DVec2) -> DVec2 {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        if r2.is_finite() && self.is_none() {
            // The formula below with every coefficient 0, exactly: `radial` is 1 and each
            // other term is a zero, so a coordinate comes out as it went in, a zero as +0
            // (what `+ 0.0` makes of ±0). Not taken where r2 overflows (the formula then
            // gives NaN). Most projections take it: the scenes' cameras have no lens.
            return DVec2::new(x + 0.0, y + 0.0);
        }
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        DVec2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Jacobian of [`Self::distort`] at `p`, as columns (∂/∂x, ∂/∂y).
    fn jacobian(&self, p: DVec2) -> (DVec2, DVec2) {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d(radial)/d(r2)
        let dr = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let dxdx = radial + 2.0 * x * x * dr + 2.0 * self.p1 * y + 6.0 * self.p2 * x;
        let dxdy = 2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let dydx = 2.0 * x * y * dr + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        let dydy = radial + 2.0 * y * y * dr + 6.0 * self.p1 * y + 2.0 * self.p2 * x;
        (DVec2::new(dxdx, dydx), DVec2::new(dxdy, dydy))
    }

    /// Inverts [`Self::distort`] by Newton's method. `None` when it does not converge
    /// (a point outside the region where the distortion is invertible).
    pub fn undistort(&self, pd: DVec2) -> Option<DVec2> {
        if self.is_none() {
            return Some(pd);
        }
        let mut p = pd;
        for _ in 0..30 {
            let r = self.distort(p) - pd;
            if r.length_squared() < 1e-26 {
                return Some(p);
            }
            let (cx, cy) = self.jacobian(p);
            let det = cx.x * cy.y - cy.x * cx.y;
            if !det.is_finite() || det.abs() < 1e-12 {
                return None;
            }
            let step = DVec2::new(cy.y * r.x - cy.x * r.y, -cx.y * r.x + cx.x * r.y) / det;
            p -= step;
            if !p.is_finite() {
                return None;
            }
        }
        ((self.distort(p) - pd).length() < 1e-9 * (1.0 + pd.length())).then_some(p)
    }
}

/// The camera: image size, pinhole intrinsics, distortion, and its mount at elevation λ.
/// Keys are the scene file's (`camera` section); units are in the names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Camera {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length along x, pixels.
    pub fx_px: f64,
    /// Focal length along y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels (pixel centres at integer + 0.5).
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
    /// Brown-Conrady distortion; absent means none.
    #[serde(default)]
    pub distortion: Distortion,
    /// Elevation λ of the optical axis above X1, degrees (paper Fig. 6).
    pub elevation_deg: f64,
}

impl Default for Camera {
    /// The project's reference camera: 1280×1024 px of 4.8 µm, f = 6 mm, λ = 20°.
    fn default() -> Self {
        Self {
            width_px: 1280,
            height_px: 1024,
            fx_px: 1250.0,
            fy_px: 1250.0,
            cx_px: 640.0,
            cy_px: 512.0,
            distortion: Distortion::default(),
            elevation_deg: 20.0,
        }
    }
}

impl Camera {
    /// Checks every field; the error names the field (under `prefix`, e.g. `camera`).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let f = |name: &str| format!("{prefix}.{name}");
        if self.width_px < 16 || self.width_px > 16384 {
            return Err(Error::invalid(f("width_px"), "must be within 16..=16384"));
        }
        if self.height_px < 16 || self.height_px > 16384 {
            return Err(Error::invalid(f("height_px"), "must be within 16..=16384"));
        }
        check_positive(&f("fx_px"), self.fx_px)?;
        check_positive(&f("fy_px"), self.fy_px)?;
        for (name, v, lim) in [
            ("fx_px", self.fx_px, 100.0 * self.width_px as f64),
            ("fy_px", self.fy_px, 100.0 * self.height_px as f64),
        ] {
            if v > lim || v < 0.01 * self.width_px.min(self.height_px) as f64 {
                return Err(Error::invalid(
                    f(name),
                    format!("{v} px is not a plausible focal length for this image size"),
                ));
            }
        }
        check_finite(&f("cx_px"), self.cx_px)?;
        check_finite(&f("cy_px"), self.cy_px)?;
        if !(0.0..=self.width_px as f64).contains(&self.cx_px) {
            return Err(Error::invalid(f("cx_px"), "must lie inside the image"));
        }
        if !(0.0..=self.height_px as f64).contains(&self.cy_px) {
            return Err(Error::invalid(f("cy_px"), "must lie inside the image"));
        }
        let d = &self.distortion;
        for (name, v) in [
            ("k1", d.k1),
            ("k2", d.k2),
            ("p1", d.p1),
            ("p2", d.p2),
            ("k3", d.k3),
        ] {
            check_finite(&f(&format!("distortion.{name}")), v)?;
            if v.abs() > 10.0 {
                return Err(Error::invalid(
                    f(&format!("distortion.{name}")),
                    "magnitude above 10 is not a lens distortion",
                ));
            }
        }
        check_finite(&f("elevation_deg"), self.elevation_deg)?;
        if !(-89.0..=89.0).contains(&self.elevation_deg) {
            return Err(Error::invalid(
                f("elevation_deg"),
                "must be within [-89, 89] degrees",
            ));
        }
        Ok(())
    }

    /// Intrinsic matrix K = [fx 0 cx; 0 fy cy; 0 0 1], row-major.
    pub fn k_matrix(&self) -> [[f64; 3]; 3] {
        [
            [self.fx_px, 0.0, self.cx_px],
            [0.0, self.fy_px, self.cy_px],
            [0.0, 0.0, 1.0],
        ]
    }

    /// Rotation taking camera-frame vectors to the navigation frame O1 (columns: the
    /// camera's x, y, z axes expressed in O1).
    pub fn nav_from_cam(&self) -> DMat3 {
        let (s, c) = self.elevation_deg.to_radians().sin_cos();
        DMat3::from_cols(DVec3::Y, DVec3::new(s, 0.0, c), DVec3::new(c, 0.0, -s))
    }

    /// Rotation taking navigation-frame vectors to the camera frame.
    pub fn cam_from_nav(&self) -> DMat3 {
        self.nav_from_cam().transpose()
    }

    /// The camera's mount as a map: O1 points to camera-frame points (the optical centre
    /// is O1's origin, so a rotation alone).
    pub fn cam_from_nav_transform(&self) -> crate::frames::CamFromNav {
        crate::frames::CamFromNav::new(self.cam_from_nav(), DVec3::ZERO)
    }

    /// Pixel (distorted, as in the image) to a unit ray in the camera frame.
    pub fn pixel_to_cam_ray(&self, px: DVec2) -> Result<DVec3> {
        if !px.is_finite() {
            return Err(Error::NonFinite("pixel coordinates"));
        }
        let pd = DVec2::new(
            (px.x - self.cx_px) / self.fx_px,
            (px.y - self.cy_px) / self.fy_px,
        );
        let p = self
            .distortion
            .undistort(pd)
            .ok_or(Error::Undistortion { x: px.x, y: px.y })?;
        Ok(DVec3::new(p.x, p.y, 1.0).normalize())
    }

    /// Pixel to a unit ray in the navigation frame O1.
    pub fn pixel_to_nav_ray(&self, px: DVec2) -> Result<DVec3> {
        Ok(self.nav_from_cam() * self.pixel_to_cam_ray(px)?)
    }

    /// Camera-frame point to pixel (with distortion). Fails for points at or behind the
    /// camera's plane.
    pub fn project_cam(&self, p: DVec3) -> Result<DVec2> {
        if !p.is_finite() {
            return Err(Error::NonFinite("point to project"));
        }
        if p.z <= 1e-9 {
            return Err(Error::BehindCamera);
        }
        let d = self.distortion.distort(DVec2::new(p.x / p.z, p.y / p.z));
        Ok(DVec2::new(
            self.fx_px * d.x + self.cx_px,
            self.fy_px * d.y + self.cy_px,
        ))
    }

    /// Navigation-frame point (mm) to pixel.
    pub fn project_nav(&self, p: DVec3) -> Result<DVec2> {
        self.project_cam(self.cam_from_nav() * p)
    }

    /// True when a pixel position lies inside the image.
    pub fn in_image(&self, px: DVec2) -> bool {
        px.x >= 0.0 && px.y >= 0.0 && px.x < self.width_px as f64 && px.y < self.height_px as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `Distortion::distort`'s formula alone (no shortcut for a lens without distortion).
    fn distort_by_formula(d: &Distortion, p: DVec2) -> DVec2 {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
        DVec2::new(
            x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x),
            y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y,
        )
    }

    /// The same bits in each coordinate (any NaN as any NaN).
    fn same_bits(a: DVec2, b: DVec2) -> bool {
        let same = |u: f64, v: f64| u.to_bits() == v.to_bits() || (u.is_nan() && v.is_nan());
        same(a.x, b.x) && same(a.y, b.y)
    }

    #[test]
    fn no_distortion_is_the_formula_with_zero_coefficients_bit_for_bit() {
        let none = Distortion::default();
        let special = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            1e-160,
            1e150,
            -1e150,
            1e160,
            -1e160,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            0.3,
            -0.7,
        ];
        for &x in &special {
            for &y in &special {
                let p = DVec2::new(x, y);
                let (fast, slow) = (none.distort(p), distort_by_formula(&none, p));
                assert!(same_bits(fast, slow), "{p:?}: {fast:?} against {slow:?}");
            }
        }
    }

    proptest! {
        #[test]
        fn no_distortion_is_the_formula_on_image_coordinates(
            x in -2.0f64..2.0, y in -2.0f64..2.0
        ) {
            let none = Distortion::default();
            let p = DVec2::new(x, y);
            let (fast, slow) = (none.distort(p), distort_by_formula(&none, p));
            prop_assert!(same_bits(fast, slow), "{:?}: {:?} against {:?}", p, fast, slow);
        }
    }

    #[test]
    fn mount_axes_are_right_handed_and_follow_lambda() {
        let cam = Camera::default();
        let r = cam.nav_from_cam();
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        // The optical axis is pitched up (toward -Z1) by λ.
        let z = r * DVec3::Z;
        let elev = (-z.z).atan2(z.x).to_degrees();
        assert!((elev - 20.0).abs() < 1e-12);
        // Image x is Y1.
        assert!((r * DVec3::X - DVec3::Y).length() < 1e-12);
        // A point above the axis (more negative Z1) is higher in the image (smaller v).
        let lo = cam.project_nav(DVec3::new(400.0, 0.0, -100.0)).unwrap();
        let hi = cam.project_nav(DVec3::new(400.0, 0.0, -200.0)).unwrap();
        assert!(hi.y < lo.y);
        // A point at +Y1 is to the right.
        let right = cam.project_nav(DVec3::new(400.0, 50.0, -145.0)).unwrap();
        assert!(right.x > cam.cx_px);
    }

    #[test]
    fn principal_ray_hits_principal_point() {
        let cam = Camera::default();
        let axis = cam.nav_from_cam() * DVec3::Z;
        let px = cam.project_nav(axis * 500.0).unwrap();
        assert!((px - DVec2::new(640.0, 512.0)).length() < 1e-9);
    }

    #[test]
    fn behind_camera_is_an_error() {
        let cam = Camera::default();
        assert!(matches!(
            cam.project_cam(DVec3::new(0.0, 0.0, -1.0)),
            Err(Error::BehindCamera)
        ));
        assert!(cam.project_cam(DVec3::NAN).is_err());
        assert!(cam.pixel_to_cam_ray(DVec2::new(f64::NAN, 1.0)).is_err());
    }

    #[test]
    fn validation_names_the_field() {
        let mut cam = Camera {
            fx_px: -3.0,
            ..Camera::default()
        };
        let e = cam.validate("camera").unwrap_err().to_string();
        assert!(e.contains("camera.fx_px"), "{e}");
        cam.fx_px = 1250.0;
        cam.elevation_deg = f64::NAN;
        let e = cam.validate("camera").unwrap_err().to_string();
        assert!(e.contains("camera.elevation_deg"), "{e}");
        cam.elevation_deg = 20.0;
        cam.cx_px = 5000.0;
        assert!(cam.validate("camera").is_err());
        assert!(Camera::default().validate("camera").is_ok());
    }

    fn lens() -> Distortion {
        Distortion {
            k1: -0.28,
            k2: 0.09,
            p1: 0.0012,
            p2: -0.0008,
            k3: -0.01,
        }
    }

    proptest! {
        #[test]
        fn pixel_ray_pixel_round_trip(u in 0.0f64..1280.0, v in 0.0f64..1024.0, distorted in any::<bool>()) {
            let cam = Camera { distortion: if distorted { lens() } else { Distortion::default() }, ..Camera::default() };
            let ray = cam.pixel_to_nav_ray(DVec2::new(u, v)).unwrap();
            let back = cam.project_nav(ray * 700.0).unwrap();
            prop_assert!((back - DVec2::new(u, v)).length() < 1e-7, "{back:?} vs {u},{v}");
        }

        #[test]
        fn undistort_inverts_distort(x in -0.6f64..0.6, y in -0.5f64..0.5) {
            let d = lens();
            let p = DVec2::new(x, y);
            let back = d.undistort(d.distort(p)).unwrap();
            prop_assert!((back - p).length() < 1e-10);
        }
    }
}
