//! Visibility pass: an object that another object's screen rectangle reaches may be
//! occluded, so its silhouette is drawn alone into its own layer (scissored to its
//! rectangle) and a compute shader counts each layer's pixels: the denominator of its
//! visibility. Every other object's unoccluded pixels are its mask pixels.

use super::{draw_meshes, DrawList};
use crate::conventions::MAX_OBJECTS_PER_FRAME;
use crate::render::shared::{color_target, shader, Shared, SOLO_FORMAT};
use crate::render::targets::{cleared, Targets};

pub struct VisibilityPass {
    solo_pipelines: [wgpu::RenderPipeline; 2],
    count_pipeline: wgpu::ComputePipeline,
    count_bind_group: wgpu::BindGroup,
    /// Pixels per layer (u32 each), copied into the readback.
    pub counts: wgpu::Buffer,
}

/// Which objects get a solo silhouette this frame, and their screen rectangles.
pub struct Solo<'a> {
    pub needed: &'a [bool],
    pub rects: &'a [[u32; 4]],
    pub size: (u32, u32),
}

impl VisibilityPass {
    pub fn new(device: &wgpu::Device, shared: &Shared, targets: &Targets) -> VisibilityPass {
        let solo_pipelines = shared.mesh_pipelines(device, "solo", "fs_solo", &[color_target(SOLO_FORMAT)], None, 1);
        let count_shader = shader(device, "count.wgsl", &[include_str!("../../../shaders/count.wgsl")]);
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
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
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            })),
            module: &count_shader,
            entry_point: Some("main"),
            compilation_options: Default::default(),
            cache: None,
        });
        let counts = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("solo counts"),
            size: 4 * MAX_OBJECTS_PER_FRAME as u64,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let count_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("count"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&targets.solo_array) },
                wgpu::BindGroupEntry { binding: 1, resource: counts.as_entire_binding() },
            ],
        });
        VisibilityPass { solo_pipelines, count_pipeline, count_bind_group, counts }
    }

    pub fn record(&self, encoder: &mut wgpu::CommandEncoder, shared: &Shared, targets: &Targets, list: &DrawList, solo: &Solo) {
        for i in (0..list.instances.len()).filter(|&i| solo.needed[i]) {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("solo"),
                color_attachments: &[cleared(&targets.solo_layers[i], wgpu::Color::TRANSPARENT)],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let [x, y, w, h] = solo.rects[i];
            pass.set_scissor_rect(x, y, w, h);
            draw_meshes(&mut pass, shared, list, &self.solo_pipelines, Some(i));
        }
        encoder.clear_buffer(&self.counts, 0, None);
        if solo.needed.iter().any(|b| *b) {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("count"), timestamp_writes: None });
            pass.set_pipeline(&self.count_pipeline);
            pass.set_bind_group(0, &self.count_bind_group, &[]);
            pass.dispatch_workgroups(solo.size.0.div_ceil(16), solo.size.1.div_ceil(16), list.instances.len() as u32);
        }
    }
}
