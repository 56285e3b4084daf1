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
//!
//! Before them, a shadow pass renders the objects' depth from the directional light
//! (orthographic, fitted to the objects); the main pass and the shadow-catcher pass look it
//! up. The shadow-catcher pass draws the scene's horizontal planes into a one-channel target:
//! how much the objects darken the real plane there (shadow and contact occlusion), 1 where
//! there is no plane.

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
const SHADE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const ENV_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Most contact-shadow footprints the plane pass takes (shaders/plane.wgsl).
const MAX_FOOTPRINTS: usize = 32;
/// How far behind the objects (along the light) the shadow map still sees receivers, metres.
const SHADOW_REACH_M: f32 = 30.0;
/// Depth bias of shadow lookups, metres along the light (with the normal offset, against acne).
const SHADOW_BIAS_M: f32 = 0.004;
/// Grid cells along a mesh's longest side for its shadow-casting proxy (~5 mm for a shoe).
const SHADOW_PROXY_CELLS: u32 = 48;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct CameraUniform {
    view: [[f32; 4]; 4],
    proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    light_dir: [f32; 4],
    light_color: [f32; 4],
    camera_pos: [f32; 4],
    shadow: [f32; 4],
    env: [f32; 4],
    sh: [[f32; 4]; 9],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct FootprintUniform {
    centre_radius: [f32; 4],
    axis_a: [f32; 4],
    axis_b: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct PlaneUniform {
    info: [f32; 4],
    footprints: [FootprintUniform; MAX_FOOTPRINTS],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct InstanceUniform {
    model: [[f32; 4]; 4],
    normal_matrix: [[f32; 4]; 4],
    nocs: [f32; 4],
    id: [u32; 4],
    tint: [f32; 4],
    pbr_scale: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct MaterialUniform {
    base_color: [f32; 4],
    pbr: [f32; 4],
    has: [u32; 4],
}

/// Lighting for one frame, already in linear RGB (see `lighting`).
#[derive(Clone, Copy, Debug)]
pub struct Lighting {
    /// World direction the directional light travels in.
    pub direction: Vec3,
    /// Its irradiance on a surface facing it.
    pub directional: Vec3,
    /// Ambient irradiance SH divided by π (diffuse = albedo × Σ cₖ Yₖ(n)).
    pub irradiance_sh: [Vec3; 9],
    /// Radiance scale of the frame's environment map (0: reflect the SH instead).
    pub environment_scale: f32,
    /// Render the shadow map (objects shadow each other and the planes).
    pub shadows: bool,
    /// 0–1: share of the directional light a shadow removes.
    pub shadow_strength: f32,
    /// Spacing of the shadow filter taps, texels.
    pub shadow_softness: f32,
    /// Environment map rotation about +y, radians.
    pub environment_rotation: f32,
}

/// Random material variation of one object (multipliers; 1 = as authored).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MaterialJitter {
    pub tint: [f32; 3],
    pub roughness: f32,
    pub specular: f32,
}

impl Default for MaterialJitter {
    fn default() -> Self {
        MaterialJitter { tint: [1.0; 3], roughness: 1.0, specular: 1.0 }
    }
}

/// The plane pass's settings for one frame.
#[derive(Clone, Debug)]
pub struct ShadowCatcher<'a> {
    pub planes: &'a [PlaneHandle],
    /// 0–1: ambient taken away right at a footprint (0: no contact shadows).
    pub contact_strength: f32,
    /// Falloff distance as a share of each footprint's shorter side.
    pub contact_radius: f32,
    /// The plane every object stands on (world point and unit normal), for its footprint.
    pub support: Vec<(glam::DVec3, glam::DVec3)>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PlaneHandle(usize);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EnvironmentHandle(usize);

/// One object to draw.
#[derive(Clone, Debug)]
pub struct DrawInstance {
    pub mesh: MeshHandle,
    pub variant: Option<usize>,
    /// world_from_object, the canonical mesh frame with the instance's uniform scale.
    pub world_from_object: DMat4,
    /// Mask value, 1..=65535.
    pub id: u16,
    pub material: MaterialJitter,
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
    shaded: bool,
    submit_ms: f64,
}

pub struct FrameRequest<'a> {
    pub intrinsics: Intrinsics,
    pub world_from_camera: DMat4,
    pub lighting: Lighting,
    pub instances: &'a [DrawInstance],
    pub environment: Option<EnvironmentHandle>,
    /// `None`: no plane pass (the background stays as it is).
    pub shadow_catcher: Option<ShadowCatcher<'a>>,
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
    /// How much darker the background looks there (255 = untouched), from the plane pass;
    /// `None` when it did not run.
    pub shade: Option<Vec<u8>>,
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
    /// Centre of the canonical-frame bounding box, which is also the bounding sphere's.
    bounding_centre: Vec3,
    /// Half size of that box (contact-shadow footprints).
    half_extent: Vec3,
    /// Bounding-sphere radius (fitting the shadow map, the shadow catcher's rectangle).
    bounding_radius: f32,
    /// The coarse copy the shadow pass draws (vertex buffer, index buffer, index count).
    shadow_proxy: (wgpu::Buffer, wgpu::Buffer, u32),
}

struct GpuPlane {
    vertex_buffer: wgpu::Buffer,
    index_buffer: wgpu::Buffer,
    count: u32,
}

/// Two staging buffers, so one frame can render while the previous one is read back.
struct Readback {
    buffers: [wgpu::Buffer; 2],
    next: usize,
    outstanding: [bool; 2],
    /// (offset, padded bytes per row, bytes per pixel) for colour, id, nocs, depth, coverage, shade.
    layout: [(u64, u32, u32); 6],
    counts_offset: u64,
}

pub struct Renderer {
    ctx: GpuContext,
    width: u32,
    height: u32,
    msaa: u32,
    camera_buffer: wgpu::Buffer,
    /// One per environment map (0: none, a black 1×1 map).
    camera_bind_groups: Vec<wgpu::BindGroup>,
    camera_layout: wgpu::BindGroupLayout,
    shadow_view: wgpu::TextureView,
    shadow_sampler: wgpu::Sampler,
    env_sampler: wgpu::Sampler,
    env_levels: Vec<u32>,
    shadow_camera_bind_group: wgpu::BindGroup,
    shadow_pipeline: wgpu::RenderPipeline,
    shadow_map_size: u32,
    plane_pipeline: wgpu::RenderPipeline,
    plane_buffer: wgpu::Buffer,
    plane_bind_group: wgpu::BindGroup,
    planes: Vec<GpuPlane>,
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
    shade: wgpu::Texture,
    solo_array: wgpu::Texture,
    solo_layers: Vec<wgpu::TextureView>,
}

fn align(n: u32, a: u32) -> u32 {
    n.div_ceil(a) * a
}

impl Renderer {
    /// Builds pipelines and targets for `width × height` frames with `msaa` colour samples (1 or 4)
    /// and a `shadow_map_size`² shadow map.
    pub fn new(ctx: GpuContext, width: u32, height: u32, msaa: u32, shadow_map_size: u32) -> Result<Renderer> {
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
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(concat!(include_str!("../../shaders/lighting.wgsl"), include_str!("../../shaders/mesh.wgsl")))),
        });
        let plane_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("plane.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(concat!(include_str!("../../shaders/lighting.wgsl"), include_str!("../../shaders/plane.wgsl")))),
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
        let fragment = wgpu::ShaderStages::FRAGMENT;
        let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[
                uniform_entry(0, vf, false),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: fragment,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: fragment,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 3,
                    visibility: fragment,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 4,
                    visibility: fragment,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        // The shadow pass renders into the shadow map, so its group 0 holds the uniform only.
        let shadow_camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow camera"),
            entries: &[uniform_entry(0, wgpu::ShaderStages::VERTEX, false)],
        });
        let plane_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("plane"),
            entries: &[uniform_entry(0, fragment, false)],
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
        let shadow_camera_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow camera"),
            layout: &shadow_camera_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: camera_buffer.as_entire_binding() }],
        });
        let plane_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("plane"),
            size: std::mem::size_of::<PlaneUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let plane_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("plane"),
            layout: &plane_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: plane_buffer.as_entire_binding() }],
        });
        let shadow_view = device
            .create_texture(&wgpu::TextureDescriptor {
                label: Some("shadow map"),
                size: wgpu::Extent3d { width: shadow_map_size, height: shadow_map_size, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: SHADOW_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            })
            .create_view(&Default::default());
        let shadow_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let env_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("environment"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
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
        let shadow_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow"),
            layout: Some(&device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("shadow"),
                bind_group_layouts: &[Some(&shadow_camera_layout), Some(&instance_layout)],
                immediate_size: 0,
            })),
            vertex: wgpu::VertexState {
                module: &mesh_shader,
                entry_point: Some("vs_shadow"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout.clone())],
            },
            // Both faces cast: scans are often open.
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: SHADOW_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: wgpu::DepthBiasState { constant: 2, slope_scale: 2.0, clamp: 0.0 },
            }),
            multisample: Default::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        let plane_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow catcher"),
            layout: Some(&device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("shadow catcher"),
                bind_group_layouts: &[Some(&camera_layout), Some(&plane_layout)],
                immediate_size: 0,
            })),
            vertex: wgpu::VertexState {
                module: &plane_shader,
                entry_point: Some("vs_plane"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout.clone())],
            },
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &plane_shader,
                entry_point: Some("fs_plane"),
                compilation_options: Default::default(),
                targets: &[target(SHADE_FORMAT)],
            }),
            multiview_mask: None,
            cache: None,
        });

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
        let rb_layout = [layout_entry(4), layout_entry(2), layout_entry(8), layout_entry(4), layout_entry(1), layout_entry(1)];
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
        let mut renderer = Renderer {
            width,
            height,
            msaa,
            camera_buffer,
            camera_bind_groups: Vec::new(),
            camera_layout,
            shadow_view,
            shadow_sampler,
            env_sampler,
            env_levels: Vec::new(),
            shadow_camera_bind_group,
            shadow_pipeline,
            shadow_map_size,
            plane_pipeline,
            plane_buffer,
            plane_bind_group,
            planes: Vec::new(),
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
        };
        // Environment 0: none (black), so every frame binds the same layout.
        let black = half::f16::from_f32(0.0);
        renderer.upload_environment(&[(1, 1, vec![black, black, black, half::f16::ONE])]);
        Ok(renderer)
    }

    /// Uploads an environment map (RGBA half mip chain, level 0 first) for
    /// [`FrameRequest::environment`].
    pub fn add_environment(&mut self, env: &crate::lighting::environment::Environment) -> EnvironmentHandle {
        self.upload_environment(&env.mip_chain(1.0))
    }

    fn upload_environment(&mut self, levels: &[(u32, u32, Vec<half::f16>)]) -> EnvironmentHandle {
        let (w, h, _) = levels[0];
        let texture = self.ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("environment"),
            size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            mip_level_count: levels.len() as u32,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: ENV_FORMAT,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        for (mip, (lw, lh, data)) in levels.iter().enumerate() {
            self.ctx.queue.write_texture(
                wgpu::TexelCopyTextureInfo { texture: &texture, mip_level: mip as u32, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
                bytemuck::cast_slice(data),
                wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(8 * lw), rows_per_image: Some(*lh) },
                wgpu::Extent3d { width: *lw, height: *lh, depth_or_array_layers: 1 },
            );
        }
        let view = texture.create_view(&Default::default());
        let bind_group = self.ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("camera"),
            layout: &self.camera_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: self.camera_buffer.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&self.shadow_view) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&self.shadow_sampler) },
                wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::TextureView(&view) },
                wgpu::BindGroupEntry { binding: 4, resource: wgpu::BindingResource::Sampler(&self.env_sampler) },
            ],
        });
        self.camera_bind_groups.push(bind_group);
        self.env_levels.push(levels.len() as u32);
        EnvironmentHandle(self.camera_bind_groups.len() - 1)
    }

    /// Uploads a plane for the shadow-catcher pass: a triangulated polygon in world
    /// coordinates with its unit normal.
    pub fn add_plane(&mut self, positions: &[glam::DVec3], normal: glam::DVec3, triangles: &[[u32; 3]]) -> PlaneHandle {
        use wgpu::util::DeviceExt;
        let n = normal.as_vec3().to_array();
        let vertices: Vec<crate::assets::Vertex> =
            positions.iter().map(|p| crate::assets::Vertex { position: p.as_vec3().to_array(), normal: n, uv: [0.0; 2] }).collect();
        let indices: Vec<u32> = triangles.iter().flatten().copied().collect();
        let device = &self.ctx.device;
        let vertex_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("plane"),
            contents: bytemuck::cast_slice(&vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let index_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("plane"),
            contents: bytemuck::cast_slice(&indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        self.planes.push(GpuPlane { vertex_buffer, index_buffer, count: indices.len() as u32 });
        PlaneHandle(self.planes.len() - 1)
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
        let (proxy_positions, proxy_indices) = mesh.shadow_proxy(SHADOW_PROXY_CELLS);
        let proxy_vertices: Vec<crate::assets::Vertex> =
            proxy_positions.iter().map(|p| crate::assets::Vertex { position: p.to_array(), normal: [0.0, 1.0, 0.0], uv: [0.0; 2] }).collect();
        let shadow_proxy = (
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("shadow proxy"),
                contents: bytemuck::cast_slice(&proxy_vertices),
                usage: wgpu::BufferUsages::VERTEX,
            }),
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("shadow proxy"),
                contents: bytemuck::cast_slice(&proxy_indices),
                usage: wgpu::BufferUsages::INDEX,
            }),
            proxy_indices.len() as u32,
        );
        let positions: Vec<Vec3> = mesh.positions().collect();
        let (lo, hi) = positions.iter().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        let bounding_centre = (lo + hi) * 0.5;
        let bounding_radius = positions.iter().map(|p| p.distance(bounding_centre)).fold(0.0f32, f32::max);
        self.meshes.push(GpuMesh {
            vertex_buffer,
            index_buffer,
            ranges,
            materials,
            inv_diagonal: (1.0 / mesh.box_size.length()) as f32,
            positions,
            bounding_centre,
            half_extent: (hi - lo) * 0.5,
            bounding_radius,
            shadow_proxy,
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
        let env = req.environment.map_or(0, |e| e.0);
        if env >= self.camera_bind_groups.len() {
            bail!("environment handle {env} was never uploaded");
        }
        let light_dir = req.lighting.direction.normalize_or(Vec3::NEG_Y);
        let shadow_fit = if req.lighting.shadows { self.fit_shadow_map(req.instances, light_dir) } else { None };
        let (light_view_proj, texel_m, bias) = shadow_fit.unwrap_or((Mat4::IDENTITY, 0.0, 0.0));
        let cam = CameraUniform {
            view: camera_from_world.as_mat4().to_cols_array_2d(),
            proj: req.intrinsics.clip_from_camera(self.width, self.height, NEAR, FAR).as_mat4().to_cols_array_2d(),
            light_view_proj: light_view_proj.to_cols_array_2d(),
            light_dir: light_dir.extend(0.0).to_array(),
            light_color: req.lighting.directional.extend(0.0).to_array(),
            camera_pos: eye.extend(1.0).to_array(),
            shadow: [
                // > 0 turns shadows on.
                bias,
                texel_m,
                1.0 / self.shadow_map_size as f32,
                req.lighting.shadow_softness,
            ],
            env: [
                if env == 0 { 0.0 } else { req.lighting.environment_scale },
                self.env_levels[env] as f32,
                req.lighting.environment_rotation,
                req.lighting.shadow_strength,
            ],
            sh: req.lighting.irradiance_sh.map(|c| c.extend(0.0).to_array()),
        };
        queue.write_buffer(&self.camera_buffer, 0, bytemuck::bytes_of(&cam));
        let camera_group = &self.camera_bind_groups[env];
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
                tint: Vec3::from_array(inst.material.tint).extend(1.0).to_array(),
                pbr_scale: [inst.material.roughness, inst.material.specular, 1.0, 1.0],
            };
            let at = i * UNIFORM_STRIDE as usize;
            instance_bytes[at..at + std::mem::size_of::<InstanceUniform>()].copy_from_slice(bytemuck::bytes_of(&u));
        }
        queue.write_buffer(&self.instance_buffer, 0, &instance_bytes);

        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        if shadow_fit.is_some() {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("shadow"),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.shadow_view,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.shadow_pipeline);
            pass.set_bind_group(0, &self.shadow_camera_bind_group, &[]);
            for (i, inst) in req.instances.iter().enumerate() {
                let mesh = &self.meshes[inst.mesh.0];
                pass.set_bind_group(1, &self.instance_bind_group, &[(i as u64 * UNIFORM_STRIDE) as u32]);
                let (vertices, indices, count) = &mesh.shadow_proxy;
                pass.set_vertex_buffer(0, vertices.slice(..));
                pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..*count, 0, 0..1);
            }
        }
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
            self.draw_instances(&mut pass, camera_group, &self.main_pipeline, req.instances, None);
        }
        let shaded = match &req.shadow_catcher {
            Some(catcher) if !catcher.planes.is_empty() => {
                let mut params = PlaneUniform::zeroed();
                let footprints = self.footprints(req.instances, catcher);
                // The planes are horizontal: their ambient and sun terms are the same everywhere.
                let n = catcher.support.first().map_or(glam::DVec3::Y, |s| s.1).as_vec3();
                let ambient = ambient_irradiance(&req.lighting.irradiance_sh, n).dot(LUMINANCE);
                let sun = req.lighting.directional.dot(LUMINANCE) * n.dot(-light_dir).max(0.0) / std::f32::consts::PI;
                params.info = [footprints.len() as f32, catcher.contact_strength, ambient, sun];
                for (slot, f) in params.footprints.iter_mut().zip(footprints) {
                    *slot = f;
                }
                queue.write_buffer(&self.plane_buffer, 0, bytemuck::bytes_of(&params));
                let shade_view = t.shade.create_view(&Default::default());
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("shadow catcher"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &shade_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::WHITE), store: wgpu::StoreOp::Store },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&self.plane_pipeline);
                // Shadows and contact occlusion can only fall near the objects: the rest of
                // the target stays 1 without running the fragment shader there.
                let [x, y, w, h] = self.shade_rect(req, catcher, light_dir, &camera_from_world);
                pass.set_scissor_rect(x, y, w, h);
                pass.set_bind_group(0, camera_group, &[]);
                pass.set_bind_group(1, &self.plane_bind_group, &[]);
                for h in catcher.planes.iter().filter(|_| w > 0 && h > 0) {
                    let plane = self.planes.get(h.0).context("plane handle was never uploaded")?;
                    pass.set_vertex_buffer(0, plane.vertex_buffer.slice(..));
                    pass.set_index_buffer(plane.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..plane.count, 0, 0..1);
                }
                true
            }
            _ => false,
        };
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
            self.draw_instances(&mut pass, camera_group, &self.coverage_pipeline, req.instances, None);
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
            self.draw_instances(&mut pass, camera_group, &self.solo_pipeline, req.instances, Some(i));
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
        let targets = [&t.color, &t.id, &t.nocs, &t.depth_out, &t.coverage, &t.shade];
        let copy = [true, true, true, true, t.coverage_msaa.is_some(), shaded];
        for ((texture, (offset, row, _)), _) in targets.into_iter().zip(self.readback.layout).zip(copy).filter(|(_, c)| *c) {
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
        Ok(Ticket { slot, submission, mapped: rx, needs_solo, mesh_bounds, shaded, submit_ms })
    }

    /// Waits for a submitted frame and copies its targets out.
    pub fn collect(&mut self, ticket: Ticket) -> Result<RenderOutput> {
        let Ticket { slot, submission, mapped, needs_solo, mesh_bounds, shaded, submit_ms } = ticket;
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
            let shade: Option<Vec<u8>> = shaded.then(|| rows(&data, layout[5], w, h));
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
                shade,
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

    /// An instance's bounding sphere in the world (its uniform scale included).
    fn world_sphere(&self, inst: &DrawInstance) -> (glam::DVec3, f64) {
        let mesh = &self.meshes[inst.mesh.0];
        let m = inst.world_from_object;
        let scale = m.x_axis.truncate().length().max(m.y_axis.truncate().length()).max(m.z_axis.truncate().length());
        (m.transform_point3(mesh.bounding_centre.as_dvec3()), mesh.bounding_radius as f64 * scale)
    }

    /// Orthographic light view-projection around the objects' bounding spheres, one shadow
    /// texel in metres and the depth bias in NDC units; `None` with nothing to cast.
    fn fit_shadow_map(&self, instances: &[DrawInstance], light_dir: Vec3) -> Option<(Mat4, f32, f32)> {
        let spheres: Vec<(Vec3, f32)> = instances
            .iter()
            .map(|inst| {
                let (c, r) = self.world_sphere(inst);
                (c.as_vec3(), r as f32)
            })
            .collect();
        if spheres.is_empty() {
            return None;
        }
        let centre = spheres.iter().map(|s| s.0).sum::<Vec3>() / spheres.len() as f32;
        let radius = spheres.iter().map(|(c, r)| c.distance(centre) + r).fold(0.0f32, f32::max).max(1e-3);
        let up = if light_dir.y.abs() > 0.9 { Vec3::Z } else { Vec3::Y };
        let eye = centre - light_dir * (radius + 1.0);
        let view = Mat4::look_at_rh(eye, centre, up);
        // Far reaches well past the objects: under a low sun their shadows fall far along the
        // light, and plane points beyond the far plane would read as lit.
        let (near, far) = (0.01, 2.0 * radius + 1.0 + SHADOW_REACH_M);
        let proj = Mat4::orthographic_rh(-radius, radius, -radius, radius, near, far);
        Some((proj * view, 2.0 * radius / self.shadow_map_size as f32, SHADOW_BIAS_M / (far - near)))
    }

    /// The pixel rectangle [x, y, w, h] where the objects can darken their planes: around
    /// each object's footprint (contact reach) and its shadow cast along the light onto its
    /// plane. The whole image when a point of it is behind the camera or there are several
    /// planes (a shadow may fall on another one).
    fn shade_rect(&self, req: &FrameRequest, catcher: &ShadowCatcher, light_dir: Vec3, camera_from_world: &DMat4) -> [u32; 4] {
        let full = [0, 0, self.width, self.height];
        if catcher.planes.len() != 1 {
            return full;
        }
        let l = light_dir.as_dvec3();
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for (inst, (p0, n)) in req.instances.iter().zip(&catcher.support) {
            let (c, r) = self.world_sphere(inst);
            let u = n.any_orthonormal_vector();
            let v = n.cross(u);
            let mut discs = vec![(c - *n * (c - *p0).dot(*n), r * (1.0 + 2.0 * catcher.contact_radius as f64))];
            let ln = l.dot(*n);
            if req.lighting.shadows && ln < -1e-3 {
                let t = (*p0 - c).dot(*n) / ln;
                discs.push((c + l * t, r / -ln + r));
            }
            for (centre, radius) in discs {
                for (su, sv) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    let w = centre + (u * su + v * sv) * radius;
                    let pc = camera_from_world.transform_point3(w);
                    if -pc.z < NEAR {
                        return full;
                    }
                    let Some(uv) = req.intrinsics.project(pc) else { return full };
                    b = [b[0].min(uv.x), b[1].min(uv.y), b[2].max(uv.x), b[3].max(uv.y)];
                }
            }
        }
        if !b[0].is_finite() {
            return [0, 0, 0, 0];
        }
        self.screen_rect(Some(b))
    }

    /// Each object's footprint on the plane it stands on: its box's lowest face projected
    /// into the plane, for contact shadows.
    fn footprints(&self, instances: &[DrawInstance], catcher: &ShadowCatcher) -> Vec<FootprintUniform> {
        if catcher.contact_strength <= 0.0 {
            return Vec::new();
        }
        instances
            .iter()
            .zip(&catcher.support)
            .take(MAX_FOOTPRINTS)
            .map(|(inst, (point, normal))| {
                let mesh = &self.meshes[inst.mesh.0];
                let m = inst.world_from_object;
                let centre = m.transform_point3(mesh.bounding_centre.as_dvec3());
                let on_plane = centre - *normal * (centre - *point).dot(*normal);
                let flat = |v: glam::DVec3| v - *normal * v.dot(*normal);
                let ax = flat(m.transform_vector3(glam::DVec3::X * mesh.half_extent.x as f64));
                let az = flat(m.transform_vector3(glam::DVec3::Z * mesh.half_extent.z as f64));
                let (ha, hb) = (ax.length(), az.length());
                let radius = catcher.contact_radius as f64 * 2.0 * ha.min(hb);
                FootprintUniform {
                    centre_radius: on_plane.as_vec3().extend(radius.max(1e-3) as f32).to_array(),
                    axis_a: ax.normalize_or_zero().as_vec3().extend(ha as f32).to_array(),
                    axis_b: az.normalize_or_zero().as_vec3().extend(hb as f32).to_array(),
                }
            })
            .collect()
    }

    fn draw_instances(
        &self,
        pass: &mut wgpu::RenderPass,
        camera_group: &wgpu::BindGroup,
        pipelines: &[wgpu::RenderPipeline; 2],
        instances: &[DrawInstance],
        only: Option<usize>,
    ) {
        pass.set_bind_group(0, camera_group, &[]);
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

const LUMINANCE: Vec3 = Vec3::new(0.2126, 0.7152, 0.0722);

/// CPU twin of the shaders' `ambient_irradiance` (lighting.wgsl).
fn ambient_irradiance(sh: &[Vec3; 9], n: Vec3) -> Vec3 {
    let y = crate::lighting::sh::basis(n.as_dvec3());
    (0..9).map(|k| sh[k] * y[k] as f32).sum::<Vec3>().max(Vec3::ZERO)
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
            shade: make("shade", SHADE_FORMAT, 1, rt_copy, 1),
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
