//! A job on the GPU, the step between the plan and the renderer: one renderer per frame size
//! with the job's meshes uploaded, each scene's planes and environment map uploaded the first
//! time a frame needs them, and a frame's spec turned into the renderer's request.

use crate::plan::{FrameSpec, Job};
use crate::render::{AdapterReport, DrawInstance};
use crate::render::{EnvironmentHandle, FrameRequest, GpuContext, MeshHandle, PlaneHandle, RenderOutput, Renderer, ShadowCatcher, Ticket};
use anyhow::Result;
use std::collections::HashMap;
use std::path::PathBuf;

/// A renderer with the job's meshes uploaded, for frames of one size.
pub struct PreparedRenderer {
    pub renderer: Renderer,
    meshes: Vec<MeshHandle>,
    /// By scene.
    planes: HashMap<usize, Vec<PlaneHandle>>,
    /// By map file: scenes lit by the same map share one upload.
    environments: HashMap<PathBuf, EnvironmentHandle>,
}

impl PreparedRenderer {
    pub fn new(ctx: GpuContext, job: &Job, width: u32, height: u32) -> Result<Self> {
        let mut renderer = Renderer::new(ctx, width, height, job.config.render.msaa, job.config.lighting.shadows.map_size)?;
        let meshes = job.meshes.iter().map(|m| renderer.add_mesh(m)).collect();
        Ok(PreparedRenderer { renderer, meshes, planes: HashMap::new(), environments: HashMap::new() })
    }

    pub fn render(&mut self, job: &Job, spec: &FrameSpec) -> Result<RenderOutput> {
        let ticket = self.submit(job, spec)?;
        self.renderer.collect(ticket)
    }

    pub fn submit(&mut self, job: &Job, spec: &FrameSpec) -> Result<Ticket> {
        let instances: Vec<DrawInstance> = spec
            .instances
            .iter()
            .map(|i| DrawInstance {
                mesh: self.meshes[i.mesh],
                variant: i.variant,
                world_from_object: i.world_from_object,
                id: i.id,
                material: i.material,
            })
            .collect();
        let environment = spec.environment.as_ref().map(|e| {
            let renderer = &mut self.renderer;
            *self.environments.entry(e.env.path.clone()).or_insert_with(|| renderer.add_environment(&e.env.mip_chain(1.0)))
        });
        let scene_index = job.sequences[spec.frame.sequence].scene;
        let planes = self.planes_of(job, scene_index);
        let shadow_catcher = spec.catcher.as_ref().map(|c| ShadowCatcher {
            planes: &planes,
            contact_strength: c.contact_strength,
            contact_radius: c.contact_radius,
            support: c.support.clone(),
            ambient: c.ambient,
            sun: c.sun,
        });
        self.renderer.submit(&FrameRequest {
            intrinsics: spec.intrinsics,
            world_from_camera: spec.world_from_camera,
            lighting: spec.lighting,
            instances: &instances,
            environment,
            shadow_catcher,
        })
    }

    /// The scene's horizontal planes, uploaded on first use.
    fn planes_of(&mut self, job: &Job, scene_index: usize) -> Vec<PlaneHandle> {
        if let Some(p) = self.planes.get(&scene_index) {
            return p.clone();
        }
        let scene = &job.scenes[scene_index];
        let uploaded: Vec<PlaneHandle> =
            scene.horizontal_planes().map(|p| self.renderer.add_plane(&p.world_polygon(), p.normal(), &p.triangles())).collect();
        self.planes.insert(scene_index, uploaded.clone());
        uploaded
    }
}

/// One prepared renderer per frame size, made when a frame of that size first comes.
pub struct Renderers {
    by_size: Vec<((u32, u32), PreparedRenderer)>,
    /// The context opened up front (to report the adapter), for the first renderer.
    spare: Option<GpuContext>,
    backends: wgpu::Backends,
    pub adapter: AdapterReport,
}

impl Renderers {
    pub fn new(ctx: GpuContext, backends: wgpu::Backends) -> Renderers {
        Renderers { adapter: ctx.adapter.clone(), by_size: Vec::new(), spare: Some(ctx), backends }
    }

    /// The index of the renderer for `size` frames, made now if needed.
    pub fn slot(&mut self, job: &Job, size: (u32, u32)) -> Result<usize> {
        if let Some(i) = self.by_size.iter().position(|(s, _)| *s == size) {
            return Ok(i);
        }
        let ctx = match self.spare.take() {
            Some(c) => c,
            None => GpuContext::new(self.backends)?,
        };
        self.by_size.push((size, PreparedRenderer::new(ctx, job, size.0, size.1)?));
        Ok(self.by_size.len() - 1)
    }

    pub fn get(&mut self, slot: usize) -> &mut PreparedRenderer {
        &mut self.by_size[slot].1
    }
}
