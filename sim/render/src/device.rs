//! The renderer: one wgpu instance, adapter, device, queue and pipeline for every frame,
//! an RGBA8 colour target and a Depth32Float depth target (depth test on), the meshes
//! it holds, and the draw call.

use std::time::Duration;

use bytemuck::{Pod, Zeroable};
use controller::camera::Camera;
use controller::vision::PixelRect;
use glam::DVec3;
use image::RgbaImage;

use super::camera::projection;
use super::error::RenderError;
use super::mesh::{Mesh, MeshKey};
use super::readback::Readback;

pub mod choice;
mod label_pair;
use label_pair::misses;

/// Colour target format: linear (not sRGB), so stored bytes are the shader's outputs.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Depth target format.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Near plane, mm.
pub const NEAR_MM: f64 = 10.0;
/// Far plane, mm.
pub const FAR_MM: f64 = 100_000.0;
/// Samples per pixel (MSAA, resolved into the colour target), in order of preference: the
/// first the adapter supports for both targets' formats, else 1. Anti-aliased edges keep
/// the tires' image centroids within a small fraction of a pixel of their areas'.
pub const MSAA_SAMPLES: [u32; 2] = [8, 4];
/// How long a frame may take to render and read back (llvmpipe can be slow).
pub const READBACK_TIMEOUT: Duration = Duration::from_secs(30);

/// A mesh registered with a [`Renderer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MeshId(pub usize);

/// One mesh drawn once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Instance {
    /// Which mesh.
    pub mesh_id: MeshId,
    /// Model → camera frame (OpenCV axes, mm), column-major (`model[c]` is column c).
    pub model: [[f32; 4]; 4],
    /// Linear RGB albedo, 0..1.
    pub colour: [f32; 3],
    /// A procedural texture mixing `colour` with a second albedo (none: plain).
    pub pattern: Pattern,
}

/// Which procedural texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PatternKind {
    /// Plain: the instance's colour.
    #[default]
    None,
    /// A 3-D checkerboard of `scale_mm` cells.
    Checker,
    /// Stripes `scale_mm` apart (a fabric or panel look).
    Stripes,
    /// Smooth value noise of feature size `scale_mm`, two octaves (concrete, carpet).
    Noise,
}

/// A procedural texture, evaluated per fragment on the camera-frame position (mm): the
/// camera and the props it textures are still within a frame, so the texture stays on
/// its surface.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pattern {
    /// Which texture.
    pub kind: PatternKind,
    /// Its feature size, mm (> 0).
    pub scale_mm: f32,
    /// The second albedo, linear RGB 0..1.
    pub colour2: [f32; 3],
}

impl Pattern {
    /// Its kind as the shader's code (0 plain, 1 checker, 2 stripes, 3 noise).
    fn code(&self) -> f32 {
        match self.kind {
            PatternKind::None => 0.0,
            PatternKind::Checker => 1.0,
            PatternKind::Stripes => 2.0,
            PatternKind::Noise => 3.0,
        }
    }
}

/// Ambient plus one directional light, Lambertian.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Unit vector toward the light, camera frame.
    pub to_light_cam: DVec3,
    /// Ambient term (fraction of the albedo).
    pub ambient: f64,
    /// Weight of the directional term.
    pub diffuse: f64,
    /// The light's colour, linear RGB multipliers of both terms ([1, 1, 1]: white).
    pub colour: [f32; 3],
}

/// What one frame draws.
#[derive(Debug, Clone, PartialEq)]
pub struct DrawList {
    /// The instances, in any order (depth-tested).
    pub instances: Vec<Instance>,
    /// The light.
    pub light: Light,
    /// Linear RGB of pixels nothing covers.
    pub background: [f32; 3],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Globals {
    proj: [[f32; 4]; 4],
    to_light: [f32; 4],
    shading: [f32; 4],
    light_colour: [f32; 4],
    /// The background (rgb; a = 1), for a clear inside a scissor rectangle.
    background: [f32; 4],
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct InstanceRaw {
    model: [[f32; 4]; 4],
    colour: [f32; 4],
    /// Second albedo; w: the pattern's code.
    colour2: [f32; 4],
    /// x: 1 / feature size (1/mm).
    pattern: [f32; 4],
}

const INSTANCE_SIZE: u64 = std::mem::size_of::<InstanceRaw>() as u64;

#[derive(Debug)]
struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
    /// The corners of the vertices' box (mesh frame), for culling against a region.
    corners: [glam::DVec3; 8],
}

/// The offscreen renderer. Built once; every frame reuses its device and pipeline.
#[derive(Debug)]
pub struct Renderer {
    info: wgpu::AdapterInfo,
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// Instances without a texture.
    pipeline: wgpu::RenderPipeline,
    /// Instances with a procedural texture ([`Pattern`]).
    textured: wgpu::RenderPipeline,
    /// Both label passes at once: a tire to both targets ...
    ids_both: wgpu::RenderPipeline,
    /// ... any other body to the first alone.
    ids_first: wgpu::RenderPipeline,
    /// Both label targets cleared inside the scissor rectangle.
    clear_ids: wgpu::RenderPipeline,
    /// The frame's target cleared inside the scissor rectangle ([`Self::render_in`]).
    clear_frame: wgpu::RenderPipeline,
    /// The second target of [`Self::render_label_pair`], made on its first use.
    second: Option<ColourTarget>,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    color: wgpu::Texture,
    color_view: wgpu::TextureView,
    msaa_view: Option<wgpu::TextureView>,
    samples: u32,
    depth_view: wgpu::TextureView,
    readback: Readback,
    instances: wgpu::Buffer,
    instance_capacity: u64,
    meshes: Vec<GpuMesh>,
    width: u32,
    height: u32,
    /// Meshes made from a [`MeshKey`], once each.
    keyed: std::collections::HashMap<MeshKey, MeshId>,
}

/// `background` as the colour target stores it (alpha 1), to rounding: the pixels a
/// region's readback leaves undrawn.
fn background_bytes(background: [f32; 3]) -> [u8; 4] {
    let b = background.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8);
    [b[0], b[1], b[2], 255]
}

/// A colour target (resolved from a multisampled one when MSAA is on) and its readback.
#[derive(Debug)]
struct ColourTarget {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    msaa_view: Option<wgpu::TextureView>,
    readback: Readback,
}

impl ColourTarget {
    fn new(device: &wgpu::Device, width: u32, height: u32, samples: u32) -> Self {
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("colour target"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: COLOR_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let msaa_view = (samples > 1).then(|| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some("multisampled colour target"),
                    size,
                    mip_level_count: 1,
                    sample_count: samples,
                    dimension: wgpu::TextureDimension::D2,
                    format: COLOR_FORMAT,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        });
        Self {
            view: texture.create_view(&Default::default()),
            texture,
            msaa_view,
            readback: Readback::new(device, width, height),
        }
    }
}

fn adapter_list(adapters: &[wgpu::AdapterInfo]) -> String {
    let names: Vec<String> = adapters
        .iter()
        .map(|i| format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type))
        .collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}

/// The adapters wgpu finds on the backends `WGPU_BACKEND` allows (all when unset), in
/// its order, and the index of the one docksim draws on ([`choice`]: the one
/// `WGPU_ADAPTER_NAME` names, else the best ranked).
pub fn adapters_and_choice() -> (Vec<wgpu::AdapterInfo>, Result<usize, RenderError>) {
    let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    let backends = desc.backends;
    let instance = wgpu::Instance::new(desc);
    let adapters = pollster::block_on(instance.enumerate_adapters(backends));
    let infos: Vec<wgpu::AdapterInfo> = adapters.iter().map(wgpu::Adapter::get_info).collect();
    let chosen = choose(&infos, backends);
    (infos, chosen)
}

/// [`choice::identity`] of the adapter a renderer made now would draw on.
pub fn chosen_identity() -> Result<String, RenderError> {
    let (infos, chosen) = adapters_and_choice();
    Ok(choice::identity(&infos[chosen?]))
}

/// Which of `infos` to draw on (see [`adapters_and_choice`]).
fn choose(infos: &[wgpu::AdapterInfo], backends: wgpu::Backends) -> Result<usize, RenderError> {
    let preference = choice::Preference::from_env();
    if let Ok(wanted) = std::env::var("WGPU_ADAPTER_NAME") {
        return choice::named(infos, &wanted, preference).ok_or_else(|| {
            RenderError::AdapterNotNamed {
                wanted,
                found: adapter_list(infos),
            }
        });
    }
    choice::preferred(infos, preference).ok_or_else(|| RenderError::NoAdapter {
        backends: format!("{backends:?}"),
        reason: "wgpu enumerated none".into(),
    })
}

/// The adapter to draw on, of those `instance` finds on `backends` (see [`choice`]).
async fn pick_adapter(
    instance: &wgpu::Instance,
    backends: wgpu::Backends,
) -> Result<wgpu::Adapter, RenderError> {
    let mut adapters = instance.enumerate_adapters(backends).await;
    let infos: Vec<wgpu::AdapterInfo> = adapters.iter().map(wgpu::Adapter::get_info).collect();
    let k = choose(&infos, backends)?;
    Ok(adapters.swap_remove(k))
}

impl Renderer {
    /// A renderer of `width × height` frames on the adapter the environment picks
    /// (`WGPU_BACKEND`, `WGPU_ADAPTER_NAME`, `WGPU_POWER_PREF`).
    /// Anti-aliased with the most samples per pixel the adapter supports.
    pub fn new(width: u32, height: u32) -> Result<Self, RenderError> {
        Self::with_max_samples(width, height, u32::MAX)
    }

    /// As [`Self::new`] with at most `max_samples` samples per pixel (1: no
    /// anti-aliasing, each pixel sampled at its centre).
    pub fn with_max_samples(
        width: u32,
        height: u32,
        max_samples: u32,
    ) -> Result<Self, RenderError> {
        pollster::block_on(Self::new_async(width, height, max_samples))
    }

    async fn new_async(width: u32, height: u32, max_samples: u32) -> Result<Self, RenderError> {
        if width == 0 || height == 0 {
            return Err(RenderError::BadSize {
                width,
                height,
                reason: "both sides must be positive".into(),
            });
        }
        let desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let adapter = pick_adapter(&instance, backends).await?;
        let info = adapter.get_info();
        let limits = adapter.limits();
        if width > limits.max_texture_dimension_2d || height > limits.max_texture_dimension_2d {
            return Err(RenderError::BadSize {
                width,
                height,
                reason: format!(
                    "{} holds textures up to {} px a side",
                    info.name, limits.max_texture_dimension_2d
                ),
            });
        }
        // The most samples both formats support: 8 needs the adapter-specific format
        // features, 4 is WebGPU's guarantee for these formats, 1 the fallback.
        let specific = adapter
            .features()
            .contains(wgpu::Features::TEXTURE_ADAPTER_SPECIFIC_FORMAT_FEATURES);
        let samples = MSAA_SAMPLES
            .iter()
            .copied()
            .find(|&n| {
                n <= max_samples
                    && (n == 4 || specific)
                    && [COLOR_FORMAT, DEPTH_FORMAT].iter().all(|f| {
                        adapter
                            .get_texture_format_features(*f)
                            .flags
                            .sample_count_supported(n)
                    })
            })
            .unwrap_or(1);
        let required_features = if samples == 4 || samples == 1 {
            wgpu::Features::empty()
        } else {
            wgpu::Features::TEXTURE_ADAPTER_SPECIFIC_FORMAT_FEATURES
        };
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("docksim"),
                required_features,
                required_limits: limits,
                ..Default::default()
            })
            .await
            .map_err(|error| RenderError::Device {
                adapter: info.name.clone(),
                error,
            })?;

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("docksim shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let globals = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: std::mem::size_of::<Globals>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &bgl,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("docksim"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });
        let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attrs = wgpu::vertex_attr_array![
            2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4,
            7 => Float32x4, 8 => Float32x4
        ];
        let target = |write_mask| {
            Some(wgpu::ColorTargetState {
                format: COLOR_FORMAT,
                blend: None,
                write_mask,
            })
        };
        // Every pipeline: `vs` with `buffers`, `primitive`, depth written and tested by
        // `depth_compare`, `fs` writing `targets`.
        let make = |label: &str,
                    vs: &str,
                    buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
                    primitive: wgpu::PrimitiveState,
                    depth_compare: wgpu::CompareFunction,
                    fs: &str,
                    targets: &[Option<wgpu::ColorTargetState>]| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive,
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(depth_compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: samples,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let mesh_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<[f32; 6]>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &vertex_attrs,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: INSTANCE_SIZE,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &instance_attrs,
            }),
        ];
        let mesh_primitive = wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            // Closed meshes, counter-clockwise seen from outside: front faces are
            // counter-clockwise as WebGPU counts them (the projection's y flip and the
            // framebuffer's cancel). Back faces are culled: half the fragments of a
            // software rasterizer. Tests compare against the unculled model.
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: Some(wgpu::Face::Back),
            ..Default::default()
        };
        let make_pipeline = |vs: &str, fs: &str, targets: &[Option<wgpu::ColorTargetState>]| {
            make(
                "docksim",
                vs,
                &mesh_buffers,
                mesh_primitive,
                wgpu::CompareFunction::Less,
                fs,
                targets,
            )
        };
        let all = wgpu::ColorWrites::ALL;
        let pipeline = make_pipeline("vs_plain", "fs_plain", &[target(all)]);
        let textured = make_pipeline("vs_main", "fs_main", &[target(all)]);
        let ids_both = make_pipeline("vs_plain", "fs_ids", &[target(all), target(all)]);
        let ids_first = make_pipeline(
            "vs_plain",
            "fs_ids",
            &[target(all), target(wgpu::ColorWrites::empty())],
        );
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        // A clear inside the scissor rectangle: a triangle over the whole viewport at the
        // far plane in the background colour, written whatever the depth (a
        // `LoadOp::Clear` would clear the whole targets). `fs` writes `targets`.
        let make_clear = |fs: &str, targets: &[Option<wgpu::ColorTargetState>]| {
            make(
                "scissored clear",
                "vs_clear",
                &[],
                wgpu::PrimitiveState::default(),
                wgpu::CompareFunction::Always,
                fs,
                targets,
            )
        };
        let clear_ids = make_clear("fs_clear_ids", &[target(all), target(all)]);
        let clear_frame = make_clear("fs_clear", &[target(all)]);
        let ColourTarget {
            texture: color,
            view: color_view,
            msaa_view,
            readback,
        } = ColourTarget::new(&device, width, height, samples);
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("depth target"),
            size,
            mip_level_count: 1,
            sample_count: samples,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let depth_view = depth.create_view(&Default::default());
        let instance_capacity = 16;
        let instances = Self::instance_buffer(&device, instance_capacity);
        Ok(Self {
            info,
            device,
            queue,
            pipeline,
            textured,
            ids_both,
            ids_first,
            clear_ids,
            clear_frame,
            second: None,
            globals,
            bind_group,
            color,
            color_view,
            msaa_view,
            samples,
            depth_view,
            readback,
            instances,
            instance_capacity,
            meshes: Vec::new(),
            width,
            height,
            keyed: Default::default(),
        })
    }

    /// The mesh `key` names, made and uploaded on first use.
    pub fn mesh(&mut self, key: MeshKey) -> Result<MeshId, RenderError> {
        if let Some(&id) = self.keyed.get(&key) {
            return Ok(id);
        }
        let id = self.add_mesh(&key.build())?;
        self.keyed.insert(key, id);
        Ok(id)
    }

    /// The key a mesh was made from ([`Self::mesh`]), if any.
    pub fn mesh_key(&self, id: MeshId) -> Option<MeshKey> {
        self.keyed
            .iter()
            .find_map(|(k, &v)| (v == id).then_some(*k))
    }

    fn instance_buffer(device: &wgpu::Device, capacity: u64) -> wgpu::Buffer {
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: capacity * INSTANCE_SIZE,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// The adapter in use (name, backend, driver).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// Samples per pixel in use (1 or one of [`MSAA_SAMPLES`]).
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// The target's size, pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Uploads `mesh` and returns its id for [`Instance::mesh_id`].
    pub fn add_mesh(&mut self, mesh: &Mesh) -> Result<MeshId, RenderError> {
        if !mesh.is_valid() {
            return Err(RenderError::NonFinite(
                "mesh vertex (or an index out of range)",
            ));
        }
        let vertices = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("mesh vertices"),
            size: (std::mem::size_of_val(mesh.vertices.as_slice()) as u64).max(4),
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue
            .write_buffer(&vertices, 0, bytemuck::cast_slice(&mesh.vertices));
        let indices = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("mesh indices"),
            size: (std::mem::size_of_val(mesh.indices.as_slice()) as u64).max(4),
            usage: wgpu::BufferUsages::INDEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.queue
            .write_buffer(&indices, 0, bytemuck::cast_slice(&mesh.indices));
        let (mut lo, mut hi) = (
            glam::DVec3::splat(f64::INFINITY),
            glam::DVec3::splat(f64::NEG_INFINITY),
        );
        for v in &mesh.vertices {
            let p = glam::DVec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
            (lo, hi) = (lo.min(p), hi.max(p));
        }
        let corners = std::array::from_fn(|k| {
            glam::DVec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            )
        });
        self.meshes.push(GpuMesh {
            vertices,
            indices,
            count: mesh.indices.len() as u32,
            corners,
        });
        Ok(MeshId(self.meshes.len() - 1))
    }

    /// Renders `draw` as `camera` sees it (its intrinsics; no distortion) and reads the
    /// frame back.
    pub fn render(&mut self, camera: &Camera, draw: &DrawList) -> Result<RgbaImage, RenderError> {
        self.render_in(camera, draw, None)
    }

    /// As [`Self::render`], drawing and reading back only `region`'s pixels (a scissor
    /// rectangle; `None`: the whole frame): inside it the pixels are exactly
    /// [`Self::render`]'s, outside it the background colour. A region of no pixels draws
    /// nothing.
    pub fn render_in(
        &mut self,
        camera: &Camera,
        draw: &DrawList,
        region: Option<PixelRect>,
    ) -> Result<RgbaImage, RenderError> {
        self.upload(camera, draw)?;
        let mut encoder = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        {
            // Inside a region the target is cleared there alone, by `clear_frame` (the
            // pixels outside are neither drawn nor read back), as the label passes are.
            let scissored = region.is_some();
            let mut ops = self.colour_ops(draw.background);
            if scissored {
                ops.load = wgpu::LoadOp::Load;
                // A discarded multisampled target would be cleared whole by wgpu before
                // this load (see `begin_pass`): kept.
                ops.store = wgpu::StoreOp::Store;
            }
            let target = wgpu::RenderPassColorAttachment {
                view: self.msaa_view.as_ref().unwrap_or(&self.color_view),
                depth_slice: None,
                resolve_target: self.msaa_view.as_ref().map(|_| &self.color_view),
                ops,
            };
            let mut pass = self.begin_pass(&mut encoder, &[Some(target)], !scissored);
            if scissored && self.set_scissor(&mut pass, region) {
                pass.set_pipeline(&self.clear_frame);
                pass.set_bind_group(0, &self.bind_group, &[]);
                pass.draw(0..3, 0..1);
            }
            self.draw_instances(&mut pass, camera, draw, region, |_, textured| {
                if textured {
                    &self.textured
                } else {
                    &self.pipeline
                }
            });
        }
        self.readback.read_in(
            &self.device,
            &self.queue,
            encoder,
            &self.color,
            region,
            background_bytes(draw.background),
            READBACK_TIMEOUT,
        )
    }

    /// Hands back an image [`Self::render_in`] made of `draw` inside `region`, once read:
    /// the next frame of the same background is read back into it, only its region's
    /// pixels written ([`Readback::recycle`]; the same image as a fresh one).
    pub fn recycle_frame(&mut self, image: RgbaImage, draw: &DrawList, region: Option<PixelRect>) {
        let fill = background_bytes(draw.background);
        self.readback.recycle(image, fill, region);
    }

    /// A colour attachment's operations: cleared to `background`, stored unless a
    /// multisampled target is resolved (the resolved target is what is read back).
    fn colour_ops(&self, background: [f32; 3]) -> wgpu::Operations<wgpu::Color> {
        let bg = background;
        wgpu::Operations {
            load: wgpu::LoadOp::Clear(wgpu::Color {
                r: f64::from(bg[0]),
                g: f64::from(bg[1]),
                b: f64::from(bg[2]),
                a: 1.0,
            }),
            store: if self.msaa_view.is_some() {
                wgpu::StoreOp::Discard
            } else {
                wgpu::StoreOp::Store
            },
        }
    }

    /// A render pass into `targets` with the depth target cleared (`clear_depth`) or
    /// loaded.
    fn begin_pass<'e>(
        &'e self,
        encoder: &'e mut wgpu::CommandEncoder,
        targets: &[Option<wgpu::RenderPassColorAttachment<'e>>],
        clear_depth: bool,
    ) -> wgpu::RenderPass<'e> {
        encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("frame"),
            color_attachments: targets,
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.depth_view,
                depth_ops: Some(wgpu::Operations {
                    load: if clear_depth {
                        wgpu::LoadOp::Clear(1.0)
                    } else {
                        wgpu::LoadOp::Load
                    },
                    // Stored, not discarded: wgpu clears a discarded target whole before
                    // the next pass that loads it (its zero-initialization of contents it
                    // no longer tracks), which would undo a scissored pass's savings.
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        })
    }

    /// Draws the uploaded instances of `draw` inside `region` (a scissor rectangle;
    /// `None`: the whole frame; a region of no pixels: nothing), instance k with
    /// `pipeline(k, textured)`.
    fn draw_instances<'p>(
        &'p self,
        pass: &mut wgpu::RenderPass<'_>,
        camera: &Camera,
        draw: &DrawList,
        region: Option<PixelRect>,
        pipeline: impl Fn(usize, bool) -> &'p wgpu::RenderPipeline,
    ) {
        pass.set_bind_group(0, &self.bind_group, &[]);
        if !self.set_scissor(pass, region) {
            return;
        }
        // The pixels drawn: the region, or the whole target.
        let drawn = PixelRect::within(region, self.width, self.height);
        let mut bound: Option<*const wgpu::RenderPipeline> = None;
        for (k, inst) in draw.instances.iter().enumerate() {
            let p = pipeline(k, inst.pattern.kind != PatternKind::None);
            if bound != Some(std::ptr::from_ref(p)) {
                pass.set_pipeline(p);
                bound = Some(std::ptr::from_ref(p));
            }
            let mesh = &self.meshes[inst.mesh_id.0];
            // An instance wholly outside the drawn pixels draws nothing there: left out.
            if misses(&mesh.corners, &inst.model, camera, drawn) {
                continue;
            }
            let k = k as u64;
            pass.set_vertex_buffer(0, mesh.vertices.slice(..));
            // One instance per draw, bound by offset: no reliance on base-instance
            // support (absent from some GL drivers).
            pass.set_vertex_buffer(
                1,
                self.instances
                    .slice(k * INSTANCE_SIZE..(k + 1) * INSTANCE_SIZE),
            );
            pass.set_index_buffer(mesh.indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..mesh.count, 0, 0..1);
        }
    }

    /// Sets `region` (clipped to the target; `None`: the whole target) as `pass`'s
    /// scissor rectangle; false when it holds no pixels (nothing is to be drawn).
    fn set_scissor(&self, pass: &mut wgpu::RenderPass<'_>, region: Option<PixelRect>) -> bool {
        let r = PixelRect::within(region, self.width, self.height);
        let (w, h) = (r.x1 - r.x0, r.y1 - r.y0);
        if w > 0 && h > 0 && region.is_some() {
            pass.set_scissor_rect(r.x0, r.y0, w, h);
        }
        w > 0 && h > 0
    }

    /// Checks `draw` for `camera` and uploads its instances and globals.
    fn upload(&mut self, camera: &Camera, draw: &DrawList) -> Result<(), RenderError> {
        if (camera.width_px, camera.height_px) != (self.width, self.height) {
            return Err(RenderError::SizeMismatch {
                camera_w: camera.width_px,
                camera_h: camera.height_px,
                target_w: self.width,
                target_h: self.height,
            });
        }
        camera.validate("camera")?;
        let mut raw = Vec::with_capacity(draw.instances.len());
        for inst in &draw.instances {
            if inst.mesh_id.0 >= self.meshes.len() {
                return Err(RenderError::UnknownMesh(inst.mesh_id.0));
            }
            if !inst
                .model
                .iter()
                .flatten()
                .chain(&inst.colour)
                .chain(&inst.pattern.colour2)
                .all(|v| v.is_finite())
            {
                return Err(RenderError::NonFinite("instance transform or colour"));
            }
            let p = inst.pattern;
            if p.kind != PatternKind::None && !(p.scale_mm.is_finite() && p.scale_mm > 0.0) {
                return Err(RenderError::NonFinite("pattern scale (must be > 0)"));
            }
            let c = inst.colour;
            let c2 = p.colour2;
            raw.push(InstanceRaw {
                model: inst.model,
                colour: [c[0], c[1], c[2], 1.0],
                colour2: [c2[0], c2[1], c2[2], p.code()],
                pattern: [
                    if p.kind == PatternKind::None {
                        0.0
                    } else {
                        1.0 / p.scale_mm
                    },
                    0.0,
                    0.0,
                    0.0,
                ],
            });
        }
        let l = draw
            .light
            .to_light_cam
            .try_normalize()
            .ok_or(RenderError::NonFinite(
                "light direction (zero or non-finite)",
            ))?;
        let globals = Globals {
            proj: projection(camera, NEAR_MM, FAR_MM)
                .as_mat4()
                .to_cols_array_2d(),
            to_light: [l.x as f32, l.y as f32, l.z as f32, 0.0],
            shading: [
                draw.light.ambient as f32,
                draw.light.diffuse as f32,
                0.0,
                0.0,
            ],
            light_colour: {
                let c = draw.light.colour;
                if !c.iter().all(|v| v.is_finite() && *v >= 0.0) {
                    return Err(RenderError::NonFinite("light colour (must be ≥ 0)"));
                }
                [c[0], c[1], c[2], 1.0]
            },
            background: {
                let b = draw.background;
                [b[0], b[1], b[2], 1.0]
            },
        };
        self.queue
            .write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
        if raw.len() as u64 > self.instance_capacity {
            self.instance_capacity = (raw.len() as u64).next_power_of_two();
            self.instances = Self::instance_buffer(&self.device, self.instance_capacity);
        }
        if !raw.is_empty() {
            self.queue
                .write_buffer(&self.instances, 0, bytemuck::cast_slice(&raw));
        }
        Ok(())
    }
}
