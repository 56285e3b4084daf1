//! Headless wgpu renderer. Pipelines, targets and staging buffers are built once per
//! image size; meshes are uploaded once; each frame only writes uniforms.
//!
//! Per frame:
//! 1. main pass (1 sample, at pixel centres): instance id (R16Uint), NOCS (Rgba16Float),
//!    depth −Z (f32 bits in R32Uint) and shaded colour, never blended;
//! 2. coverage pass (MSAA): the objects' silhouette coverage, resolved to the anti-aliasing
//!    weight of the colour (software rasterizers shade every MSAA sample, so shading stays
//!    in the one-sample pass); the CPU composites colour × coverage over the frame;
//! 3. solo passes: the coverage of objects that others may occlude, counted by a compute
//!    shader (the denominator of visibility);
//! 4. one copy of all targets into one staging buffer, one map.

pub mod gpu;

use crate::assets::{MeshAsset, Texture};
use crate::conventions::Intrinsics;
use anyhow::{bail, Context, Result};
use bytemuck::{Pod, Zeroable};
use glam::{DMat4, Mat4, Vec3, Vec4};
pub use gpu::{AdapterReport, BackendChoice, GpuContext};
use std::borrow::Cow;

/// Most objects in one frame (layers of the solo-coverage array).
pub const MAX_INSTANCES: usize = 32;
const UNIFORM_STRIDE: u64 = 256;
const NEAR: f64 = 0.02;
const FAR: f64 = 100.0;

const ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R16Uint;
const NOCS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
const DEPTH_OUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const COVERAGE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
const ZBUFFER_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const SOLO_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Uint;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct CameraUniform {
    view: [[f32; 4]; 4],
    proj: [[f32; 4]; 4],
    light_dir: [f32; 4],
    light_color: [f32; 4],
    ambient: [f32; 4],
    camera_pos: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct InstanceUniform {
    model: [[f32; 4]; 4],
    normal_matrix: [[f32; 4]; 4],
    nocs: [f32; 4],
    id: [u32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct MaterialUniform {
    base_color: [f32; 4],
    pbr: [f32; 4],
    has: [u32; 4],
}

/// Lighting for one frame, already in linear RGB.
#[derive(Clone, Copy, Debug)]
pub struct Lighting {
    /// World direction the directional light travels in.
    pub direction: Vec3,
    pub directional: Vec3,
    pub ambient: Vec3,
}

/// One object to draw.
#[derive(Clone, Debug)]
pub struct DrawInstance {
    pub mesh: MeshHandle,
    pub variant: Option<usize>,
    /// world_from_object, the canonical mesh frame with the instance's uniform scale.
    pub world_from_object: DMat4,
    /// Mask value, 1..=65535.
    pub id: u16,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeshHandle(usize);

/// A submitted frame, to hand to [`Renderer::collect`].
pub struct Ticket {
    slot: usize,
    submission: wgpu::SubmissionIndex,
    mapped: std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    needs_solo: Vec<bool>,
    mesh_bounds: Vec<Option<[f64; 4]>>,
    submit_ms: f64,
}

pub struct FrameRequest<'a> {
    pub intrinsics: Intrinsics,
    pub world_from_camera: DMat4,
    pub lighting: Lighting,
    pub instances: &'a [DrawInstance],
}

/// Everything one frame produces, row-major, top row first.
pub struct RenderOutput {
    pub width: u32,
    pub height: u32,
    /// Shaded colour at each pixel centre an object covers (sRGB RGBA, alpha 255 there, 0 elsewhere).
    pub color: Vec<u8>,
    /// Share of the pixel the objects cover (MSAA samples), 0–255.
    pub coverage: Vec<u8>,
    pub ids: Vec<u16>,
    /// NOCS as half floats, RGBA (A = 1 where covered).
    pub nocs: Vec<half::f16>,
    /// −Z in metres, 0 where nothing was rendered.
    pub depth: Vec<f32>,
    /// Pixels each instance covers in the image when drawn alone (in `instances` order);
    /// `None` where no other object can hide it, so that it equals its visible mask pixels.
    pub solo_pixels: Vec<Option<u32>>,
    /// Bounds [u0, v0, u1, v1] of each instance's projected mesh, not clipped to the image;
    /// `None` where some of the mesh lies behind the near plane.
    pub mesh_bounds: Vec<Option<[f64; 4]>>,
    /// Time the caller spent on this frame's GPU work: recording and submitting it, then
    /// waiting for it (the render stage; the GPU may work on it while the caller does other things).
    pub gpu_ms: f64,
    /// Time to copy the mapped targets out (readback stage).
    pub readback_ms: f64,
}

struct DrawRange {
    first: u32,
    count: u32,
    material: usize,
    variant_materials: Vec<Option<usize>>,
    double_sided: bool,
}

struct GpuMaterial {
    bind_group: wgpu::BindGroup,
}

struct GpuMesh {
    vertex_buffer: wgpu::Buffer,
    index_buffer: wgpu::Buffer,
    ranges: Vec<DrawRange>,
    materials: Vec<GpuMaterial>,
    inv_diagonal: f32,
    /// Vertex positions (canonical frame), for tight screen rectangles.
    positions: Vec<Vec3>,
}

/// Two staging buffers, so one frame can render while the previous one is read back.
struct Readback {
    buffers: [wgpu::Buffer; 2],
    next: usize,
    outstanding: [bool; 2],
    /// (offset, padded bytes per row, bytes per pixel) for colour, id, nocs, depth, coverage.
    layout: [(u64, u32, u32); 5],
    counts_offset: u64,
}

pub struct Renderer {
    ctx: GpuContext,
    width: u32,
    height: u32,
    msaa: u32,
    camera_buffer: wgpu::Buffer,
    camera_bind_group: wgpu::BindGroup,
    instance_buffer: wgpu::Buffer,
    instance_bind_group: wgpu::BindGroup,
    material_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    default_textures: [wgpu::TextureView; 2],
    main_pipeline: [wgpu::RenderPipeline; 2],
    coverage_pipeline: [wgpu::RenderPipeline; 2],
    solo_pipeline: [wgpu::RenderPipeline; 2],
    count_pipeline: wgpu::ComputePipeline,
    count_bind_group: wgpu::BindGroup,
    counts_buffer: wgpu::Buffer,
    targets: Targets,
    readback: Readback,
    meshes: Vec<GpuMesh>,
}

struct Targets {
    id: wgpu::Texture,
    nocs: wgpu::Texture,
    depth_out: wgpu::Texture,
    main_zbuffer: wgpu::TextureView,
    color: wgpu::Texture,
    coverage_msaa: Option<wgpu::TextureView>,
    coverage: wgpu::Texture,
    solo_array: wgpu::Texture,
    solo_layers: Vec<wgpu::TextureView>,
}

fn align(n: u32, a: u32) -> u32 {
    n.div_ceil(a) * a
}

impl Renderer {
    /// Builds pipelines and targets for `width × height` frames with `msaa` colour samples (1 or 4).
    pub fn new(ctx: GpuContext, width: u32, height: u32, msaa: u32) -> Result<Renderer> {
        if width == 0 || height == 0 {
            bail!("cannot render a {width}×{height} image");
        }
        if !matches!(msaa, 1 | 4) {
            bail!("render.msaa must be 1 or 4, got {msaa}");
        }
        let max = ctx.device.limits().max_texture_dimension_2d;
        if width > max || height > max {
            bail!("{width}×{height} exceeds the adapter's texture limit {max}");
        }
        let device = &ctx.device;
        // An adapter that lacks a format or feature the pipelines need fails here, with its name,
        // rather than panicking later.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mesh_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("mesh.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(include_str!("../../shaders/mesh.wgsl"))),
        });
        let count_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("count.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(include_str!("../../shaders/count.wgsl"))),
        });
        let uniform_entry = |binding: u32, visibility: wgpu::ShaderStages, dynamic: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: dynamic,
                min_binding_size: None,
            },
            count: None,
        };
        let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[uniform_entry(0, vf, false)],
        });
        let instance_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("instance"),
            entries: &[uniform_entry(0, vf, true)],
        });
        let tex_entry = |binding: u32| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable: true },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material"),
            entries: &[
                uniform_entry(0, wgpu::ShaderStages::FRAGMENT, false),
                tex_entry(1),
                tex_entry(2),
                tex_entry(3),
                tex_entry(4),
                wgpu::BindGroupLayoutEntry {
                    binding: 5,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let camera_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("camera"),
            size: std::mem::size_of::<CameraUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let instance_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("instances"),
            size: UNIFORM_STRIDE * MAX_INSTANCES as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let camera_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("camera"),
            layout: &camera_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: camera_buffer.as_entire_binding() }],
        });
        let instance_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("instance"),
            layout: &instance_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &instance_buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(std::mem::size_of::<InstanceUniform>() as u64),
                }),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mesh"),
            bind_group_layouts: &[Some(&camera_layout), Some(&instance_layout), Some(&material_layout)],
            immediate_size: 0,
        });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<crate::assets::Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2],
        };
        // [culled, double-sided]: closed meshes skip back faces, which halves the work.
        let primitives = [
            wgpu::PrimitiveState { cull_mode: Some(wgpu::Face::Back), front_face: wgpu::FrontFace::Ccw, ..Default::default() },
            wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
        ];
        let depth_state = |write: bool| wgpu::DepthStencilState {
            format: ZBUFFER_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        };
        let make_one = |label: &str,
                        vertex_entry: &str,
                        entry: &str,
                        targets: &[Option<wgpu::ColorTargetState>],
                        depth: Option<wgpu::DepthStencilState>,
                        samples: u32,
                        primitive: wgpu::PrimitiveState| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &mesh_shader,
                    entry_point: Some(vertex_entry),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex_layout.clone())],
                },
                primitive,
                depth_stencil: depth,
                multisample: wgpu::MultisampleState { count: samples, ..Default::default() },
                fragment: Some(wgpu::FragmentState {
                    module: &mesh_shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let make_pipeline = |label: &str,
                             entry: &str,
                             targets: &[Option<wgpu::ColorTargetState>],
                             depth: Option<wgpu::DepthStencilState>,
                             samples: u32| {
            // Coverage-only passes run a position-only vertex stage.
            let vertex_entry = if entry == "fs_main" { "vs_main" } else { "vs_position" };
            primitives.map(|p| make_one(label, vertex_entry, entry, targets, depth.clone(), samples, p))
        };
        let target = |format| Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL });
        let main_pipeline = make_pipeline(
            "main",
            "fs_main",
            &[target(ID_FORMAT), target(NOCS_FORMAT), target(DEPTH_OUT_FORMAT), target(COLOR_FORMAT)],
            Some(depth_state(true)),
            1,
        );
        // Coverage of the union of all objects: no depth test needed.
        let coverage_pipeline = make_pipeline("coverage", "fs_coverage", &[target(COVERAGE_FORMAT)], None, msaa);
        let solo_pipeline = make_pipeline("solo", "fs_solo", &[target(SOLO_FORMAT)], None, 1);

        let count_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("count"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Uint,
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: false },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let count_pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("count"),
            layout: Some(&device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("count"),
                bind_group_layouts: &[Some(&count_layout)],
                immediate_size: 0,
            })),
            module: &count_shader,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });

        let targets = Targets::new(device, width, height, msaa);
        let counts_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("solo counts"),
            size: 4 * MAX_INSTANCES as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let solo_array_view = targets_solo_array_view(&targets);
        let count_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("count"),
            layout: &count_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&solo_array_view) },
                wgpu::BindGroupEntry { binding: 1, resource: counts_buffer.as_entire_binding() },
            ],
        });

        let mut offset = 0u64;
        let mut layout_entry = |bpp: u32| {
            let row = align(width * bpp, wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
            let entry = (offset, row, bpp);
            offset += row as u64 * height as u64;
            entry
        };
        let rb_layout = [layout_entry(4), layout_entry(2), layout_entry(8), layout_entry(4), layout_entry(1)];
        let counts_offset = offset;
        let staging = || {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: counts_offset + 4 * MAX_INSTANCES as u64,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let readback = Readback {
            buffers: [staging(), staging()],
            next: 0,
            outstanding: [false; 2],
            layout: rb_layout,
            counts_offset,
        };
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("material"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let white = upload_texture(&ctx, &Texture { name: "white".into(), width: 1, height: 1, rgba: vec![255; 4], srgb: false });
        let flat_normal =
            upload_texture(&ctx, &Texture { name: "flat normal".into(), width: 1, height: 1, rgba: vec![128, 128, 255, 255], srgb: false });
        if let Some(e) = pollster::block_on(scope.pop()) {
            bail!("GPU adapter {} ({}) cannot build arsynth's pipelines: {e}", ctx.adapter.name, ctx.adapter.backend);
        }
        Ok(Renderer {
            width,
            height,
            msaa,
            camera_buffer,
            camera_bind_group,
            instance_buffer,
            instance_bind_group,
            material_layout,
            sampler,
            default_textures: [white, flat_normal],
            main_pipeline,
            coverage_pipeline,
            solo_pipeline,
            count_pipeline,
            count_bind_group,
            counts_buffer,
            targets,
            readback,
            meshes: Vec::new(),
            ctx,
        })
    }

    /// Uploads a mesh once: vertices, indices, textures (with mipmaps), material bind groups.
    pub fn add_mesh(&mut self, mesh: &MeshAsset) -> MeshHandle {
        let device = &self.ctx.device;
        let mut vertices = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        let mut ranges = Vec::new();
        for p in &mesh.primitives {
            let base = vertices.len() as u32;
            let first = indices.len() as u32;
            vertices.extend_from_slice(&p.vertices);
            indices.extend(p.indices.iter().map(|i| i + base));
            ranges.push(DrawRange {
                first,
                count: p.indices.len() as u32,
                material: p.material,
                variant_materials: p.variant_materials.clone(),
                double_sided: p.double_sided,
            });
        }
        use wgpu::util::DeviceExt;
        let vertex_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(&mesh.id),
            contents: bytemuck::cast_slice(&vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let index_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(&mesh.id),
            contents: bytemuck::cast_slice(&indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        let textures: Vec<wgpu::TextureView> = mesh.textures.iter().map(|t| upload_texture(&self.ctx, t)).collect();
        let materials = mesh
            .materials
            .iter()
            .map(|m| {
                let params = MaterialUniform {
                    base_color: m.base_color_factor,
                    pbr: [m.metallic_factor, m.roughness_factor, m.normal_scale, m.occlusion_strength],
                    has: [
                        u32::from(m.metallic_roughness_texture.is_some()),
                        u32::from(m.normal_texture.is_some()),
                        u32::from(m.occlusion_texture.is_some()),
                        0,
                    ],
                };
                let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(&m.name),
                    contents: bytemuck::bytes_of(&params),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let white = &self.default_textures[0];
                let pick = |t: Option<usize>, fallback: &'_ wgpu::TextureView| -> wgpu::TextureView {
                    t.map(|i| textures[i].clone()).unwrap_or_else(|| fallback.clone())
                };
                let views = [
                    pick(m.base_color_texture, white),
                    pick(m.metallic_roughness_texture, white),
                    pick(m.normal_texture, &self.default_textures[1]),
                    pick(m.occlusion_texture, white),
                ];
                let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some(&m.name),
                    layout: &self.material_layout,
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() },
                        wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&views[0]) },
                        wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&views[1]) },
                        wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&views[2]) },
                        wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::TextureView(&views[3]) },
                        wgpu::BindGroupEntry { binding: 5, resource: wgpu::BindingResource::Sampler(&self.sampler) },
                    ],
                });
                GpuMaterial { bind_group }
            })
            .collect();
        self.meshes.push(GpuMesh {
            vertex_buffer,
            index_buffer,
            ranges,
            materials,
            inv_diagonal: (1.0 / mesh.box_size.length()) as f32,
            positions: mesh.positions().collect(),
        });
        MeshHandle(self.meshes.len() - 1)
    }

    /// Renders one frame and reads every target back.
    pub fn render(&mut self, req: &FrameRequest) -> Result<RenderOutput> {
        let ticket = self.submit(req)?;
        self.collect(ticket)
    }

    /// Encodes and submits one frame; its targets are copied to a staging buffer that
    /// [`Renderer::collect`] reads. At most two frames may be outstanding, collected in order.
    pub fn submit(&mut self, req: &FrameRequest) -> Result<Ticket> {
        let started = std::time::Instant::now();
        let n = req.instances.len();
        if n > MAX_INSTANCES {
            bail!("{n} objects in one frame; at most {MAX_INSTANCES}");
        }
        let device = &self.ctx.device;
        let queue = &self.ctx.queue;
        let camera_from_world = req.world_from_camera.inverse();
        let eye = req.world_from_camera.transform_point3(glam::DVec3::ZERO).as_vec3();
        let cam = CameraUniform {
            view: camera_from_world.as_mat4().to_cols_array_2d(),
            proj: req.intrinsics.clip_from_camera(self.width, self.height, NEAR, FAR).as_mat4().to_cols_array_2d(),
            light_dir: req.lighting.direction.normalize_or(Vec3::NEG_Y).extend(0.0).to_array(),
            light_color: req.lighting.directional.extend(0.0).to_array(),
            ambient: req.lighting.ambient.extend(0.0).to_array(),
            camera_pos: eye.extend(1.0).to_array(),
        };
        queue.write_buffer(&self.camera_buffer, 0, bytemuck::bytes_of(&cam));
        let mut instance_bytes = vec![0u8; UNIFORM_STRIDE as usize * n.max(1)];
        for (i, inst) in req.instances.iter().enumerate() {
            if inst.mesh.0 >= self.meshes.len() {
                bail!("mesh handle {} was never uploaded", inst.mesh.0);
            }
            let model: Mat4 = inst.world_from_object.as_mat4();
            let u = InstanceUniform {
                model: model.to_cols_array_2d(),
                normal_matrix: model.inverse().transpose().to_cols_array_2d(),
                nocs: Vec4::new(self.meshes[inst.mesh.0].inv_diagonal, 0.0, 0.0, 0.0).to_array(),
                id: [inst.id as u32, 0, 0, 0],
            };
            let at = i * UNIFORM_STRIDE as usize;
            instance_bytes[at..at + std::mem::size_of::<InstanceUniform>()].copy_from_slice(bytemuck::bytes_of(&u));
        }
        queue.write_buffer(&self.instance_buffer, 0, &instance_bytes);

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        let t = &self.targets;
        let views = [
            t.id.create_view(&Default::default()),
            t.nocs.create_view(&Default::default()),
            t.depth_out.create_view(&Default::default()),
            t.color.create_view(&Default::default()),
        ];
        fn clear(view: &wgpu::TextureView) -> Option<wgpu::RenderPassColorAttachment<'_>> {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Store },
            })
        }
        let zbuffer = |view| {
            Some(wgpu::RenderPassDepthStencilAttachment {
                view,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            })
        };
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("main"),
                color_attachments: &[clear(&views[0]), clear(&views[1]), clear(&views[2]), clear(&views[3])],
                depth_stencil_attachment: zbuffer(&t.main_zbuffer),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            self.draw_instances(&mut pass, &self.main_pipeline, req.instances, None);
        }
        // Without MSAA the coverage is the main pass's own (the colour's alpha): no second pass.
        if let Some(msaa) = &t.coverage_msaa {
            let coverage_view = t.coverage.create_view(&Default::default());
            let attachment = wgpu::RenderPassColorAttachment {
                view: msaa,
                depth_slice: None,
                resolve_target: Some(&coverage_view),
                ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store: wgpu::StoreOp::Discard },
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("coverage"),
                color_attachments: &[Some(attachment)],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            self.draw_instances(&mut pass, &self.coverage_pipeline, req.instances, None);
        }
        // An object no other object's screen rectangle reaches cannot be occluded: its
        // solo coverage is its visible coverage, counted from the id mask. Only the others
        // get a solo pass (scissored to their rectangle).
        let mesh_bounds: Vec<Option<[f64; 4]>> =
            req.instances.iter().map(|inst| self.mesh_bounds(inst, &camera_from_world, &req.intrinsics)).collect();
        let screen_rects: Vec<[u32; 4]> = mesh_bounds.iter().map(|b| self.screen_rect(*b)).collect();
        let overlaps = |a: [u32; 4], b: [u32; 4]| a[0] < b[0] + b[2] && b[0] < a[0] + a[2] && a[1] < b[1] + b[3] && b[1] < a[1] + a[3];
        let needs_solo: Vec<bool> = (0..n)
            .map(|i| screen_rects[i][2] > 0 && screen_rects[i][3] > 0 && (0..n).any(|j| j != i && overlaps(screen_rects[i], screen_rects[j])))
            .collect();
        for i in (0..n).filter(|&i| needs_solo[i]) {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("solo"),
                color_attachments: &[clear(&t.solo_layers[i])],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let [x, y, w, h] = screen_rects[i];
            pass.set_scissor_rect(x, y, w, h);
            self.draw_instances(&mut pass, &self.solo_pipeline, req.instances, Some(i));
        }
        encoder.clear_buffer(&self.counts_buffer, 0, None);
        if needs_solo.iter().any(|b| *b) {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("count"), timestamp_writes: None });
            pass.set_pipeline(&self.count_pipeline);
            pass.set_bind_group(0, &self.count_bind_group, &[]);
            pass.dispatch_workgroups(self.width.div_ceil(16), self.height.div_ceil(16), n as u32);
        }
        let size = wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 };
        let slot = self.readback.next;
        if self.readback.outstanding[slot] {
            bail!("two frames are already waiting to be collected");
        }
        self.readback.outstanding[slot] = true;
        self.readback.next = 1 - slot;
        let staging = &self.readback.buffers[slot];
        let targets = [&t.color, &t.id, &t.nocs, &t.depth_out, &t.coverage];
        let copied = if t.coverage_msaa.is_some() { 5 } else { 4 };
        for (texture, (offset, row, _)) in targets.into_iter().zip(self.readback.layout).take(copied) {
            encoder.copy_texture_to_buffer(
                texture.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer: staging,
                    layout: wgpu::TexelCopyBufferLayout { offset, bytes_per_row: Some(row), rows_per_image: Some(self.height) },
                },
                size,
            );
        }
        encoder.copy_buffer_to_buffer(&self.counts_buffer, 0, staging, self.readback.counts_offset, 4 * MAX_INSTANCES as u64);
        let submission = queue.submit([encoder.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let submit_ms = started.elapsed().as_secs_f64() * 1e3;
        Ok(Ticket { slot, submission, mapped: rx, needs_solo, mesh_bounds, submit_ms })
    }

    /// Waits for a submitted frame and copies its targets out.
    pub fn collect(&mut self, ticket: Ticket) -> Result<RenderOutput> {
        let Ticket { slot, submission, mapped, needs_solo, mesh_bounds, submit_ms } = ticket;
        let started = std::time::Instant::now();
        let n = needs_solo.len();
        let device = &self.ctx.device;
        // Wait for this frame only: a later one may still be rendering.
        device
            .poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: None })
            .context("waiting for the GPU")?;
        mapped.recv().context("readback callback dropped")?.context("mapping the readback buffer")?;
        let gpu_done = std::time::Instant::now();
        let slice = self.readback.buffers[slot].slice(..);
        let out = {
            let data = slice.get_mapped_range().context("reading the mapped readback buffer")?;
            let (w, h) = (self.width as usize, self.height as usize);
            // Straight from the mapped rows into typed buffers: one copy per target.
            fn rows<T: bytemuck::Pod + bytemuck::Zeroable>(data: &[u8], (offset, row, bpp): (u64, u32, u32), w: usize, h: usize) -> Vec<T> {
                let per_pixel = bpp as usize / std::mem::size_of::<T>();
                let mut out: Vec<T> = vec![T::zeroed(); w * h * per_pixel];
                let dst: &mut [u8] = bytemuck::cast_slice_mut(&mut out);
                let line = w * bpp as usize;
                for y in 0..h {
                    let start = offset as usize + y * row as usize;
                    dst[y * line..(y + 1) * line].copy_from_slice(&data[start..start + line]);
                }
                out
            }
            let layout = self.readback.layout;
            let color: Vec<u8> = rows(&data, layout[0], w, h);
            let ids: Vec<u16> = rows(&data, layout[1], w, h);
            let nocs: Vec<half::f16> = rows(&data, layout[2], w, h);
            // f32 bits from the R32Uint target: the same bytes.
            let depth: Vec<f32> = rows(&data, layout[3], w, h);
            let coverage: Vec<u8> = if self.msaa > 1 {
                rows(&data, layout[4], w, h)
            } else {
                color.chunks_exact(4).map(|c| c[3]).collect()
            };
            let c = self.readback.counts_offset as usize;
            let counted: &[u32] = bytemuck::cast_slice::<u8, u32>(&data[c..c + 4 * n]);
            let solo_pixels: Vec<Option<u32>> = needs_solo.iter().zip(counted).map(|(&solo, &count)| solo.then_some(count)).collect();
            RenderOutput {
                width: self.width,
                height: self.height,
                color,
                coverage,
                ids,
                nocs,
                depth,
                solo_pixels,
                mesh_bounds,
                gpu_ms: submit_ms + (gpu_done - started).as_secs_f64() * 1e3,
                readback_ms: gpu_done.elapsed().as_secs_f64() * 1e3,
            }
        };
        self.readback.buffers[slot].unmap();
        self.readback.outstanding[slot] = false;
        Ok(out)
    }

    fn draw_instances(&self, pass: &mut wgpu::RenderPass, pipelines: &[wgpu::RenderPipeline; 2], instances: &[DrawInstance], only: Option<usize>) {
        pass.set_bind_group(0, &self.camera_bind_group, &[]);
        for (i, inst) in instances.iter().enumerate() {
            if only.is_some_and(|o| o != i) {
                continue;
            }
            let mesh = &self.meshes[inst.mesh.0];
            pass.set_bind_group(1, &self.instance_bind_group, &[(i as u64 * UNIFORM_STRIDE) as u32]);
            pass.set_vertex_buffer(0, mesh.vertex_buffer.slice(..));
            pass.set_index_buffer(mesh.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
            for r in &mesh.ranges {
                let m = inst.variant.and_then(|v| r.variant_materials.get(v).copied().flatten()).unwrap_or(r.material);
                pass.set_pipeline(&pipelines[r.double_sided as usize]);
                pass.set_bind_group(2, &mesh.materials[m].bind_group, &[]);
                pass.draw_indexed(r.first..r.first + r.count, 0, 0..1);
            }
        }
    }

    /// Bounds [u0, v0, u1, v1] of an instance's projected mesh; `None` when part of it lies
    /// behind the near plane (it is clipped there, so it is truncated).
    fn mesh_bounds(&self, inst: &DrawInstance, camera_from_world: &DMat4, k: &Intrinsics) -> Option<[f64; 4]> {
        let m = (*camera_from_world * inst.world_from_object).as_mat4();
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for &v in &self.meshes[inst.mesh.0].positions {
            let p = m.transform_point3(v).as_dvec3();
            if -p.z < NEAR {
                return None;
            }
            let uv = k.project(p).expect("in front");
            b = [b[0].min(uv.x), b[1].min(uv.y), b[2].max(uv.x), b[3].max(uv.y)];
        }
        Some(b)
    }

    /// The pixel rectangle [x, y, w, h] around mesh bounds (a pixel of margin), clipped to the
    /// image; the whole image when the mesh reaches behind the camera.
    fn screen_rect(&self, bounds: Option<[f64; 4]>) -> [u32; 4] {
        let Some([u0, v0, u1, v1]) = bounds else {
            return [0, 0, self.width, self.height];
        };
        let (u0, v0) = (u0 - 1.0, v0 - 1.0);
        let x0 = u0.floor().clamp(0.0, self.width as f64) as u32;
        let y0 = v0.floor().clamp(0.0, self.height as f64) as u32;
        let x1 = (u1.ceil() + 1.0).clamp(0.0, self.width as f64) as u32;
        let y1 = (v1.ceil() + 1.0).clamp(0.0, self.height as f64) as u32;
        [x0, y0, x1.saturating_sub(x0), y1.saturating_sub(y0)]
    }
}

fn targets_solo_array_view(t: &Targets) -> wgpu::TextureView {
    t.solo_array.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    })
}

impl Targets {
    fn new(device: &wgpu::Device, width: u32, height: u32, msaa: u32) -> Targets {
        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let make = |label: &str, format, samples: u32, usage: wgpu::TextureUsages, layers: u32| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { depth_or_array_layers: layers, ..size },
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let rt = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let rt_copy = rt | wgpu::TextureUsages::COPY_SRC;
        let solo_array = make("solo", SOLO_FORMAT, 1, rt | wgpu::TextureUsages::TEXTURE_BINDING, MAX_INSTANCES as u32);
        let solo_layers = (0..MAX_INSTANCES as u32)
            .map(|layer| {
                solo_array.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: layer,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        Targets {
            id: make("id", ID_FORMAT, 1, rt_copy, 1),
            nocs: make("nocs", NOCS_FORMAT, 1, rt_copy, 1),
            depth_out: make("depth", DEPTH_OUT_FORMAT, 1, rt_copy, 1),
            main_zbuffer: make("main z", ZBUFFER_FORMAT, 1, rt, 1).create_view(&Default::default()),
            color: make("color", COLOR_FORMAT, 1, rt_copy, 1),
            coverage_msaa: (msaa > 1).then(|| make("coverage msaa", COVERAGE_FORMAT, msaa, rt, 1).create_view(&Default::default())),
            coverage: make("coverage", COVERAGE_FORMAT, 1, rt_copy, 1),
            solo_layers,
            solo_array,
        }
    }
}

/// Uploads a texture with a full CPU-built mip chain (2×2 box filter, in linear light for sRGB).
fn upload_texture(ctx: &GpuContext, tex: &Texture) -> wgpu::TextureView {
    let levels = 32 - tex.width.max(tex.height).leading_zeros();
    let format = if tex.srgb { wgpu::TextureFormat::Rgba8UnormSrgb } else { wgpu::TextureFormat::Rgba8Unorm };
    let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(&tex.name),
        size: wgpu::Extent3d { width: tex.width, height: tex.height, depth_or_array_layers: 1 },
        mip_level_count: levels,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    let mut level = (tex.width, tex.height, tex.rgba.clone());
    for mip in 0..levels {
        let (w, h, data) = &level;
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo { texture: &texture, mip_level: mip, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            data,
            wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(4 * w), rows_per_image: Some(*h) },
            wgpu::Extent3d { width: *w, height: *h, depth_or_array_layers: 1 },
        );
        if mip + 1 < levels {
            level = downsample(*w, *h, data, tex.srgb);
        }
    }
    texture.create_view(&Default::default())
}

fn downsample(w: u32, h: u32, data: &[u8], srgb: bool) -> (u32, u32, Vec<u8>) {
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    let mut out = vec![0u8; (nw * nh * 4) as usize];
    let at = |x: u32, y: u32, c: usize| data[((y.min(h - 1) * w + x.min(w - 1)) * 4) as usize + c];
    for y in 0..nh {
        for x in 0..nw {
            for c in 0..4 {
                let samples = [at(2 * x, 2 * y, c), at(2 * x + 1, 2 * y, c), at(2 * x, 2 * y + 1, c), at(2 * x + 1, 2 * y + 1, c)];
                let v = if srgb && c < 3 {
                    let lin: f32 = samples.iter().map(|&s| crate::color::srgb_to_linear(s)).sum::<f32>() / 4.0;
                    crate::color::linear_to_srgb(lin)
                } else {
                    ((samples.iter().map(|&s| s as u32).sum::<u32>() + 2) / 4) as u8
                };
                out[((y * nw + x) * 4) as usize + c] = v;
            }
        }
    }
    (nw, nh, out)
}
