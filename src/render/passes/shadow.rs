//! Shadow pass: the objects' shadow proxies drawn into the directional light's depth map
//! (orthographic, fitted around them by `extents::fit_shadow_map`); the main and
//! shadow-catcher passes look it up.

use super::PassContext;
use crate::render::extents::ShadowFit;
use crate::render::pipelines::{uniform_entry, vertex_layout, Pipelines, SHADOW_FORMAT};

pub(crate) struct ShadowPass {
    pipeline: wgpu::RenderPipeline,
    /// The camera uniform alone: the shadow map is this pass's target, so it cannot be bound.
    camera_group: wgpu::BindGroup,
    /// What the shadow map holds now: a frame that would draw the same keeps it.
    drawn: Option<ShadowKey>,
}

/// Everything the shadow map depends on: the light's fit and direction, and each caster's
/// mesh and pose in draw order. Objects stand still through a sequence, so while the light
/// does too, the map is the same and is drawn once (the bytes of every frame are unchanged).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ShadowKey {
    pub fit: ShadowFit,
    pub light_dir: glam::Vec3,
    pub casters: Vec<(usize, glam::DMat4)>,
}

impl ShadowPass {
    pub(crate) fn new(device: &wgpu::Device, shared: &Pipelines) -> ShadowPass {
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
        ShadowPass { pipeline, camera_group, drawn: None }
    }

    /// Draws the shadow map for `key` unless it already holds it (mesh handles are never
    /// reused, so a caster uploaded again has another key).
    pub(crate) fn record(&mut self, cx: &mut PassContext, key: ShadowKey) {
        if self.drawn.as_ref() == Some(&key) {
            return;
        }
        self.drawn = Some(key);
        let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &cx.pipelines.shadow_view,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &self.camera_group, &[]);
        for (i, inst) in cx.draw.instances.iter().enumerate() {
            let proxy = &cx.draw.meshes.get(inst.mesh.0).shadow_proxy;
            pass.set_bind_group(1, &cx.pipelines.instance_bind_group, &[Pipelines::instance_offset(i)]);
            pass.set_vertex_buffer(0, proxy.vertex_buffer.slice(..));
            pass.set_index_buffer(proxy.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..proxy.count, 0, 0..1);
        }
    }
}
