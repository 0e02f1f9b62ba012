//! The renderer's label passes: both in one render pass inside a region, and the test of
//! whether an instance can draw a pixel of one.

use controller::camera::Camera;
use controller::vision::PixelRect;
use image::RgbaImage;

use super::{
    ColourTarget, DrawList, NEAR_MM, PatternKind, READBACK_TIMEOUT, Renderer, background_bytes,
};
use crate::error::RenderError;

/// Whether an instance of a mesh with these box `corners` under `model` (mesh → camera
/// frame, column-major) cannot draw a pixel of `r` in `camera`'s pinhole image: every
/// corner in front of the near plane and the box of their projections, grown by 2 px,
/// clear of `r` (a triangle's pixels have their centres inside its projection, which
/// lies inside the projected corners' hull).
pub(super) fn misses(
    corners: &[glam::DVec3; 8],
    model: &[[f32; 4]; 4],
    camera: &Camera,
    r: PixelRect,
) -> bool {
    let m = glam::Mat4::from_cols_array_2d(model).as_dmat4();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for c in corners {
        let p = m.transform_point3(*c);
        if !(p.is_finite() && p.z > NEAR_MM) {
            return false;
        }
        let u = camera.fx_px * p.x / p.z + camera.cx_px;
        let v = camera.fy_px * p.y / p.z + camera.cy_px;
        lo = [lo[0].min(u), lo[1].min(v)];
        hi = [hi[0].max(u), hi[1].max(v)];
    }
    const MARGIN_PX: f64 = 2.0;
    hi[0] + MARGIN_PX < f64::from(r.x0)
        || lo[0] - MARGIN_PX > f64::from(r.x1)
        || hi[1] + MARGIN_PX < f64::from(r.y0)
        || lo[1] - MARGIN_PX > f64::from(r.y1)
}

impl Renderer {
    /// Both label passes of a testbed in one render pass: `tires` (tire ids alone, the
    /// unoccluded pass) drawn first into both targets, then `others` (the bodies that
    /// may hide them, black) into the first alone, each target read back inside `region`
    /// (`None`: whole) as [`Self::render_in`] reads it. The first image is the pass with
    /// occluders, the second the tires alone; `tires` gives the background and light.
    /// With depth testing, the first is the pass drawing everything, but for a pixel
    /// where a tire and another body lie at exactly the same depth (drawn after, the other
    /// body no longer wins the tie).
    pub fn render_label_pair(
        &mut self,
        camera: &Camera,
        tires: &DrawList,
        others: &DrawList,
        region: Option<PixelRect>,
    ) -> Result<[RgbaImage; 2], RenderError> {
        self.label_pair(camera, tires, others, region, false)
            .map(|(images, _)| images)
    }

    /// As [`Self::render_label_pair`], each image only `region` clipped to the target
    /// (`None`: all of it), as large as that rectangle, which comes with them (see
    /// [`crate::readback::read_all_cropped`]): no pixel outside it is made.
    pub fn render_label_pair_cropped(
        &mut self,
        camera: &Camera,
        tires: &DrawList,
        others: &DrawList,
        region: Option<PixelRect>,
    ) -> Result<([RgbaImage; 2], PixelRect), RenderError> {
        self.label_pair(camera, tires, others, region, true)
    }

    /// The label pair, whole images (`crop` false, with the rectangle of the whole
    /// target) or cropped to the region.
    fn label_pair(
        &mut self,
        camera: &Camera,
        tires: &DrawList,
        others: &DrawList,
        region: Option<PixelRect>,
        crop: bool,
    ) -> Result<([RgbaImage; 2], PixelRect), RenderError> {
        let mut all = tires.clone();
        all.instances.extend_from_slice(&others.instances);
        if all
            .instances
            .iter()
            .any(|i| i.pattern.kind != PatternKind::None)
        {
            return Err(RenderError::NonFinite(
                "a textured instance in a label pass",
            ));
        }
        self.upload(camera, &all)?;
        if self.second.is_none() {
            self.second = Some(ColourTarget::new(
                &self.device,
                self.width,
                self.height,
                self.samples,
            ));
        }
        let Some(second) = self.second.as_ref() else {
            return Err(RenderError::Map("no second target".into()));
        };
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("label passes"),
            });
        {
            // Inside a region the targets are cleared there alone, by `clear_ids` (the
            // pixels outside are neither drawn nor read back).
            let scissored = region.is_some();
            let mut ops = self.colour_ops(all.background);
            if scissored {
                ops.load = wgpu::LoadOp::Load;
                // Kept: wgpu would clear a discarded multisampled target whole first.
                ops.store = wgpu::StoreOp::Store;
            }
            let targets = [
                Some(wgpu::RenderPassColorAttachment {
                    view: self.msaa_view.as_ref().unwrap_or(&self.color_view),
                    depth_slice: None,
                    resolve_target: self.msaa_view.as_ref().map(|_| &self.color_view),
                    ops,
                }),
                Some(wgpu::RenderPassColorAttachment {
                    view: second.msaa_view.as_ref().unwrap_or(&second.view),
                    depth_slice: None,
                    resolve_target: second.msaa_view.as_ref().map(|_| &second.view),
                    ops,
                }),
            ];
            let mut pass = self.begin_pass(&mut encoder, &targets, !scissored);
            let n_tires = tires.instances.len();
            if scissored && self.set_scissor(&mut pass, region) {
                pass.set_pipeline(&self.clear_ids);
                pass.set_bind_group(0, &self.bind_group, &[]);
                pass.draw(0..3, 0..1);
            }
            self.draw_instances(&mut pass, camera, &all, region, |k, _| {
                if k < n_tires {
                    &self.ids_both
                } else {
                    &self.ids_first
                }
            });
        }
        let targets = [
            (&self.readback, &self.color),
            (&second.readback, &second.texture),
        ];
        if crop {
            return crate::readback::read_all_cropped(
                &self.device,
                &self.queue,
                encoder,
                targets,
                region,
                READBACK_TIMEOUT,
            );
        }
        let images = crate::readback::read_all_in(
            &self.device,
            &self.queue,
            encoder,
            targets,
            region,
            background_bytes(all.background),
            READBACK_TIMEOUT,
        )?;
        Ok((images, PixelRect::within(None, self.width, self.height)))
    }
}
