//! One module per pass, in the order a frame records them: shadow map, main (labels and
//! colour), plane shadow catcher, MSAA coverage, visibility (solo silhouettes and their
//! pixel counts). Each builds its pipelines once and records itself into a frame's encoder.

pub mod catcher;
pub mod coverage;
pub mod main_pass;
pub mod shadow;
pub mod visibility;

use super::request::DrawInstance;
use super::shared::Shared;
use super::uploads::GpuMeshes;

/// What a pass draws: the frame's objects, with the camera bind group of its environment.
pub struct DrawList<'a> {
    pub camera_group: &'a wgpu::BindGroup,
    pub meshes: &'a GpuMeshes,
    pub instances: &'a [DrawInstance],
    /// Per instance: the level of detail every pass draws it at (`GpuMesh::levels`).
    pub levels: &'a [usize],
}

/// Draws the list's instances (or only instance `only`) with `pipelines` ([culled,
/// double-sided]), each primitive with its material (or its variant's).
pub fn draw_meshes(
    pass: &mut wgpu::RenderPass,
    shared: &Shared,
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
        pass.set_bind_group(1, &shared.instance_bind_group, &[Shared::instance_offset(i)]);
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
