//! Main pass, one sample at each pixel centre: instance id (R16Uint), NOCS (Rgba16Float),
//! depth −Z (f32 bits in R32Uint) and the shaded colour, never blended. Labels are read
//! from these targets, so they are exact at pixel centres.

use super::{draw_meshes, PassContext};
use crate::render::pipelines::{color_target, Pipelines, COLOR_FORMAT, DEPTH_OUT_FORMAT, ID_FORMAT, NOCS_FORMAT, ZBUFFER_FORMAT};
use crate::render::targets::cleared;

pub(crate) struct MainPass {
    pipelines: [wgpu::RenderPipeline; 2],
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
        MainPass { pipelines: shared.mesh_pipelines(device, "main", "fs_main", &targets, Some(depth), 1) }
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
    }
}
