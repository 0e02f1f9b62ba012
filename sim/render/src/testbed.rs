//! The whole testbed drawn from the Rapier world's colliders (the README's
//! layout): every solid collider of both platforms (plates, leg cylinders), the
//! piston rods between the leg joints, the four tires, the gripper's cradles and its
//! mechanism frame, each at the pose its body has in the world. The chaser's own body
//! therefore really hides the tires from the camera when it stands in the sight line.
//!
//! Two views: [`View::camera`], the navigation camera at O1 with the scene's intrinsics
//! (what the controller sees), and [`View::overview`], a third-person view of the whole
//! testbed for people. Sensors and the keypoint marker balls are not drawn.

use controller::camera::Camera;
use glam::{DMat3, DMat4, DQuat, DVec3, Quat, Vec3};
use image::RgbaImage;
use rapier3d::prelude::RigidBodyHandle;

use super::camera::to_f32_cols;
use super::device::{DrawList, Instance, Light, Pattern, PatternKind, Renderer};
use super::error::RenderError;
use super::gear::TIRE_SEGMENTS;
use super::mesh::MeshKey;
use docksim_world::contacts::ColliderRole;
use docksim_world::gear_parts::GearPart;
use docksim_world::testbed::{Testbed, nav_from_world_mm};

/// Facets around a platform cylinder or rod (not measured by the vision).
const PART_SEGMENTS: u32 = 32;

/// Where the picture is taken from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Intrinsics and image size (the mount, `elevation_deg`, is ignored: see below).
    pub intrinsics: Camera,
    /// Rotation O1 → view camera frame (OpenCV axes).
    pub cam_from_nav: DMat3,
    /// The eye in O1, mm.
    pub eye_nav_mm: DVec3,
    /// Draw the ceiling plane (the camera view uses the background colour instead: the
    /// ceiling is flat and evenly lit, so it is the same image at a fraction of the cost).
    pub ceiling: bool,
    /// Draw the floor plane and a marker for the navigation camera.
    pub floor: bool,
    /// The navigation camera's frame → O1, for its marker in the overview.
    pub nav_from_marker_cam: DMat3,
    /// A light direction (O1) replacing the style's: the overview lights the room from
    /// above, the camera view keeps the testbed's light from below.
    pub light_dir_nav: Option<DVec3>,
}

impl View {
    /// The navigation camera: at O1, at elevation λ, the scene's intrinsics.
    pub fn camera(camera: &Camera) -> Self {
        Self {
            intrinsics: *camera,
            cam_from_nav: camera.cam_from_nav(),
            eye_nav_mm: DVec3::ZERO,
            ceiling: false,
            floor: false,
            nav_from_marker_cam: camera.nav_from_cam(),
            light_dir_nav: None,
        }
    }

    /// A third-person view of the testbed, beside it (−Y1 side) and a little above the
    /// camera, looking at `look_at_nav_mm` (O1), with `camera`'s image size and a focal
    /// length that fits about 1.5 m across the image width.
    pub fn overview(camera: &Camera, look_at_nav_mm: DVec3) -> Self {
        let eye = look_at_nav_mm + DVec3::new(-450.0, -1500.0, -250.0);
        let forward = (look_at_nav_mm - eye).normalize();
        // Image "down" is +Z1 (Z1 points down), kept perpendicular to the optical axis.
        let down = (DVec3::Z - forward * forward.dot(DVec3::Z)).normalize();
        let right = down.cross(forward);
        // Rows of nav→cam are the camera axes (x right, y down, z forward) in O1.
        let cam_from_nav = DMat3::from_cols(right, down, forward).transpose();
        let (w, h) = (f64::from(camera.width_px), f64::from(camera.height_px));
        let f = w * 1570.0 / 1500.0;
        let intrinsics = Camera {
            fx_px: f,
            fy_px: f,
            cx_px: w / 2.0,
            cy_px: h / 2.0,
            distortion: Default::default(),
            ..*camera
        };
        Self {
            intrinsics,
            cam_from_nav,
            eye_nav_mm: eye,
            ceiling: true,
            floor: true,
            nav_from_marker_cam: camera.nav_from_cam(),
            light_dir_nav: Some(DVec3::new(0.5, 0.8, 1.0)),
        }
    }

    /// Model → view camera frame for a body with rotation `rot_nav` (body → O1), origin
    /// `origin_nav` (O1, mm) and scale `scale` along its own axes.
    fn model(&self, rot_nav: DMat3, origin_nav: DVec3, scale: DVec3) -> DMat4 {
        let r = self.cam_from_nav * rot_nav * DMat3::from_diagonal(scale);
        let t = self.cam_from_nav * (origin_nav - self.eye_nav_mm);
        DMat4::from_cols(
            r.x_axis.extend(0.0),
            r.y_axis.extend(0.0),
            r.z_axis.extend(0.0),
            t.extend(1.0),
        )
    }
}

/// Albedos (linear, 0..1) and lighting of the testbed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestbedStyle {
    /// Tire rubber.
    pub tire: [f32; 3],
    /// Platform plates and leg cylinders (anodised aluminium).
    pub platform: [f32; 3],
    /// Piston rods (polished).
    pub rod: [f32; 3],
    /// The gripper's cradles and mechanism frame.
    pub gripper: [f32; 3],
    /// The aircraft's belly panel above the gear (white-grey paint).
    pub belly: [f32; 3],
    /// The gear's oleo struts' outer cylinders (painted).
    pub strut: [f32; 3],
    /// The struts' chrome pistons.
    pub chrome: [f32; 3],
    /// The axles.
    pub axle: [f32; 3],
    /// The camera's bracket (dark anodised).
    pub bracket: [f32; 3],
    /// Ceiling albedo (and, lit, the camera view's background).
    pub ceiling: f32,
    /// Floor albedo (overview only).
    pub floor: [f32; 3],
    /// Height of the ceiling above the gear's rest O2, mm (the camera view's ceiling is
    /// the background; the overview draws the plane this far above the target's base).
    pub ceiling_above_mm: f64,
    /// Direction the light travels, O1 (Z1 down): from below and behind the camera up
    /// toward the ceiling.
    pub light_dir_nav: DVec3,
    /// Ambient term.
    pub ambient: f64,
    /// Directional weight.
    pub diffuse: f64,
    /// The light's colour (linear RGB multipliers; white [1, 1, 1]).
    pub light_colour: [f32; 3],
    /// A texture on the ceiling (the camera view's backdrop); when set, the camera view
    /// draws the ceiling plane instead of its uniform shade.
    pub backdrop: Pattern,
    /// A texture on the floor (overview).
    pub floor_pattern: Pattern,
}

impl Default for TestbedStyle {
    fn default() -> Self {
        Self {
            tire: [0.12; 3],
            platform: [0.85, 0.86, 0.88],
            rod: [0.92; 3],
            gripper: [0.80, 0.80, 0.78],
            belly: [0.78, 0.79, 0.80],
            strut: [0.70, 0.70, 0.72],
            chrome: [0.85, 0.86, 0.88],
            axle: [0.60, 0.60, 0.62],
            bracket: [0.30, 0.30, 0.33],
            ceiling: 0.9,
            floor: [0.62, 0.6, 0.56],
            ceiling_above_mm: 300.0,
            light_dir_nav: DVec3::new(0.3, 0.2, -1.0),
            ambient: 0.35,
            diffuse: 0.65,
            light_colour: [1.0; 3],
            backdrop: Pattern::default(),
            floor_pattern: Pattern::default(),
        }
    }
}

/// The shape of a [`Prop`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PropShape {
    /// A box.
    Cube,
    /// A cylinder along the prop's own y axis.
    Cylinder,
}

/// An object in the scene that is not part of the testbed (a dataset's distractor): drawn,
/// hiding what is behind it, and an occluder in the label passes and depth; not in the
/// physics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prop {
    /// Its shape.
    pub shape: PropShape,
    /// Prop axes → O1.
    pub rot_nav: DMat3,
    /// Its centre, O1, mm.
    pub centre_nav_mm: DVec3,
    /// Its size along its own axes, mm (a cylinder: diameter, length, diameter).
    pub size_mm: DVec3,
    /// Albedo, linear RGB.
    pub colour: [f32; 3],
    /// Its texture.
    pub pattern: Pattern,
}

impl TestbedStyle {
    /// The lit shade of the ceiling: the camera view's background.
    pub fn ceiling_shade(&self) -> f32 {
        let to_light = -self.light_dir_nav.normalize_or_zero();
        let lit = self.ambient + self.diffuse * to_light.dot(DVec3::Z).max(0.0);
        (f64::from(self.ceiling) * lit).clamp(0.0, 1.0) as f32
    }

    /// The camera view's background: the ceiling's shade in the light's colour.
    fn background(&self) -> [f32; 3] {
        let shade = self.ceiling_shade();
        if self.light_colour == [1.0; 3] {
            return [shade; 3];
        }
        self.light_colour.map(|c| (shade * c).clamp(0.0, 1.0))
    }
}

impl Renderer {
    /// The draw list of `testbed` seen from `view` with `style`, each body moved back
    /// along its current velocity by `rewind_s` seconds (a motion-blur sub-frame; 0: the
    /// bodies as they are).
    pub fn testbed_draw_list(
        &mut self,
        testbed: &Testbed,
        view: &View,
        style: &TestbedStyle,
        rewind_s: f64,
        props: &[Prop],
    ) -> Result<DrawList, RenderError> {
        self.paint_testbed(testbed, view, Paint::Shaded(style), rewind_s, props)
    }

    /// A label pass of `testbed` from `view`: tire k flat in [`tire_id_colour`]`(k)`,
    /// every other body flat black when `occluders` (so it hides what is behind it) or
    /// left out, on black (`props` likewise). Read the frame with [`tire_id_of`].
    pub fn testbed_id_draw_list(
        &mut self,
        testbed: &Testbed,
        view: &View,
        occluders: bool,
        props: &[Prop],
    ) -> Result<DrawList, RenderError> {
        self.paint_testbed(testbed, view, Paint::TireIds { occluders }, 0.0, props)
    }

    /// Both label passes' draw lists at once, for [`Renderer::render_label_pair`]: the
    /// tires alone (the pass without occluders, `testbed_id_draw_list(.., false, ..)`)
    /// and every other body of the pass with occluders, each in its order there.
    pub fn testbed_id_draw_lists(
        &mut self,
        testbed: &Testbed,
        view: &View,
        props: &[Prop],
    ) -> Result<(DrawList, DrawList), RenderError> {
        let all = self.testbed_id_draw_list(testbed, view, true, props)?;
        let is_tire = |i: &Instance| (0..4).any(|k| tire_id_colour(k) == i.colour);
        let (tires, others): (Vec<Instance>, Vec<Instance>) =
            all.instances.iter().partition(|i| is_tire(i));
        Ok((
            DrawList {
                instances: tires,
                ..all.clone()
            },
            DrawList {
                instances: others,
                ..all
            },
        ))
    }

    /// The solids of the label pass with occluders (every collider and piston rod
    /// `testbed_id_draw_list` draws), for exact CPU depth ([`super::raycast`]).
    pub fn testbed_solids(
        &mut self,
        testbed: &Testbed,
        view: &View,
        props: &[Prop],
    ) -> Result<Vec<super::raycast::Solid>, RenderError> {
        use super::raycast::{Solid, SolidShape};
        let draw = self.testbed_id_draw_list(testbed, view, true, props)?;
        let mut out = Vec::with_capacity(draw.instances.len());
        for inst in &draw.instances {
            let shape = match self.mesh_key(inst.mesh_id) {
                Some(MeshKey::UnitCylinder(_)) => SolidShape::Cylinder,
                Some(MeshKey::UnitCube) => SolidShape::Cube,
                _ => continue,
            };
            let tire = (0..4).find(|&k| tire_id_colour(k) == inst.colour);
            let model = glam::Mat4::from_cols_array_2d(&inst.model).as_dmat4();
            if let Some(s) = Solid::new(shape, &model, tire) {
                out.push(s);
            }
        }
        Ok(out)
    }

    fn paint_testbed(
        &mut self,
        testbed: &Testbed,
        view: &View,
        paint: Paint<'_>,
        rewind_s: f64,
        props: &[Prop],
    ) -> Result<DrawList, RenderError> {
        let style = match paint {
            Paint::Shaded(s) => *s,
            Paint::TireIds { .. } => TestbedStyle::default(),
        };
        let (ids, occluders) = match paint {
            Paint::Shaded(_) => (false, true),
            Paint::TireIds { occluders } => (true, occluders),
        };
        let other = |c: [f32; 3]| -> Option<[f32; 3]> {
            match (ids, occluders) {
                (false, _) => Some(c),
                (true, true) => Some([0.0; 3]),
                (true, false) => None,
            }
        };
        if !rewind_s.is_finite() {
            return Err(RenderError::NonFinite("motion-blur time offset"));
        }
        let world = testbed.world();
        let tau = rewind_s as f32;
        // A world point (m) and rotation on `body`, `rewind_s` earlier.
        let rewind = |body: Option<RigidBodyHandle>, p: Vec3, q: Quat| -> (Vec3, Quat) {
            match body.and_then(|h| world.bodies.get(h)) {
                Some(b) if tau != 0.0 => (
                    p - b.velocity_at_point(p) * tau,
                    (Quat::from_scaled_axis(-b.angvel() * tau) * q).normalize(),
                ),
                _ => (p, q),
            }
        };
        let w_inv = DQuat::from_rotation_x(std::f64::consts::PI); // Rx(π) is its own inverse
        let mut instances = Vec::with_capacity(64);
        // Colliders in handle order: a fixed, deterministic order.
        let mut colliders: Vec<_> = world.colliders.iter().collect();
        colliders.sort_by_key(|(h, _)| h.into_raw_parts());
        for (handle, collider) in colliders {
            if collider.is_sensor() {
                continue;
            }
            let Some(info) = testbed.collider_info(handle) else {
                continue;
            };
            let colour = match info.role {
                ColliderRole::Tire(k) if ids => Some(tire_id_colour(k)),
                ColliderRole::Tire(_) => Some(style.tire),
                ColliderRole::TargetPlatform | ColliderRole::ChaserPlatform => {
                    other(style.platform)
                }
                ColliderRole::Cradle(_) | ColliderRole::Mechanism => other(style.gripper),
                ColliderRole::GearStructure(part) => other(match part {
                    GearPart::Belly => style.belly,
                    GearPart::Strut => style.strut,
                    GearPart::Piston => style.chrome,
                    GearPart::Axle => style.axle,
                }),
                ColliderRole::CameraMount => other(style.bracket),
                ColliderRole::Keypoint(_) | ColliderRole::Zone(_) => None,
            };
            let Some(colour) = colour else {
                continue;
            };
            let pose = collider.position();
            let (p, q) = rewind(collider.parent(), pose.translation, pose.rotation);
            let rot = DMat3::from_quat((w_inv * q.as_dquat()).normalize());
            let origin = nav_from_world_mm(p.as_dvec3() * 1000.0);
            let shape = collider.shape();
            let (mesh, scale) = if let Some(c) = docksim_world::cylinder::cylinder_of(shape) {
                let n = if matches!(info.role, ColliderRole::Tire(_)) {
                    TIRE_SEGMENTS
                } else {
                    PART_SEGMENTS
                };
                let r = f64::from(c.radius) * 1000.0;
                let hw = f64::from(c.half_height) * 2000.0;
                (MeshKey::UnitCylinder(n), DVec3::new(r, hw, r))
            } else if let Some(b) = shape.as_cuboid() {
                (MeshKey::UnitCube, b.half_extents.as_dvec3() * 2000.0)
            } else {
                // The testbed builds only cylinders and cuboids besides the markers.
                continue;
            };
            instances.push(Instance {
                mesh_id: self.mesh(mesh)?,
                model: to_f32_cols(&view.model(rot, origin, scale)),
                colour,
                pattern: Default::default(),
            });
        }
        // Props: still, in O1.
        for prop in props {
            let Some(colour) = other(prop.colour) else {
                continue;
            };
            if !(prop.size_mm.is_finite() && prop.size_mm.min_element() > 0.0) {
                return Err(RenderError::NonFinite("prop size (must be > 0)"));
            }
            let mesh = match prop.shape {
                PropShape::Cube => MeshKey::UnitCube,
                PropShape::Cylinder => MeshKey::UnitCylinder(PART_SEGMENTS),
            };
            // The unit cylinder has radius 1: half its diameter across.
            let scale = match prop.shape {
                PropShape::Cube => prop.size_mm,
                PropShape::Cylinder => prop.size_mm * DVec3::new(0.5, 1.0, 0.5),
            };
            instances.push(Instance {
                mesh_id: self.mesh(mesh)?,
                model: to_f32_cols(&view.model(prop.rot_nav, prop.centre_nav_mm, scale)),
                colour,
                pattern: if ids {
                    Pattern::default()
                } else {
                    prop.pattern
                },
            });
        }
        // Piston rods: from each leg's base joint to its top joint.
        let rod = self.mesh(MeshKey::UnitCylinder(PART_SEGMENTS))?;
        let rod_colour = other(style.rod);
        for rig in [testbed.target(), testbed.chaser()]
            .into_iter()
            .filter(|_| rod_colour.is_some())
        {
            let radius = rig.config().piston_radius_mm;
            let joints = rig.leg_joints_world_mm(&world.bodies);
            for (leg, (a, b)) in joints.into_iter().enumerate() {
                let moved = |body, p: DVec3| {
                    let (p, _) = rewind(Some(body), (p / 1000.0).as_vec3(), Quat::IDENTITY);
                    nav_from_world_mm(p.as_dvec3() * 1000.0)
                };
                let (a, b) = (moved(rig.cylinders()[leg], a), moved(rig.top(), b));
                let d = b - a;
                let len = d.length();
                if len <= 0.0 || !len.is_finite() {
                    continue;
                }
                let rot = DMat3::from_quat(DQuat::from_rotation_arc(DVec3::Y, d / len));
                instances.push(Instance {
                    mesh_id: rod,
                    model: to_f32_cols(&view.model(
                        rot,
                        (a + b) / 2.0,
                        DVec3::new(radius, len, radius),
                    )),
                    colour: rod_colour.unwrap_or_default(),
                    pattern: Default::default(),
                });
            }
        }
        let target_base_z = docksim_world::mount::target_base(testbed.target_config()).z;
        let backdrop = style.backdrop.kind != PatternKind::None;
        if (view.ceiling || backdrop) && !ids {
            let quad = self.mesh(MeshKey::UnitQuad)?;
            let z = target_base_z - style.ceiling_above_mm;
            instances.push(Instance {
                mesh_id: quad,
                model: to_f32_cols(&view.model(
                    DMat3::IDENTITY,
                    DVec3::new(400.0, 0.0, z),
                    DVec3::new(20_000.0, 20_000.0, 1.0),
                )),
                colour: [style.ceiling; 3],
                pattern: style.backdrop,
            });
        }
        if view.floor && !ids {
            let quad = self.mesh(MeshKey::UnitQuad)?;
            let cube = self.mesh(MeshKey::UnitCube)?;
            let floor_z = testbed.chaser_config().base_position_mm[2];
            instances.push(Instance {
                mesh_id: quad,
                model: to_f32_cols(&view.model(
                    DMat3::IDENTITY,
                    DVec3::new(400.0, 0.0, floor_z + 1.0),
                    DVec3::new(20_000.0, 20_000.0, 1.0),
                )),
                colour: style.floor,
                pattern: style.floor_pattern,
            });
            // The navigation camera: a small dark body at O1 looking along its axis.
            let nav_from_cam = view.nav_from_marker_cam;
            instances.push(Instance {
                mesh_id: cube,
                model: to_f32_cols(&view.model(
                    nav_from_cam,
                    DVec3::ZERO,
                    DVec3::new(40.0, 40.0, 60.0),
                )),
                colour: [0.15, 0.15, 0.2],
                pattern: Default::default(),
            });
        }
        let to_light_nav = -view
            .light_dir_nav
            .unwrap_or(style.light_dir_nav)
            .try_normalize()
            .ok_or(RenderError::NonFinite("light direction"))?;
        let background = if ids {
            [0.0; 3]
        } else if view.ceiling {
            [0.75, 0.8, 0.85]
        } else {
            style.background()
        };
        let (ambient, diffuse) = if ids {
            (1.0, 0.0)
        } else {
            (style.ambient, style.diffuse)
        };
        Ok(DrawList {
            instances,
            light: Light {
                to_light_cam: view.cam_from_nav * to_light_nav,
                ambient,
                diffuse,
                colour: if ids { [1.0; 3] } else { style.light_colour },
            },
            background,
        })
    }

    /// `testbed` as `view` sees it, in `style`.
    pub fn render_testbed(
        &mut self,
        testbed: &Testbed,
        view: &View,
        style: &TestbedStyle,
    ) -> Result<RgbaImage, RenderError> {
        let draw = self.testbed_draw_list(testbed, view, style, 0.0, &[])?;
        self.render(&view.intrinsics, &draw)
    }
}

/// How a testbed pass paints its bodies.
#[derive(Debug, Clone, Copy)]
enum Paint<'a> {
    /// Lit, in a style.
    Shaded(&'a TestbedStyle),
    /// Flat tire ids (see [`Renderer::testbed_id_draw_list`]).
    TireIds { occluders: bool },
}

/// Red level of tire k (`TireId::ALL` order) in a label pass: 50·(k + 1) of 255.
pub fn tire_id_colour(k: usize) -> [f32; 3] {
    [(50.0 * (k as f32 + 1.0)) / 255.0, 0.0, 0.0]
}

/// The tire (0..4) a label-pass pixel shows, if any (anti-aliased edge pixels, which mix
/// levels, count as none).
pub fn tire_id_of(px: &image::Rgba<u8>) -> Option<usize> {
    let r = px[0];
    (px[1] == 0 && px[2] == 0 && r.is_multiple_of(50) && (50..=200).contains(&r))
        .then(|| usize::from(r / 50 - 1))
}
