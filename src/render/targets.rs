//! The per-frame render targets, created once per image size, and their views.

use super::shared::{COLOR_FORMAT, COVERAGE_FORMAT, DEPTH_OUT_FORMAT, ID_FORMAT, NOCS_FORMAT, SHADE_FORMAT, SOLO_FORMAT, ZBUFFER_FORMAT};
use crate::conventions::MAX_OBJECTS_PER_FRAME;

pub struct Target {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
}

pub struct Targets {
    /// Main pass, one sample at each pixel centre: instance id, NOCS, depth (f32 bits), colour.
    pub id: Target,
    pub nocs: Target,
    pub depth_out: Target,
    pub color: Target,
    pub main_zbuffer: wgpu::TextureView,
    /// The MSAA silhouette (`None` without MSAA: the colour's alpha is the coverage) …
    pub coverage_msaa: Option<wgpu::TextureView>,
    /// … and its resolve.
    pub coverage: Target,
    /// Shadow catcher: how much the objects darken the background.
    pub shade: Target,
    /// One layer per object: its silhouette drawn alone (visibility's denominator).
    pub solo_array: wgpu::TextureView,
    pub solo_layers: Vec<wgpu::TextureView>,
}

impl Targets {
    pub fn new(device: &wgpu::Device, width: u32, height: u32, msaa: u32) -> Targets {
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
        let rt_copy = rt | wgpu::TextureUsages::COPY_SRC;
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
            coverage_msaa: (msaa > 1).then(|| make("coverage msaa", COVERAGE_FORMAT, msaa, rt, 1).create_view(&Default::default())),
            coverage: target("coverage", COVERAGE_FORMAT),
            shade: target("shade", SHADE_FORMAT),
            solo_array: solo
                .create_view(&wgpu::TextureViewDescriptor { dimension: Some(wgpu::TextureViewDimension::D2Array), ..Default::default() }),
            solo_layers,
        }
    }
}

/// A colour attachment cleared to `clear` at the start of its pass.
pub fn cleared(view: &wgpu::TextureView, clear: wgpu::Color) -> Option<wgpu::RenderPassColorAttachment<'_>> {
    Some(wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations { load: wgpu::LoadOp::Clear(clear), store: wgpu::StoreOp::Store },
    })
}
