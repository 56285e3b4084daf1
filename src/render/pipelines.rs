//! The pipeline state every pass shares: bind-group layouts, the frame's camera/light and
//! per-instance uniforms, samplers, the shadow map, the mesh shader with its pipeline layout
//! and the mesh pipelines built from it, and the texture formats of the targets. Built once
//! per renderer. (The draw loop over a frame's meshes is `passes::draw_meshes`.)

use super::extents::{ShadowFit, View};
use super::request::{DrawInstance, FrameRequest};
use crate::assets::Vertex;
use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3, Vec4};
use std::borrow::Cow;

/// Dynamic-offset stride of the per-instance uniforms.
pub(super) const UNIFORM_STRIDE: u64 = 256;

pub(super) const ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R16Uint;
pub(super) const NOCS_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
pub(super) const DEPTH_OUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
pub(super) const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
pub(super) const COVERAGE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
pub(super) const ZBUFFER_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
pub(super) const SOLO_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Uint;
pub(super) const SHADE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
pub(super) const SHADOW_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// The frame's camera and lights (shaders/lighting.wgsl `Camera`).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(super) struct CameraUniform {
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
struct InstanceUniform {
    model: [[f32; 4]; 4],
    normal_matrix: [[f32; 4]; 4],
    nocs: [f32; 4],
    id: [u32; 4],
    tint: [f32; 4],
    pbr_scale: [f32; 4],
}

/// A frame's environment map as the camera uniform sees it.
pub(super) struct EnvironmentBinding {
    /// 0: none (the black map).
    pub index: usize,
    pub levels: u32,
}

pub(super) struct Pipelines {
    pub camera_layout: wgpu::BindGroupLayout,
    pub instance_layout: wgpu::BindGroupLayout,
    pub material_layout: wgpu::BindGroupLayout,
    pub camera_buffer: wgpu::Buffer,
    instance_buffer: wgpu::Buffer,
    pub instance_bind_group: wgpu::BindGroup,
    pub shadow_view: wgpu::TextureView,
    pub shadow_sampler: wgpu::Sampler,
    pub env_sampler: wgpu::Sampler,
    pub material_sampler: wgpu::Sampler,
    pub mesh_shader: wgpu::ShaderModule,
    mesh_layout: wgpu::PipelineLayout,
    pub shadow_map_size: u32,
}

/// A uniform-buffer entry of a bind-group layout.
pub(super) fn uniform_entry(binding: u32, visibility: wgpu::ShaderStages, dynamic: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: dynamic, min_binding_size: None },
        count: None,
    }
}

/// A compute pipeline of the shape both compute passes have (`main` in `source`): one bind
/// group of a texture to read (binding 0, of type `texture`), a read-write storage buffer (1)
/// and the jobs' uniform (2, at a dynamic offset when `dynamic_jobs`); with the group's layout.
pub(super) fn texture_storage_compute(
    device: &wgpu::Device,
    label: &str,
    source: &str,
    texture: wgpu::BindingType,
    dynamic_jobs: bool,
) -> (wgpu::BindGroupLayout, wgpu::ComputePipeline) {
    let compute = wgpu::ShaderStages::COMPUTE;
    let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[
            wgpu::BindGroupLayoutEntry { binding: 0, visibility: compute, ty: texture, count: None },
            wgpu::BindGroupLayoutEntry {
                binding: 1,
                visibility: compute,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            },
            uniform_entry(2, compute, dynamic_jobs),
        ],
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(label),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        })),
        module: &shader(device, label, &[source]),
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    (layout, pipeline)
}

fn texture_entry(binding: u32, sample_type: wgpu::TextureSampleType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture { sample_type, view_dimension: wgpu::TextureViewDimension::D2, multisampled: false },
        count: None,
    }
}

fn sampler_entry(binding: u32, kind: wgpu::SamplerBindingType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry { binding, visibility: wgpu::ShaderStages::FRAGMENT, ty: wgpu::BindingType::Sampler(kind), count: None }
}

/// A colour target written without blending.
pub(super) fn color_target(format: wgpu::TextureFormat) -> Option<wgpu::ColorTargetState> {
    Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })
}

/// The vertex layout of [`Vertex`]: position, normal, uv.
pub(super) fn vertex_layout() -> wgpu::VertexBufferLayout<'static> {
    const ATTRIBUTES: [wgpu::VertexAttribute; 3] = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2];
    wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &ATTRIBUTES,
    }
}

/// A shader module from WGSL sources, concatenated in order.
pub(super) fn shader(device: &wgpu::Device, label: &str, sources: &[&str]) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(Cow::Owned(sources.concat())),
    })
}

/// The shaders' shared prelude: camera, lights, shadow and environment lookups.
pub(super) const LIGHTING_WGSL: &str = include_str!("../../shaders/lighting.wgsl");

impl Pipelines {
    pub(super) fn new(device: &wgpu::Device, shadow_map_size: u32) -> Pipelines {
        let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let filterable = wgpu::TextureSampleType::Float { filterable: true };
        let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("camera"),
            entries: &[
                uniform_entry(0, vf, false),
                texture_entry(1, wgpu::TextureSampleType::Depth),
                sampler_entry(2, wgpu::SamplerBindingType::Comparison),
                texture_entry(3, filterable),
                sampler_entry(4, wgpu::SamplerBindingType::Filtering),
            ],
        });
        let instance_layout = device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("instance"), entries: &[uniform_entry(0, vf, true)] });
        let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material"),
            entries: &[
                uniform_entry(0, wgpu::ShaderStages::FRAGMENT, false),
                texture_entry(1, filterable),
                texture_entry(2, filterable),
                texture_entry(3, filterable),
                texture_entry(4, filterable),
                sampler_entry(5, wgpu::SamplerBindingType::Filtering),
            ],
        });
        let buffer = |label: &str, size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let camera_buffer = buffer("camera", std::mem::size_of::<CameraUniform>() as u64);
        let instance_buffer = buffer("instances", UNIFORM_STRIDE * crate::conventions::MAX_OBJECTS_PER_FRAME as u64);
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
        let mesh_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mesh"),
            bind_group_layouts: &[Some(&camera_layout), Some(&instance_layout), Some(&material_layout)],
            immediate_size: 0,
        });
        let (shadow_view, shadow_sampler) = shadow_map(device, shadow_map_size);
        let (env_sampler, material_sampler) = samplers(device);
        Pipelines {
            mesh_shader: shader(device, "mesh.wgsl", &[LIGHTING_WGSL, include_str!("../../shaders/mesh.wgsl")]),
            camera_layout,
            instance_layout,
            material_layout,
            camera_buffer,
            instance_buffer,
            instance_bind_group,
            shadow_view,
            shadow_sampler,
            env_sampler,
            material_sampler,
            mesh_layout,
            shadow_map_size,
        }
    }

    /// A mesh pipeline for fragment entry `entry`, as [culled, double-sided]: closed meshes
    /// skip back faces, which halves the work. Coverage-only entries run a position-only
    /// vertex stage.
    pub(super) fn mesh_pipelines(
        &self,
        device: &wgpu::Device,
        label: &str,
        entry: &str,
        targets: &[Option<wgpu::ColorTargetState>],
        depth: Option<wgpu::DepthStencilState>,
        samples: u32,
    ) -> [wgpu::RenderPipeline; 2] {
        let vertex_entry = if entry == "fs_main" { "vs_main" } else { "vs_position" };
        let primitives = [
            wgpu::PrimitiveState { cull_mode: Some(wgpu::Face::Back), front_face: wgpu::FrontFace::Ccw, ..Default::default() },
            wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
        ];
        primitives.map(|primitive| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&self.mesh_layout),
                vertex: wgpu::VertexState {
                    module: &self.mesh_shader,
                    entry_point: Some(vertex_entry),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex_layout())],
                },
                primitive,
                depth_stencil: depth.clone(),
                multisample: wgpu::MultisampleState { count: samples, ..Default::default() },
                fragment: Some(wgpu::FragmentState {
                    module: &self.mesh_shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        })
    }

    /// Writes the frame's camera and light uniform; `light_dir`: the unit direction the
    /// directional light travels in.
    pub(super) fn write_camera(
        &self,
        queue: &wgpu::Queue,
        req: &FrameRequest,
        view: &View,
        light_dir: Vec3,
        shadow: Option<ShadowFit>,
        env: &EnvironmentBinding,
    ) {
        let (camera_from_world, size) = (view.camera_from_world, (view.width, view.height));
        let eye = req.world_from_camera.transform_point3(glam::DVec3::ZERO).as_vec3();
        let fit = shadow.unwrap_or(ShadowFit { light_view_proj: Mat4::IDENTITY, texel_m: 0.0, bias: 0.0 });
        let near_far = (super::extents::NEAR, super::extents::FAR);
        let cam = CameraUniform {
            view: camera_from_world.as_mat4().to_cols_array_2d(),
            proj: req.intrinsics.clip_from_camera(size.0, size.1, near_far.0, near_far.1).as_mat4().to_cols_array_2d(),
            light_view_proj: fit.light_view_proj.to_cols_array_2d(),
            light_dir: light_dir.extend(0.0).to_array(),
            light_color: req.lighting.directional.extend(0.0).to_array(),
            camera_pos: eye.extend(1.0).to_array(),
            // x > 0 turns shadows on.
            shadow: [fit.bias, fit.texel_m, 1.0 / self.shadow_map_size as f32, req.lighting.shadow_softness],
            env: [
                if env.index == 0 { 0.0 } else { req.lighting.environment_scale },
                env.levels as f32,
                req.lighting.environment_rotation,
                req.lighting.shadow_strength,
            ],
            sh: req.lighting.irradiance_sh.map(|c| c.extend(0.0).to_array()),
        };
        queue.write_buffer(&self.camera_buffer, 0, bytemuck::bytes_of(&cam));
    }

    /// Writes every instance's uniform at its dynamic offset; `nocs_scales`: per instance,
    /// 1 / its mesh's box diagonal.
    pub(super) fn write_instances(&self, queue: &wgpu::Queue, instances: &[DrawInstance], nocs_scales: &[f32]) {
        let mut bytes = vec![0u8; UNIFORM_STRIDE as usize * instances.len().max(1)];
        for (i, inst) in instances.iter().enumerate() {
            let model: Mat4 = inst.world_from_object.as_mat4();
            let u = InstanceUniform {
                model: model.to_cols_array_2d(),
                normal_matrix: model.inverse().transpose().to_cols_array_2d(),
                nocs: Vec4::new(nocs_scales[i], 0.0, 0.0, 0.0).to_array(),
                id: [inst.id as u32, 0, 0, 0],
                tint: Vec3::from_array(inst.material.tint).extend(1.0).to_array(),
                pbr_scale: [inst.material.roughness, inst.material.specular, 1.0, 1.0],
            };
            let at = i * UNIFORM_STRIDE as usize;
            bytes[at..at + std::mem::size_of::<InstanceUniform>()].copy_from_slice(bytemuck::bytes_of(&u));
        }
        queue.write_buffer(&self.instance_buffer, 0, &bytes);
    }

    /// The dynamic offset of instance `i`'s uniform.
    pub(super) fn instance_offset(i: usize) -> u32 {
        (i as u64 * UNIFORM_STRIDE) as u32
    }
}

fn shadow_map(device: &wgpu::Device, size: u32) -> (wgpu::TextureView, wgpu::Sampler) {
    let view = device
        .create_texture(&wgpu::TextureDescriptor {
            label: Some("shadow map"),
            size: wgpu::Extent3d { width: size, height: size, depth_or_array_layers: 1 },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: SHADOW_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        })
        .create_view(&Default::default());
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("shadow"),
        address_mode_u: wgpu::AddressMode::ClampToEdge,
        address_mode_v: wgpu::AddressMode::ClampToEdge,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        compare: Some(wgpu::CompareFunction::LessEqual),
        ..Default::default()
    });
    (view, sampler)
}

/// The environment map's sampler (wraps around in azimuth) and the materials' (repeats).
fn samplers(device: &wgpu::Device) -> (wgpu::Sampler, wgpu::Sampler) {
    let linear = |label: &str, v: wgpu::AddressMode| {
        device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some(label),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: v,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        })
    };
    (linear("environment", wgpu::AddressMode::ClampToEdge), linear("material", wgpu::AddressMode::Repeat))
}
