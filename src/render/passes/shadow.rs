//! Shadow pass: the objects' shadow proxies drawn into the directional light's depth map
//! (orthographic, fitted around them by `geometry::fit_shadow_map`); the main and
//! shadow-catcher passes look it up.

use crate::render::request::DrawInstance;
use crate::render::shared::{uniform_entry, vertex_layout, Shared, SHADOW_FORMAT};
use crate::render::uploads::GpuMeshes;

pub struct ShadowPass {
    pipeline: wgpu::RenderPipeline,
    /// The camera uniform alone: the shadow map is this pass's target, so it cannot be bound.
    camera_group: wgpu::BindGroup,
}

impl ShadowPass {
    pub fn new(device: &wgpu::Device, shared: &Shared) -> ShadowPass {
        let camera_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow camera"),
            entries: &[uniform_entry(0, wgpu::ShaderStages::VERTEX, false)],
        });
        let camera_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow camera"),
            layout: &camera_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: shared.camera_buffer.as_entire_binding() }],
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow"),
            layout: Some(&device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("shadow"),
                bind_group_layouts: &[Some(&camera_layout), Some(&shared.instance_layout)],
                immediate_size: 0,
            })),
            vertex: wgpu::VertexState {
                module: &shared.mesh_shader,
                entry_point: Some("vs_shadow"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout())],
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
        ShadowPass { pipeline, camera_group }
    }

    pub fn record(&self, encoder: &mut wgpu::CommandEncoder, shared: &Shared, meshes: &GpuMeshes, instances: &[DrawInstance]) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &shared.shadow_view,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.camera_group, &[]);
        for (i, inst) in instances.iter().enumerate() {
            let proxy = &meshes.get(inst.mesh.0).shadow_proxy;
            pass.set_bind_group(1, &shared.instance_bind_group, &[Shared::instance_offset(i)]);
            pass.set_vertex_buffer(0, proxy.vertex_buffer.slice(..));
            pass.set_index_buffer(proxy.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..proxy.count, 0, 0..1);
        }
    }
}
