//! The per-frame render targets, created once per image size, and their views.

use super::pipelines::{
    COLOR_FORMAT, COVERAGE_FORMAT, DEPTH_OUT_FORMAT, ID_FORMAT, NOCS_FORMAT, SHADE_FORMAT, SOLO_FORMAT, ZBUFFER_FORMAT,
};
use crate::conventions::MAX_OBJECTS_PER_FRAME;

pub(super) struct Target {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
}

pub(super) struct Targets {
    /// Main pass, one sample at each pixel centre: instance id, NOCS, depth (f32 bits), colour.
    pub id: Target,
    pub nocs: Target,
    pub depth_out: Target,
    pub color: Target,
    pub main_zbuffer: wgpu::TextureView,
    /// The MSAA silhouette (`None` without MSAA: the colour's alpha is the coverage) …
    pub coverage_msaa: Option<wgpu::TextureView>,
    /// … and its resolve (`passes::coverage`): 8-bit coverage, 4 pixels a u32, rows
    /// `coverage_row` bytes apart as the readback lays them out.
    pub coverage: Option<wgpu::Buffer>,
    pub coverage_row: u32,
    /// On GL, the render pass's own resolve instead (see `passes::coverage`).
    pub coverage_resolved: Option<Target>,
    pub width: u32,
    /// Shadow catcher: how much the objects darken the background.
    pub shade: Target,
    /// One layer per object: its silhouette drawn alone (visibility's denominator).
    pub solo_array: wgpu::TextureView,
    pub solo_layers: Vec<wgpu::TextureView>,
}

impl Targets {
    /// `compute_resolve`: the coverage is resolved by `passes::coverage`'s compute pass (not
    /// on GL, where the multisampled target stays a plain attachment).
    pub(super) fn new(device: &wgpu::Device, width: u32, height: u32, msaa: u32, compute_resolve: bool) -> Targets {
        let size = wgpu::Extent3d { width, height, depth_or_array_layers: 1 };
        let make = |label: &str, format, samples: u32, usage: wgpu::TextureUsages, layers: u32| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { depth_or_array_layers: layers, ..size },
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let rt = wgpu::TextureUsages::RENDER_ATTACHMENT;
        // Read back, and read by the composite pass.
        let rt_copy = rt | wgpu::TextureUsages::COPY_SRC | wgpu::TextureUsages::TEXTURE_BINDING;
        let target = |label: &str, format| {
            let texture = make(label, format, 1, rt_copy, 1);
            Target { view: texture.create_view(&Default::default()), texture }
        };
        let solo = make("solo", SOLO_FORMAT, 1, rt | wgpu::TextureUsages::TEXTURE_BINDING, MAX_OBJECTS_PER_FRAME as u32);
        let solo_layers = (0..MAX_OBJECTS_PER_FRAME as u32)
            .map(|layer| {
                solo.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: layer,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        Targets {
            id: target("id", ID_FORMAT),
            nocs: target("nocs", NOCS_FORMAT),
            depth_out: target("depth", DEPTH_OUT_FORMAT),
            color: target("color", COLOR_FORMAT),
            main_zbuffer: make("main z", ZBUFFER_FORMAT, 1, rt, 1).create_view(&Default::default()),
            coverage_msaa: (msaa > 1).then(|| {
                let usage = if compute_resolve { rt | wgpu::TextureUsages::TEXTURE_BINDING } else { rt };
                make("coverage msaa", COVERAGE_FORMAT, msaa, usage, 1).create_view(&Default::default())
            }),
            coverage: (msaa > 1 && compute_resolve).then(|| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("coverage"),
                    size: padded_row(width, 1) as u64 * height as u64,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            }),
            coverage_row: padded_row(width, 1),
            coverage_resolved: (msaa > 1 && !compute_resolve).then(|| target("coverage", COVERAGE_FORMAT)),
            width,
            shade: target("shade", SHADE_FORMAT),
            solo_array: solo
                .create_view(&wgpu::TextureViewDescriptor { dimension: Some(wgpu::TextureViewDimension::D2Array), ..Default::default() }),
            solo_layers,
        }
    }
}

/// Bytes per row of a `width`-pixel image in a buffer, padded to wgpu's copy alignment.
pub(super) fn padded_row(width: u32, bytes_per_pixel: u32) -> u32 {
    (width * bytes_per_pixel).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// A colour attachment cleared to `clear` at the start of its pass.
pub(super) fn cleared(view: &wgpu::TextureView, clear: wgpu::Color) -> Option<wgpu::RenderPassColorAttachment<'_>> {
    Some(wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations { load: wgpu::LoadOp::Clear(clear), store: wgpu::StoreOp::Store },
    })
}
