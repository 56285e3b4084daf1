//! Coverage pass (MSAA only): the objects' silhouette, resolved to the anti-aliasing weight
//! of the colour. Software rasterizers shade every MSAA sample, so shading stays in the
//! one-sample main pass; the CPU composites colour × coverage over the frame.
//!
//! The samples are resolved by a compute pass within the objects' rectangles only: a
//! render-pass resolve runs over the whole frame (on lavapipe it cost 2.3 ms a 640×480 frame,
//! most of the pass for a small object). Same bytes as the render-pass resolve on lavapipe.
//! Not on GL: there the compute pass read no covered sample from llvmpipe's multisampled
//! texture (the objects vanished from the RGB), so GL keeps the render-pass resolve into a
//! one-sample target.

use super::{color_pass, draw_meshes, JobBuffer, PassContext};
use crate::render::extents::Rect;
use crate::render::pipelines::{color_target, texture_storage_compute, Pipelines, COVERAGE_FORMAT};
use crate::render::targets::Targets;
use bytemuck::{Pod, Zeroable};

/// Jobs a frame can have: `extents::coverage_rects` makes at most this many.
const MAX_JOBS: usize = crate::render::extents::MAX_SHADE_RECTS;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Job {
    rect: [u32; 4],
    image: [u32; 4],
}

pub(crate) struct CoveragePass {
    pipelines: [wgpu::RenderPipeline; 2],
    resolve: wgpu::ComputePipeline,
    jobs: JobBuffer<Job>,
    /// `None` without MSAA, or on GL (resolved by the render pass into `Targets::coverage_resolved`).
    bind_group: Option<wgpu::BindGroup>,
}

impl CoveragePass {
    pub(crate) fn new(device: &wgpu::Device, shared: &Pipelines, targets: &Targets, msaa: u32) -> CoveragePass {
        // The union of all objects: no depth test needed.
        let pipelines = shared.mesh_pipelines(device, "coverage", "fs_coverage", &[color_target(COVERAGE_FORMAT)], None, msaa);
        let samples = wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: true,
        };
        let (layout, resolve) =
            texture_storage_compute(device, "coverage resolve", include_str!("../../../shaders/resolve.wgsl"), samples, true);
        let jobs = JobBuffer::dynamic(device, "coverage resolve jobs", MAX_JOBS);
        let bind_group = targets.coverage_msaa.as_ref().zip(targets.coverage.as_ref()).map(|(samples, words)| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("coverage resolve"),
                layout: &layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(samples) },
                    wgpu::BindGroupEntry { binding: 1, resource: words.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 2, resource: jobs.binding() },
                ],
            })
        });
        CoveragePass { pipelines, resolve, jobs, bind_group }
    }

    /// Records the pass and its resolve within `rects` (`extents::coverage_rects`) when the
    /// targets are multisampled; returns whether it did.
    pub(crate) fn record(&self, cx: &mut PassContext, rects: &[Rect]) -> bool {
        let targets = cx.targets;
        let Some(msaa) = &targets.coverage_msaa else {
            return false;
        };
        let resolve_target = targets.coverage_resolved.as_ref().map(|t| &t.view);
        let store = if resolve_target.is_some() { wgpu::StoreOp::Discard } else { wgpu::StoreOp::Store };
        let attachment = wgpu::RenderPassColorAttachment {
            view: msaa,
            depth_slice: None,
            resolve_target,
            ops: wgpu::Operations { load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT), store },
        };
        {
            let mut pass = color_pass(cx.encoder, "coverage", &[Some(attachment)]);
            draw_meshes(&mut pass, cx.pipelines, &cx.draw, &self.pipelines, None);
        }
        let (Some(words), Some(bind_group)) = (&targets.coverage, &self.bind_group) else {
            return true;
        };
        cx.encoder.clear_buffer(words, 0, None);
        let image = [targets.width, targets.coverage_row / 4, 0, 0];
        let jobs: Vec<Job> = rects.iter().map(|r| Job { rect: [r.x, r.y, r.right(), r.bottom()], image }).collect();
        let written = self.jobs.write(cx.queue, &jobs);
        let mut pass =
            cx.encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("coverage resolve"), timestamp_writes: None });
        pass.set_pipeline(&self.resolve);
        for (i, r) in rects[..written].iter().enumerate() {
            pass.set_bind_group(0, bind_group, &[self.jobs.offset(i)]);
            pass.dispatch_workgroups((r.w / 4).div_ceil(8), r.h.div_ceil(8), 1);
        }
        true
    }
}
