//! Coverage pass (MSAA only): the objects' silhouette, resolved to the anti-aliasing weight
//! of the colour. Software rasterizers shade every MSAA sample, so shading stays in the
//! one-sample main pass; the CPU composites colour × coverage over the frame.

use super::{draw_meshes, DrawList};
use crate::render::shared::{color_target, Shared, COVERAGE_FORMAT};
use crate::render::targets::Targets;

pub struct CoveragePass {
    pipelines: [wgpu::RenderPipeline; 2],
}

impl CoveragePass {
    pub fn new(device: &wgpu::Device, shared: &Shared, msaa: u32) -> CoveragePass {
        // The union of all objects: no depth test needed.
        CoveragePass { pipelines: shared.mesh_pipelines(device, "coverage", "fs_coverage", &[color_target(COVERAGE_FORMAT)], None, msaa) }
    }

    /// Records the pass when the targets are multisampled; returns whether it did.
    pub fn record(&self, encoder: &mut wgpu::CommandEncoder, shared: &Shared, targets: &Targets, list: &DrawList) -> bool {
        let Some(msaa) = &targets.coverage_msaa else { return false };
        let attachment = wgpu::RenderPassColorAttachment {
            view: msaa,
            depth_slice: None,
            resolve_target: Some(&targets.coverage.view),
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
        draw_meshes(&mut pass, shared, list, &self.pipelines, None);
        true
    }
}
