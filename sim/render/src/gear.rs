//! The gear scene: the target's four tires (solid cylinders of dark rubber, the model the
//! controller's vision and [`controller::synthetic`] assume) in front of a bright ceiling
//! above and behind them. The testbed's platforms come later.

use controller::camera::Camera;
use controller::gear::{GearGeometry, GearPose};
use glam::{DMat3, DVec3};
use image::RgbaImage;

use super::camera::{tire_model, to_f32_cols, view_model};
use super::device::{DrawList, Instance, Light, Renderer};
use super::error::RenderError;
use super::mesh::MeshKey;

/// Facets around a tire: the polygon's sagitta r·(1 − cos(π/n)) is 0.009 mm for r = 30 mm.
pub const TIRE_SEGMENTS: u32 = 128;

/// Colours and lighting of the gear scene (linear 0..1 values; distances in mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GearStyle {
    /// Tire rubber albedo.
    pub tire: f32,
    /// Ceiling albedo.
    pub ceiling: f32,
    /// Height of the ceiling above the gear's origin O2 (along −Z1), mm.
    pub ceiling_above_mm: f64,
    /// Half-size of the ceiling quad, mm.
    pub ceiling_half_mm: f64,
    /// Direction the light travels, navigation frame O1 (Z1 down): from below and
    /// behind the camera up toward the ceiling.
    pub light_dir_nav: DVec3,
    /// Ambient term.
    pub ambient: f64,
    /// Directional weight.
    pub diffuse: f64,
}

impl Default for GearStyle {
    fn default() -> Self {
        Self {
            tire: 0.12,
            ceiling: 0.9,
            ceiling_above_mm: 300.0,
            ceiling_half_mm: 20_000.0,
            light_dir_nav: DVec3::new(0.3, 0.2, -1.0),
            ambient: 0.35,
            diffuse: 0.65,
        }
    }
}

impl Renderer {
    /// The draw list of the gear scene at `pose` with `style`.
    pub fn gear_draw_list(
        &mut self,
        camera: &Camera,
        gear: &GearGeometry,
        pose: &GearPose,
        style: &GearStyle,
    ) -> Result<DrawList, RenderError> {
        if !pose.is_finite() {
            return Err(RenderError::NonFinite("gear pose"));
        }
        gear.validate("gear")?;
        let tire = self.mesh(MeshKey::cylinder(
            gear.tire_radius_mm,
            gear.tire_width_mm,
            TIRE_SEGMENTS,
        ))?;
        let ceiling = self.mesh(MeshKey::quad(style.ceiling_half_mm, style.ceiling_half_mm))?;
        let mut instances = Vec::with_capacity(5);
        // The ceiling: horizontal (normal ±Z1), centred above the gear.
        let above = pose.position_mm - DVec3::Z * style.ceiling_above_mm;
        instances.push(Instance {
            mesh_id: ceiling,
            model: to_f32_cols(&view_model(camera, DMat3::IDENTITY, above)),
            colour: [style.ceiling; 3],
            pattern: Default::default(),
        });
        for centre in gear.tire_centres() {
            instances.push(Instance {
                mesh_id: tire,
                model: to_f32_cols(&tire_model(camera, pose, centre)),
                colour: [style.tire; 3],
                pattern: Default::default(),
            });
        }
        let to_light_nav = -style
            .light_dir_nav
            .try_normalize()
            .ok_or(RenderError::NonFinite("light direction"))?;
        // Pixels the ceiling does not reach (near the horizon) get its lit shade, so the
        // background is one uniform grey.
        let lit = style.ambient + style.diffuse * to_light_nav.dot(DVec3::Z).max(0.0);
        let background = (f64::from(style.ceiling) * lit).clamp(0.0, 1.0) as f32;
        Ok(DrawList {
            instances,
            light: Light {
                to_light_cam: camera.cam_from_nav() * to_light_nav,
                ambient: style.ambient,
                diffuse: style.diffuse,
                colour: [1.0; 3],
            },
            background: [background; 3],
        })
    }

    /// The ceiling and the four tires at `pose` as `camera` sees them, default style.
    pub fn render_gear(
        &mut self,
        camera: &Camera,
        gear: &GearGeometry,
        pose: &GearPose,
    ) -> Result<RgbaImage, RenderError> {
        self.render_gear_styled(camera, gear, pose, &GearStyle::default())
    }

    /// [`Self::render_gear`] with an explicit style.
    pub fn render_gear_styled(
        &mut self,
        camera: &Camera,
        gear: &GearGeometry,
        pose: &GearPose,
        style: &GearStyle,
    ) -> Result<RgbaImage, RenderError> {
        let draw = self.gear_draw_list(camera, gear, pose, style)?;
        self.render(camera, &draw)
    }
}
