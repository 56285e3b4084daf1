//! Visibility pass: an object that another object's screen rectangle reaches may be
//! occluded, so its silhouette is drawn alone into its own layer (scissored to its
//! rectangle) and a compute shader counts that layer's pixels within the rectangle: the
//! denominator of its visibility. Every other object's unoccluded pixels are its mask pixels.

use super::{color_pass, draw_meshes, JobBuffer, PassContext};
use crate::conventions::MAX_OBJECTS_PER_FRAME;
use crate::render::extents::Rect;
use crate::render::pipelines::{color_target, texture_storage_compute, Pipelines, SOLO_FORMAT};
use crate::render::targets::{cleared, Targets};
use bytemuck::{Pod, Zeroable};

/// One layer to count (`count.wgsl`'s `Job`): where its silhouette was drawn.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct CountJob {
    origin_layer: [u32; 4],
    size: [u32; 4],
}

pub(crate) struct VisibilityPass {
    solo_pipelines: [wgpu::RenderPipeline; 2],
    count_pipeline: wgpu::ComputePipeline,
    count_bind_group: wgpu::BindGroup,
    jobs: JobBuffer<CountJob>,
    /// Pixels per layer (u32 each), copied into the readback.
    pub counts: wgpu::Buffer,
}

/// Which objects get a solo silhouette this frame, and their screen rectangles.
pub(crate) struct Solo<'a> {
    pub needed: &'a [bool],
    pub rects: &'a [Rect],
}

impl VisibilityPass {
    pub(crate) fn new(device: &wgpu::Device, shared: &Pipelines, targets: &Targets) -> VisibilityPass {
        let solo_pipelines = shared.mesh_pipelines(device, "solo", "fs_solo", &[color_target(SOLO_FORMAT)], None, 1);
        let layers = wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Uint,
            view_dimension: wgpu::TextureViewDimension::D2Array,
            multisampled: false,
        };
        let (layout, count_pipeline) = texture_storage_compute(device, "count", include_str!("../../../shaders/count.wgsl"), layers, false);
        let jobs = JobBuffer::packed(device, "count jobs", MAX_OBJECTS_PER_FRAME);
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
                wgpu::BindGroupEntry { binding: 2, resource: jobs.binding() },
            ],
        });
        VisibilityPass { solo_pipelines, count_pipeline, count_bind_group, jobs, counts }
    }

    pub(crate) fn record(&self, cx: &mut PassContext, solo: &Solo) {
        for i in (0..cx.draw.instances.len()).filter(|&i| solo.needed[i]) {
            let mut pass = color_pass(cx.encoder, "solo", &[cleared(&cx.targets.solo_layers[i], wgpu::Color::TRANSPARENT)]);
            let r = solo.rects[i];
            pass.set_scissor_rect(r.x, r.y, r.w, r.h);
            draw_meshes(&mut pass, cx.pipelines, &cx.draw, &self.solo_pipelines, Some(i));
        }
        cx.encoder.clear_buffer(&self.counts, 0, None);
        // Only the drawn layers, each only within its rectangle: the rest of a layer is
        // empty (or stale, for an object that needed no solo pass).
        let jobs: Vec<CountJob> = (0..cx.draw.instances.len())
            .filter(|&i| solo.needed[i] && !solo.rects[i].is_empty())
            .map(|i| {
                let r = solo.rects[i];
                CountJob { origin_layer: [r.x, r.y, i as u32, 0], size: [r.w, r.h, 0, 0] }
            })
            .collect();
        if self.jobs.write(cx.queue, &jobs) > 0 {
            let (w, h) = jobs.iter().fold((0, 0), |(w, h), j| (j.size[0].max(w), j.size[1].max(h)));
            let mut pass = cx.encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("count"), timestamp_writes: None });
            pass.set_pipeline(&self.count_pipeline);
            pass.set_bind_group(0, &self.count_bind_group, &[]);
            pass.dispatch_workgroups(w.div_ceil(16), h.div_ceil(16), jobs.len() as u32);
        }
    }
}
