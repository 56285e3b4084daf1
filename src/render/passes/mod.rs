//! One module per pass, each building its pipelines once and recording itself into a frame
//! with a [`PassContext`] and its own input. [`Pass`] is the order a frame records them in:
//! the one list the timestamps, `bench`'s names and the docs follow.

pub(super) mod catcher;
pub(super) mod composite;
pub(super) mod coverage;
mod jobs;
pub(super) mod main_pass;
pub(super) mod shadow;
pub(super) mod visibility;

use super::pipelines::Pipelines;
use super::request::DrawInstance;
use super::targets::Targets;
use super::uploads::{GpuMeshes, GpuPlane};
pub(super) use jobs::JobBuffer;

/// The stages of a frame on the GPU, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Pass {
    /// The objects' depth from the directional light (when shadows are on and the casters moved).
    Shadow,
    /// One sample at pixel centres: instance id, NOCS, depth and the shaded colour.
    Main,
    /// How much the objects darken the scene's planes (their shadow and contact occlusion).
    Catcher,
    /// MSAA: the silhouette's anti-aliasing weight of the colour.
    Coverage,
    /// Solo silhouettes of the objects others may hide, and their pixel counts.
    Visibility,
    /// The frame's RGB: the background shaded, the objects composited with the camera
    /// effects (where the renderer composites; else the CPU does, after the readback).
    Composite,
    /// One copy of every target into a staging buffer.
    Readback,
}

impl Pass {
    pub(crate) const ALL: [Pass; 7] =
        [Pass::Shadow, Pass::Main, Pass::Catcher, Pass::Coverage, Pass::Visibility, Pass::Composite, Pass::Readback];

    /// Its name in `bench`'s report.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Pass::Shadow => "shadow",
            Pass::Main => "main",
            Pass::Catcher => "catcher",
            Pass::Coverage => "coverage",
            Pass::Visibility => "visibility",
            Pass::Composite => "composite",
            Pass::Readback => "readback copies",
        }
    }
}

/// What a pass draws: the frame's objects, with the camera bind group of its environment,
/// and the scene planes uploaded so far.
pub(super) struct DrawList<'a> {
    pub camera_group: &'a wgpu::BindGroup,
    pub meshes: &'a GpuMeshes,
    pub planes: &'a [GpuPlane],
    pub instances: &'a [DrawInstance],
    /// Per instance: the level of detail every pass draws it at (`GpuMesh::levels`).
    pub levels: &'a [usize],
    /// The scene's real objects, drawn by the main pass only.
    pub holdouts: &'a [&'a GpuPlane],
}

/// What every pass records with: the frame's encoder and queue, the renderer's shared
/// pipelines state and targets, and the objects to draw.
pub(super) struct PassContext<'a> {
    pub encoder: &'a mut wgpu::CommandEncoder,
    pub queue: &'a wgpu::Queue,
    pub pipelines: &'a Pipelines,
    pub targets: &'a Targets,
    pub draw: DrawList<'a>,
}

/// Draws the list's instances (or only instance `only`) with `pipelines` ([culled,
/// double-sided]), each primitive with its material (or its variant's).
pub(super) fn draw_meshes(
    pass: &mut wgpu::RenderPass,
    shared: &Pipelines,
    list: &DrawList,
    pipelines: &[wgpu::RenderPipeline; 2],
    only: Option<usize>,
) {
    pass.set_bind_group(0, list.camera_group, &[]);
    for (i, inst) in list.instances.iter().enumerate() {
        if only.is_some_and(|o| o != i) {
            continue;
        }
        let mesh = list.meshes.get(inst.mesh.0);
        pass.set_bind_group(1, &shared.instance_bind_group, &[Pipelines::instance_offset(i)]);
        pass.set_vertex_buffer(0, mesh.vertex_buffer.slice(..));
        pass.set_index_buffer(mesh.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
        for r in &mesh.levels[list.levels[i]].ranges {
            let m = crate::assets::material_for(r.material, &r.variant_materials, inst.variant);
            let material = mesh.materials[m].as_ref().expect("the materials of the drawn variants are uploaded with the mesh");
            pass.set_pipeline(&pipelines[r.double_sided as usize]);
            pass.set_bind_group(2, material, &[]);
            pass.draw_indexed(r.first..r.first + r.count, 0, 0..1);
        }
    }
}

/// A render pass with `colors` and no depth (the label, the attachments; nothing timed).
pub(super) fn color_pass<'e>(
    encoder: &'e mut wgpu::CommandEncoder,
    label: &str,
    colors: &[Option<wgpu::RenderPassColorAttachment>],
) -> wgpu::RenderPass<'e> {
    encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: colors,
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}
