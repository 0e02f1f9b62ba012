//! Camera frames of a scene's testbed: the wgpu renderer (`render`) drawing the Rapier
//! world's colliders from the navigation camera (or the overview), then the scene's
//! camera effects (`noise` section). One [`FrameSource`] holds one device, pipeline and
//! lens map for every frame of a run.

use controller::camera::Camera;
use image::{RgbImage, RgbaImage};

use controller::vision::PixelRect;
use docksim_render::effects::{develops_in_part, rgb_of};
use docksim_render::{
    CameraEffects, Developed, DrawList, EffectsProcessor, Prop, RenderError, Renderer,
    TestbedStyle, View,
};
use docksim_scene::scene::Scene;
use docksim_world::testbed::{Testbed, TestbedError};

/// Which picture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ViewKind {
    /// The navigation camera: what the controller sees (effects applied).
    #[default]
    Camera,
    /// A third-person view of the whole testbed, for people (no camera effects).
    Overview,
}

/// Renders a scene's frames.
#[derive(Debug)]
pub struct FrameSource {
    renderer: Renderer,
    processor: EffectsProcessor,
    camera: Camera,
    effects: CameraEffects,
    style: TestbedStyle,
    view: View,
    kind: ViewKind,
    props: Vec<Prop>,
}

impl FrameSource {
    /// A source of `kind` frames for `scene` (its camera, `render.samples`, `noise`).
    pub fn new(scene: &Scene, kind: ViewKind) -> Result<Self, RenderError> {
        let camera = scene.camera;
        camera.validate("camera")?;
        let renderer =
            Renderer::with_max_samples(camera.width_px, camera.height_px, scene.render.samples)?;
        let view = match kind {
            ViewKind::Camera => View::camera(&camera),
            ViewKind::Overview => {
                let look = scene
                    .target
                    .as_ref()
                    .map_or(glam::DVec3::new(400.0, 0.0, 0.0), |t| {
                        t.rest_pose().position_mm
                    });
                View::overview(&camera, look)
            }
        };
        Ok(Self {
            renderer,
            processor: EffectsProcessor::new(),
            camera,
            effects: scene.noise,
            style: TestbedStyle::default(),
            view,
            kind,
            props: Vec::new(),
        })
    }

    /// The renderer (adapter, samples).
    pub fn renderer(&self) -> &Renderer {
        &self.renderer
    }

    /// Replaces the style (lighting, albedos), e.g. for randomized datasets.
    pub fn set_style(&mut self, style: TestbedStyle) {
        self.style = style;
    }

    /// Replaces the props (a dataset's distractors) drawn in every pass.
    pub fn set_props(&mut self, props: Vec<Prop>) {
        self.props = props;
    }

    /// The style in use.
    pub fn style(&self) -> &TestbedStyle {
        &self.style
    }

    /// Puts the camera (a camera view) on its true mount `error`, off the nominal one
    /// (O1): moved by its translation (mm, in O1) and turned by its rotation (the
    /// displaced mount's axes in O1), the extrinsic error the controller does not know
    /// of. `None`: the nominal mount.
    pub fn set_mount_error(&mut self, error: Option<controller::frames::NavFromMount>) {
        if self.kind != ViewKind::Camera {
            return;
        }
        let nominal = View::camera(&self.camera);
        self.view = match error {
            // p_cam = cam_from_nav · Rᵀ (p − offset): cam_from_nav · mount_from_nav.
            Some(m) if m.is_finite() => View {
                cam_from_nav: nominal.cam_from_nav * m.rotation.transpose(),
                eye_nav_mm: m.translation_mm,
                nav_from_marker_cam: m.rotation * nominal.nav_from_marker_cam,
                ..nominal
            },
            _ => nominal,
        };
    }

    /// Replaces the camera effects.
    pub fn set_effects(&mut self, effects: CameraEffects) {
        self.effects = effects;
    }

    /// The frame of `testbed` now; `seed` drives the pixel noise. With motion blur on, the
    /// sub-frames go back along each body's current velocity over the exposure.
    pub fn frame(&mut self, testbed: &Testbed, seed: u64) -> Result<RgbaImage, RenderError> {
        let subframes = self.capture(testbed)?;
        Ok(self.develop(subframes, seed, None)?.image)
    }

    /// [`Self::frame`] as RGB bytes (its alpha dropped), as image files hold it: the same
    /// values, finished without the alpha (see [`EffectsProcessor::apply_owned_rgb`]).
    pub fn frame_rgb(&mut self, testbed: &Testbed, seed: u64) -> Result<RgbImage, RenderError> {
        let mut subframes = self.capture(testbed)?;
        match self.kind {
            ViewKind::Camera => {
                self.processor
                    .apply_owned_rgb(subframes, &self.camera, &self.effects, seed)
            }
            ViewKind::Overview => {
                let img = subframes.swap_remove(0);
                RgbImage::from_raw(img.width(), img.height(), rgb_of(img.as_raw()))
                    .ok_or(RenderError::NonFinite("frame size"))
            }
        }
    }

    /// What the sensor is exposed to now: the sub-frames of [`Self::frame`], before the
    /// camera effects ([`Self::develop`] finishes them, later if need be).
    pub fn capture(&mut self, testbed: &Testbed) -> Result<Vec<RgbaImage>, RenderError> {
        let draws = self.capture_draws(testbed)?;
        self.render_draws(&draws, None)
    }

    /// What [`Self::capture`] would draw now, not yet drawn: one draw list per sub-frame
    /// (the bodies where they are now, or along their velocities for motion blur).
    /// [`Self::develop_draws`] draws and develops them later, when the region the
    /// controller will read is known.
    pub fn capture_draws(&mut self, testbed: &Testbed) -> Result<Vec<DrawList>, RenderError> {
        let offsets = match self.kind {
            ViewKind::Camera => self.effects.subframe_offsets_s(),
            ViewKind::Overview => vec![0.0],
        };
        offsets
            .into_iter()
            .map(|dt| {
                self.renderer
                    .testbed_draw_list(testbed, &self.view, &self.style, dt, &self.props)
            })
            .collect()
    }

    /// The sub-frames of `draws`, drawn and read back inside `region` alone (`None`: the
    /// whole frame; see [`Renderer::render_in`]).
    fn render_draws(
        &mut self,
        draws: &[DrawList],
        region: Option<PixelRect>,
    ) -> Result<Vec<RgbaImage>, RenderError> {
        draws
            .iter()
            .map(|d| self.renderer.render_in(&self.view.intrinsics, d, region))
            .collect()
    }

    /// The frame of [`Self::capture_draws`]'s lists, as [`Self::develop`] makes it from
    /// [`Self::capture`]'s sub-frames, pixel for pixel where it computes them. Where the
    /// effects develop `region` alone ([`develops_in_part`]: one sub-frame, no lens, no
    /// defocus), the sub-frame is drawn only inside the rectangle that bounds `region`
    /// (a scissor rectangle, cleared and read back there alone), since no other pixel
    /// reaches the developed ones; else it is drawn whole.
    pub fn develop_draws(
        &mut self,
        draws: &[DrawList],
        seed: u64,
        region: Option<Vec<PixelRect>>,
    ) -> Result<Developed, RenderError> {
        let bounds = match &region {
            Some(rects)
                if self.kind == ViewKind::Camera
                    && develops_in_part(draws.len(), &self.camera, &self.effects) =>
            {
                Some(PixelRect::bounding(rects))
            }
            _ => None,
        };
        let subframes = self.render_draws(draws, bounds)?;
        self.develop(subframes, seed, region)
    }

    /// Hands back a frame of [`Self::develop_draws`] of `draws` once it has been read: a
    /// partial frame's image and its one sub-frame are reset inside its region alone and
    /// the next partial frame is made into them ([`EffectsProcessor::recycle`],
    /// [`Renderer::recycle_frame`]), so that a tracking frame writes its region's pixels
    /// and not the whole frame's, twice. The frames are the same as fresh ones. A whole
    /// frame is dropped.
    pub fn recycle(&mut self, dev: Developed, draws: &[DrawList]) {
        let Some(rects) = dev.coverage else { return };
        if let (Some(mut subframes), [draw]) = (dev.subframes, draws)
            && subframes.len() == 1
        {
            // Drawn inside the rectangles' bounds alone (`develop_draws`).
            let bounds = PixelRect::bounding(&rects);
            self.renderer
                .recycle_frame(subframes.swap_remove(0), draw, Some(bounds));
        }
        self.processor.recycle(dev.image, &rects);
    }

    /// The frame from [`Self::capture`]'s sub-frames: through the camera effects (a
    /// camera view), computing only `region`'s pixels where the effects allow (see
    /// [`EffectsProcessor::apply_owned_in`]); exactly [`Self::frame`]'s pixels there.
    pub fn develop(
        &mut self,
        mut subframes: Vec<RgbaImage>,
        seed: u64,
        region: Option<Vec<controller::vision::PixelRect>>,
    ) -> Result<Developed, RenderError> {
        match self.kind {
            ViewKind::Camera => {
                self.processor
                    .apply_owned_in(subframes, &self.camera, &self.effects, seed, region)
            }
            ViewKind::Overview => Ok(Developed {
                image: subframes.swap_remove(0),
                coverage: None,
                subframes: None,
            }),
        }
    }
}

impl FrameSource {
    /// A label pass of `testbed` seen from `view` (see
    /// [`Renderer::testbed_id_draw_list`]), through the camera's lens distortion with
    /// nearest-pixel sampling so that labels stay exact, and no other effect.
    pub fn label_pass(
        &mut self,
        testbed: &Testbed,
        view: &View,
        occluders: bool,
    ) -> Result<RgbaImage, RenderError> {
        self.label_pass_in(testbed, view, occluders, None)
    }

    /// As [`Self::label_pass`], drawing only `region` of the pinhole image (see
    /// [`Renderer::render_in`]; `None`: all of it). Given a region from
    /// [`docksim_render::raycast::tire_region`] of the pass's solids, which holds every
    /// tire pixel, the pass is [`Self::label_pass`]'s pixel for pixel: nothing but the
    /// tires is drawn in a colour other than the black background.
    pub fn label_pass_in(
        &mut self,
        testbed: &Testbed,
        view: &View,
        occluders: bool,
        region: Option<controller::vision::PixelRect>,
    ) -> Result<RgbaImage, RenderError> {
        let draw = self
            .renderer
            .testbed_id_draw_list(testbed, view, occluders, &self.props)?;
        let img = self.renderer.render_in(&view.intrinsics, &draw, region)?;
        self.processor.distort_labels_owned(img, &self.camera)
    }

    /// Both label passes of [`Self::label_pass_in`] (with occluders, then without) drawn
    /// in one render pass ([`Renderer::render_label_pair`]: the tires first), each
    /// through the lens distortion.
    pub fn label_passes_in(
        &mut self,
        testbed: &Testbed,
        view: &View,
        region: Option<controller::vision::PixelRect>,
    ) -> Result<[RgbaImage; 2], RenderError> {
        let (tires, others) = self
            .renderer
            .testbed_id_draw_lists(testbed, view, &self.props)?;
        let [visible, unoccluded] =
            self.renderer
                .render_label_pair(&view.intrinsics, &tires, &others, region)?;
        Ok([
            self.processor.distort_labels_owned(visible, &self.camera)?,
            self.processor
                .distort_labels_owned(unoccluded, &self.camera)?,
        ])
    }

    /// [`Self::label_passes_in`]'s two images cropped to `region` clipped to the image
    /// (`None`: all of it), with that rectangle: exactly their pixels inside it. For a
    /// camera without lens distortion, through which the pinhole image is the label
    /// pass; `None` for one with a distortion (use [`Self::label_passes_in`]).
    pub fn label_passes_cropped(
        &mut self,
        testbed: &Testbed,
        view: &View,
        region: Option<controller::vision::PixelRect>,
    ) -> Result<Option<([RgbaImage; 2], controller::vision::PixelRect)>, RenderError> {
        if !self.camera.distortion.is_none() {
            return Ok(None);
        }
        let (tires, others) = self
            .renderer
            .testbed_id_draw_lists(testbed, view, &self.props)?;
        self.renderer
            .render_label_pair_cropped(&view.intrinsics, &tires, &others, region)
            .map(Some)
    }

    /// The solids the label pass with occluders draws (see
    /// [`Renderer::testbed_solids`]), for exact CPU depth.
    pub fn solids(
        &mut self,
        testbed: &Testbed,
        view: &View,
    ) -> Result<Vec<docksim_render::raycast::Solid>, RenderError> {
        self.renderer.testbed_solids(testbed, view, &self.props)
    }
}

/// Why a still could not be made.
#[derive(Debug, thiserror::Error)]
pub enum StillError {
    /// The testbed could not be built or driven.
    #[error(transparent)]
    Testbed(#[from] TestbedError),
    /// The requested time is not usable.
    #[error("--t {0}: must be finite, ≥ 0 and within the episode (or 3600 s)")]
    BadTime(f64),
}

/// The testbed at time `t_s` of the scene: the target flown along its motion profile
/// (seeded by `episode.seed`) by its articulated platform, the chaser holding its start
/// pose; the physics stepped at the scene's step from rest.
pub fn testbed_at(scene: &Scene, t_s: f64) -> Result<Testbed, StillError> {
    let limit = scene
        .episode
        .map_or(3600.0, |e| e.duration_s.max(t_s.min(3600.0)));
    if !t_s.is_finite() || t_s < 0.0 || t_s > limit {
        return Err(StillError::BadTime(t_s));
    }
    let mut tb = scene.testbed()?;
    let target = scene
        .target
        .clone()
        .ok_or(TestbedError::Missing("target"))?;
    let motion = target.motion.realize(scene.episode.map_or(0, |e| e.seed));
    let rest = target.rest_pose();
    let n = (t_s / tb.timing().dt_s).round() as u64;
    for _ in 0..n {
        let t = tb.time_s();
        tb.command_target_moving(&motion.pose_at(&rest, t), motion.rates(t))?;
        tb.step();
    }
    Ok(tb)
}
