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

use super::{draw_meshes, DrawList};
use crate::render::shared::{color_target, texture_storage_compute, Shared, COVERAGE_FORMAT};
use crate::render::targets::Targets;
use bytemuck::{Pod, Zeroable};

/// Jobs a frame can have: `geometry::coverage_rects` makes at most this many.
const MAX_JOBS: usize = crate::render::geometry::MAX_SHADE_RECTS;
/// Bytes between jobs in their buffer (the dynamic-offset alignment WebGPU guarantees).
const JOB_STRIDE: u64 = 256;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Job {
    rect: [u32; 4],
    image: [u32; 4],
}

pub struct CoveragePass {
    pipelines: [wgpu::RenderPipeline; 2],
    resolve: wgpu::ComputePipeline,
    jobs: wgpu::Buffer,
    /// `None` without MSAA, or on GL (resolved by the render pass into `Targets::coverage_resolved`).
    bind_group: Option<wgpu::BindGroup>,
}

impl CoveragePass {
    pub fn new(device: &wgpu::Device, shared: &Shared, targets: &Targets, msaa: u32) -> CoveragePass {
        // The union of all objects: no depth test needed.
        let pipelines = shared.mesh_pipelines(device, "coverage", "fs_coverage", &[color_target(COVERAGE_FORMAT)], None, msaa);
        let samples = wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: true,
        };
        let (layout, resolve) =
            texture_storage_compute(device, "coverage resolve", include_str!("../../../shaders/resolve.wgsl"), samples, true);
        let jobs = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("coverage resolve jobs"),
            size: JOB_STRIDE * MAX_JOBS as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = targets.coverage_msaa.as_ref().zip(targets.coverage.as_ref()).map(|(samples, words)| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("coverage resolve"),
                layout: &layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(samples) },
                    wgpu::BindGroupEntry { binding: 1, resource: words.as_entire_binding() },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                            buffer: &jobs,
                            offset: 0,
                            size: wgpu::BufferSize::new(std::mem::size_of::<Job>() as u64),
                        }),
                    },
                ],
            })
        });
        CoveragePass { pipelines, resolve, jobs, bind_group }
    }

    /// Records the pass and its resolve within `rects` (`geometry::coverage_rects`) when the
    /// targets are multisampled; returns whether it did.
    pub fn record(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        queue: &wgpu::Queue,
        shared: &Shared,
        targets: &Targets,
        list: &DrawList,
        rects: &[[u32; 4]],
    ) -> bool {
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
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("coverage"),
                color_attachments: &[Some(attachment)],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            draw_meshes(&mut pass, shared, list, &self.pipelines, None);
        }
        let (Some(words), Some(bind_group)) = (&targets.coverage, &self.bind_group) else {
            return true;
        };
        encoder.clear_buffer(words, 0, None);
        let jobs = &rects[..rects.len().min(MAX_JOBS)];
        let mut bytes = vec![0u8; JOB_STRIDE as usize * jobs.len()];
        for (slot, &[x, y, w, h]) in bytes.chunks_exact_mut(JOB_STRIDE as usize).zip(jobs) {
            let job = Job { rect: [x, y, x + w, y + h], image: [targets.width, targets.coverage_row / 4, 0, 0] };
            slot[..std::mem::size_of::<Job>()].copy_from_slice(bytemuck::bytes_of(&job));
        }
        if !bytes.is_empty() {
            queue.write_buffer(&self.jobs, 0, &bytes);
        }
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("coverage resolve"), timestamp_writes: None });
        pass.set_pipeline(&self.resolve);
        for (i, &[_, _, w, h]) in jobs.iter().enumerate() {
            pass.set_bind_group(0, bind_group, &[(i as u64 * JOB_STRIDE) as u32]);
            pass.dispatch_workgroups((w / 4).div_ceil(8), h.div_ceil(8), 1);
        }
        true
    }
}
