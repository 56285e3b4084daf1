//! Main pass, one sample at each pixel centre: instance id (R16Uint), NOCS (Rgba16Float),
//! depth −Z (f32 bits in R32Uint) and the shaded colour, never blended. Labels are read
//! from these targets, so they are exact at pixel centres. The scene's real objects
//! (holdouts) are drawn here too, into the depth, so that they hide what is behind them.

use super::{draw_meshes, PassContext};
use crate::render::pipelines::{
    color_target, shader, vertex_layout, Pipelines, COLOR_FORMAT, DEPTH_OUT_FORMAT, ID_FORMAT, LIGHTING_WGSL, NOCS_FORMAT, ZBUFFER_FORMAT,
};
use crate::render::targets::cleared;

pub(crate) struct MainPass {
    pipelines: [wgpu::RenderPipeline; 2],
    /// The real objects' prisms (`shaders/holdout.wgsl`): depth, and the holdout id.
    holdout: wgpu::RenderPipeline,
}

impl MainPass {
    pub(crate) fn new(device: &wgpu::Device, shared: &Pipelines) -> MainPass {
        let targets = [color_target(ID_FORMAT), color_target(NOCS_FORMAT), color_target(DEPTH_OUT_FORMAT), color_target(COLOR_FORMAT)];
        let depth = wgpu::DepthStencilState {
            format: ZBUFFER_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        };
        let shader = shader(device, "holdout.wgsl", &[LIGHTING_WGSL, include_str!("../../../shaders/holdout.wgsl")]);
        let holdout = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("holdout"),
            layout: Some(&device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("holdout"),
                bind_group_layouts: &[Some(&shared.camera_layout)],
                immediate_size: 0,
            })),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_holdout"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout())],
            },
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: Some(depth.clone()),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_holdout"),
                compilation_options: Default::default(),
                targets: &targets,
            }),
            multiview_mask: None,
            cache: None,
        });
        MainPass { pipelines: shared.mesh_pipelines(device, "main", "fs_main", &targets, Some(depth), 1), holdout }
    }

    pub(crate) fn record(&self, cx: &mut PassContext) {
        let (clear, targets) = (wgpu::Color::TRANSPARENT, cx.targets);
        let mut pass = cx.encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("main"),
            color_attachments: &[
                cleared(&targets.id.view, clear),
                cleared(&targets.nocs.view, clear),
                cleared(&targets.depth_out.view, clear),
                cleared(&targets.color.view, clear),
            ],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &targets.main_zbuffer,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        draw_meshes(&mut pass, cx.pipelines, &cx.draw, &self.pipelines, None);
        if !cx.draw.holdouts.is_empty() {
            pass.set_pipeline(&self.holdout);
            pass.set_bind_group(0, cx.draw.camera_group, &[]);
            for h in cx.draw.holdouts {
                pass.set_vertex_buffer(0, h.vertex_buffer.slice(..));
                pass.set_index_buffer(h.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..h.count, 0, 0..1);
            }
        }
    }
}
