//! Shadow-catcher pass: the scene's horizontal planes drawn into a one-channel target that
//! says how much the objects darken the real plane there (their shadow and contact
//! occlusion), 1 where there is no plane. Scissored to where that can happen.

use super::{color_pass, PassContext};
use crate::render::extents::{Footprint, Rect, MAX_FOOTPRINTS};
use crate::render::pipelines::{color_target, uniform_entry, vertex_layout, Pipelines, LIGHTING_WGSL, SHADE_FORMAT};
use crate::render::request::ShadowCatcher;
use crate::render::targets::cleared;
use anyhow::{Context, Result};
use bytemuck::{Pod, Zeroable};

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct PlaneUniform {
    /// Footprint count, contact strength, ambient and sun luminance.
    info: [f32; 4],
    footprints: [Footprint; MAX_FOOTPRINTS],
}

pub(crate) struct CatcherPass {
    pipeline: wgpu::RenderPipeline,
    buffer: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

/// One frame's catcher: its settings, the footprints and the disjoint scissor rectangles it shades.
pub(crate) struct CatcherFrame<'a> {
    pub catcher: &'a ShadowCatcher<'a>,
    pub footprints: Vec<Footprint>,
    pub rects: Vec<Rect>,
}

impl CatcherPass {
    pub(crate) fn new(device: &wgpu::Device, shared: &Pipelines) -> CatcherPass {
        let shader = crate::render::pipelines::shader(device, "plane.wgsl", &[LIGHTING_WGSL, include_str!("../../../shaders/plane.wgsl")]);
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("plane"),
            entries: &[uniform_entry(0, wgpu::ShaderStages::FRAGMENT, false)],
        });
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("plane"),
            size: std::mem::size_of::<PlaneUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("plane"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: buffer.as_entire_binding() }],
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow catcher"),
            layout: Some(&device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("shadow catcher"),
                bind_group_layouts: &[Some(&shared.camera_layout), Some(&layout)],
                immediate_size: 0,
            })),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_plane"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout())],
            },
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_plane"),
                compilation_options: Default::default(),
                targets: &[color_target(SHADE_FORMAT)],
            }),
            multiview_mask: None,
            cache: None,
        });
        CatcherPass { pipeline, buffer, bind_group }
    }

    pub(crate) fn record(&self, cx: &mut PassContext, frame: &CatcherFrame) -> Result<()> {
        let mut params = PlaneUniform::zeroed();
        params.info = [frame.footprints.len() as f32, frame.catcher.contact_strength, frame.catcher.ambient, frame.catcher.sun];
        for (slot, f) in params.footprints.iter_mut().zip(&frame.footprints) {
            *slot = *f;
        }
        cx.queue.write_buffer(&self.buffer, 0, bytemuck::bytes_of(&params));
        let mut pass = color_pass(cx.encoder, "shadow catcher", &[cleared(&cx.targets.shade.view, wgpu::Color::WHITE)]);
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, cx.draw.camera_group, &[]);
        pass.set_bind_group(1, &self.bind_group, &[]);
        // Shadows and contact occlusion can only fall near the objects: the rest of the
        // target stays 1 without running the fragment shader there.
        for r in frame.rects.iter().filter(|r| !r.is_empty()) {
            pass.set_scissor_rect(r.x, r.y, r.w, r.h);
            for handle in frame.catcher.planes {
                let plane = cx.draw.planes.get(handle.0).context("plane handle was never uploaded")?;
                pass.set_vertex_buffer(0, plane.vertex_buffer.slice(..));
                pass.set_index_buffer(plane.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..plane.count, 0, 0..1);
            }
        }
        Ok(())
    }
}
