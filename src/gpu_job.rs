//! A job on the GPU, the step between the plan and the renderer: one renderer per frame size;
//! meshes uploaded when a frame first draws them and freed, least recently used first, when
//! the uploaded ones would pass `render.mesh_memory_mb` (a catalog of hundreds of scans
//! starts at once and stays within it); each scene's planes and environment map uploaded the
//! first time a frame needs them; a frame's spec turned into the renderer's request. A mesh
//! on the GPU keeps its CPU side (the catalog's copy) for as long as it stays there.

use crate::assets::MeshAsset;
use crate::plan::{FrameSpec, Job};
use crate::products::background::Background;
use crate::render::{AdapterReport, CompositeRequest, DrawInstance, FrameEffects};
use crate::render::{
    EnvironmentHandle, FrameRequest, GpuContext, HoldoutHandle, MeshHandle, PlaneHandle, RenderOutput, Renderer, ShadowCatcher, Ticket,
};
use anyhow::Result;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

/// A renderer for frames of one size, with the meshes, planes and maps frames have needed.
pub(crate) struct PreparedRenderer {
    pub renderer: Renderer,
    meshes: ResidentMeshes,
    /// By scene.
    planes: HashMap<usize, Vec<PlaneHandle>>,
    /// By scene: its real objects.
    holdouts: HashMap<usize, Vec<HoldoutHandle>>,
    /// By map file: scenes lit by the same map share one upload.
    environments: HashMap<PathBuf, EnvironmentHandle>,
}

/// The job's meshes that are on the GPU now, by job mesh index, within a memory budget.
struct ResidentMeshes {
    uploaded: HashMap<usize, Resident>,
    budget: u64,
    /// Counts frames, for least recently used.
    clock: u64,
    /// Upload warnings printed so far (each once, however often its mesh is uploaded).
    warned: std::collections::HashSet<String>,
    pub stats: UploadStats,
}

struct Resident {
    handle: MeshHandle,
    /// Its CPU side (materials, textures, geometry to upload again).
    mesh: Arc<MeshAsset>,
    /// The materials uploaded with it (sorted): those of the variants drawn so far.
    materials: Vec<usize>,
    bytes: u64,
    last_used: u64,
}

/// How the mesh budget was used over a run.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct UploadStats {
    pub uploads: usize,
    pub evictions: usize,
    /// Materials added to a resident mesh for a variant not drawn before.
    pub for_variants: usize,
    pub peak_bytes: u64,
}

impl ResidentMeshes {
    fn used(&self) -> u64 {
        self.uploaded.values().map(|r| r.bytes).sum()
    }

    /// Job mesh `m`: the resident copy, else the catalog's (loaded now if it holds none).
    fn asset(&self, job: &Job, m: usize) -> Result<Arc<MeshAsset>> {
        match self.uploaded.get(&m) {
            Some(r) => Ok(Arc::clone(&r.mesh)),
            None => job.catalog.mesh(m),
        }
    }

    /// The handles of `wanted` (job mesh index, the mesh, the materials its instances draw),
    /// uploading those that are not on the GPU and adding the materials those that are lack,
    /// after freeing the least recently used others while the budget would be passed.
    fn handles(&mut self, renderer: &mut Renderer, wanted: &[Wanted]) -> HashMap<usize, MeshHandle> {
        self.clock += 1;
        for (m, mesh, materials) in wanted {
            let m = *m;
            let have = self.uploaded.get(&m).map(|r| r.materials.clone());
            if let Some(r) = self.uploaded.get_mut(&m) {
                r.last_used = self.clock;
                if materials.iter().all(|x| r.materials.contains(x)) {
                    continue;
                }
            }
            let mut union: Vec<usize> = materials.iter().chain(have.iter().flatten()).copied().collect();
            union.sort_unstable();
            union.dedup();
            let extra = mesh.gpu_bytes(&union) - have.as_ref().map_or(0, |h| mesh.gpu_bytes(h));
            while self.used() + extra > self.budget {
                let Some((&lru, _)) =
                    self.uploaded.iter().filter(|(k, _)| !wanted.iter().any(|(w, ..)| w == *k)).min_by_key(|(k, r)| (r.last_used, **k))
                else {
                    break; // this frame's own meshes stay, even past the budget
                };
                let gone = self.uploaded.remove(&lru).expect("present");
                renderer.remove_mesh(gone.handle);
                self.stats.evictions += 1;
            }
            let up = match self.uploaded.get_mut(&m) {
                // A variant not drawn before: its materials join the upload.
                Some(r) => {
                    let up = renderer.add_materials(r.handle, mesh, &union);
                    (r.materials, r.bytes) = (union, r.bytes + up.bytes);
                    self.stats.for_variants += 1;
                    up
                }
                None => {
                    let up = renderer.add_mesh(mesh, &union);
                    let resident =
                        Resident { handle: up.handle, mesh: Arc::clone(mesh), materials: union, bytes: up.bytes, last_used: self.clock };
                    self.uploaded.insert(m, resident);
                    self.stats.uploads += 1;
                    up
                }
            };
            for w in up.warnings {
                if !self.warned.contains(&w) {
                    eprintln!("warning: {w}");
                    self.warned.insert(w);
                }
            }
            self.stats.peak_bytes = self.stats.peak_bytes.max(self.used());
        }
        wanted.iter().map(|(m, ..)| (*m, self.uploaded[m].handle)).collect()
    }
}

/// A mesh a frame draws: its job index, the mesh, the materials its instances draw.
type Wanted = (usize, Arc<MeshAsset>, Vec<usize>);

impl PreparedRenderer {
    pub(crate) fn new(ctx: GpuContext, job: &Job, width: u32, height: u32) -> Result<Self> {
        // As the manifest says (`compositing`): one answer for the whole job.
        let gpu_compositing = compositing_on_cpu(&ctx, job, &frame_sizes(job)).is_none();
        let renderer = Renderer::new(ctx, width, height, job.config.render.msaa, job.config.lighting.shadows.map_size, gpu_compositing)?;
        let meshes = ResidentMeshes {
            uploaded: HashMap::new(),
            budget: job.config.render.mesh_memory_mb.saturating_mul(1 << 20),
            clock: 0,
            warned: Default::default(),
            stats: UploadStats::default(),
        };
        Ok(PreparedRenderer { renderer, meshes, planes: HashMap::new(), holdouts: HashMap::new(), environments: HashMap::new() })
    }

    /// Mesh uploads, evictions and the most GPU memory meshes held at once, so far.
    pub(crate) fn upload_stats(&self) -> UploadStats {
        self.meshes.stats
    }

    /// Renders a frame; with its `background`, composited on the GPU where the renderer can.
    pub(crate) fn render(&mut self, job: &Job, spec: &FrameSpec, background: Option<&Background>) -> Result<RenderOutput> {
        let ticket = self.submit(job, spec, background)?;
        self.renderer.collect(ticket)
    }

    pub(crate) fn submit(&mut self, job: &Job, spec: &FrameSpec, background: Option<&Background>) -> Result<Ticket> {
        let mut meshes: Vec<usize> = spec.instances.iter().map(|i| i.mesh).collect();
        meshes.sort_unstable();
        meshes.dedup();
        let wanted: Vec<Wanted> = meshes
            .into_iter()
            .map(|m| {
                let mesh = self.meshes.asset(job, m)?;
                let materials = mesh.materials_drawn(spec.instances.iter().filter(|i| i.mesh == m).map(|i| i.variant));
                Ok((m, mesh, materials))
            })
            .collect::<Result<_>>()?;
        let handles = self.meshes.handles(&mut self.renderer, &wanted);
        let instances: Vec<DrawInstance> = spec
            .instances
            .iter()
            .map(|i| DrawInstance {
                mesh: handles[&i.mesh],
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
        let holdouts = self.holdouts_of(job, scene_index);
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
            lod_max_error_px: job.config.render.lod_max_error_px,
            holdouts: &holdouts,
            composite: background.filter(|_| self.renderer.gpu_compositing()).map(|bg| CompositeRequest {
                background: bg.image.as_raw(),
                effects: spec.camera.as_ref().map(|c| FrameEffects::of(&c.draw, bg.noise_sigma, c.noise_key)),
            }),
        })
    }

    /// The scene's real objects, uploaded on first use.
    fn holdouts_of(&mut self, job: &Job, scene_index: usize) -> Vec<HoldoutHandle> {
        if let Some(h) = self.holdouts.get(&scene_index) {
            return h.clone();
        }
        let uploaded: Vec<HoldoutHandle> = job.scenes[scene_index]
            .obstacles
            .iter()
            .map(|o| {
                let (corners, triangles) = o.mesh();
                self.renderer.add_holdout(&corners, &triangles)
            })
            .collect();
        self.holdouts.insert(scene_index, uploaded.clone());
        uploaded
    }

    /// The scene's horizontal planes, uploaded on first use.
    fn planes_of(&mut self, job: &Job, scene_index: usize) -> Vec<PlaneHandle> {
        if let Some(p) = self.planes.get(&scene_index) {
            return p.clone();
        }
        let scene = &job.scenes[scene_index];
        let uploaded: Vec<PlaneHandle> = scene
            .horizontal_planes()
            .map(|p| {
                let (corners, triangles) = p.mesh();
                self.renderer.add_plane(&corners, p.normal(), &triangles)
            })
            .collect();
        self.planes.insert(scene_index, uploaded.clone());
        uploaded
    }
}

/// One prepared renderer per frame size, made when a frame of that size first comes.
pub(crate) struct Renderers {
    by_size: Vec<((u32, u32), PreparedRenderer)>,
    /// The context opened up front (to report the adapter), for the first renderer.
    spare: Option<GpuContext>,
    backend: crate::config::BackendChoice,
    pub adapter: AdapterReport,
    /// Renderers made from now on time their passes (`Renderer::time_passes`).
    pub time_passes: bool,
}

impl Renderers {
    /// The job's renderers, the first on `ctx`; the adapter's report says where frames are
    /// composited.
    pub(crate) fn new(ctx: GpuContext, job: &Job) -> Renderers {
        let mut adapter = ctx.adapter.clone();
        adapter.compositing = compositing(&ctx, job);
        Renderers { adapter, by_size: Vec::new(), spare: Some(ctx), backend: job.config.render.backend, time_passes: false }
    }

    /// The index of the renderer for `size` frames, made now if needed.
    pub(crate) fn slot(&mut self, job: &Job, size: (u32, u32)) -> Result<usize> {
        if let Some(i) = self.by_size.iter().position(|(s, _)| *s == size) {
            return Ok(i);
        }
        let ctx = match self.spare.take() {
            Some(c) => c,
            None => GpuContext::new(self.backend)?,
        };
        let mut prepared = PreparedRenderer::new(ctx, job, size.0, size.1)?;
        if self.time_passes {
            prepared.renderer.time_passes();
        }
        self.by_size.push((size, prepared));
        Ok(self.by_size.len() - 1)
    }

    /// Mesh uploads over every renderer (the peak: the largest of any one).
    pub(crate) fn upload_stats(&self) -> UploadStats {
        self.by_size.iter().map(|(_, r)| r.upload_stats()).fold(UploadStats::default(), |a, b| UploadStats {
            uploads: a.uploads + b.uploads,
            evictions: a.evictions + b.evictions,
            for_variants: a.for_variants + b.for_variants,
            peak_bytes: a.peak_bytes.max(b.peak_bytes),
        })
    }

    pub(crate) fn get(&mut self, slot: usize) -> &mut PreparedRenderer {
        &mut self.by_size[slot].1
    }
}

/// Where the job's frames are composited, as the manifest says it: "gpu", or "cpu" and why.
fn compositing(ctx: &GpuContext, job: &Job) -> String {
    match compositing_on_cpu(ctx, job, &frame_sizes(job)) {
        None => "gpu".into(),
        Some(why) => format!("cpu ({why})"),
    }
}

/// The sizes of the job's frames, each once.
fn frame_sizes(job: &Job) -> Vec<(u32, u32)> {
    let mut sizes: Vec<(u32, u32)> = job.scenes.iter().map(|s| (s.width, s.height)).collect();
    sizes.sort_unstable();
    sizes.dedup();
    sizes
}

/// Why frames of `sizes` are composited on the CPU (`render.compositing`), or `None` for the GPU.
fn compositing_on_cpu(ctx: &GpuContext, job: &Job, sizes: &[(u32, u32)]) -> Option<String> {
    use crate::config::Compositing;
    match job.config.render.compositing {
        Compositing::Cpu => return Some("render.compositing = \"cpu\"".into()),
        Compositing::Auto if ctx.software => {
            return Some("render.compositing = \"auto\" on a software rasterizer, where the CPU path is faster".into())
        }
        Compositing::Auto | Compositing::Gpu => {}
    }
    let why = crate::render::cannot_composite(ctx, sizes)?;
    Some(format!("the adapter cannot composite on the GPU: {why}"))
}

/// Visibility with a planted occlusion: one shoe placed right in front of another along the
/// camera's view must leave the far one partly hidden (visibility < 1) and the near one whole.
#[cfg(test)]
mod tests {
    use super::PreparedRenderer;
    use crate::config::Config;
    use crate::plan::placement::{lying_box, Lying, PlacedObject};
    use crate::plan::{load, FrameRef, Job, SequencePlan};
    use crate::products::labels::frame_labels;
    use crate::products::FrameContext;
    use crate::render::GpuContext;
    use glam::{DVec2, DVec3};

    #[test]
    fn an_occluded_object_has_visibility_below_one() {
        let config = Config::bundled();
        let load::Inputs { scenes, catalog, .. } = load::inputs(&config, None).unwrap();
        let scene = &scenes[0];
        let plane = &scene.planes[0];
        let frame = &scene.frames[0];
        let eye = frame.world_from_camera.transform_point3(DVec3::ZERO);
        let centre_ray = frame
            .world_from_camera
            .transform_vector3(frame.intrinsics.ray(DVec2::new(scene.width as f64 / 2.0, scene.height as f64 / 2.0)));
        let far_xz = plane.intersect_ray(eye, centre_ray).expect("the camera sees the floor");
        let plane_from_world = plane.world_from_plane.inverse();
        let eye_xz = plane_from_world.transform_point3(eye);
        let away = (far_xz - DVec2::new(eye_xz.x, eye_xz.z)).normalize();
        let near_xz = far_xz - away * 0.12;
        // The near shoe stands on a raised stand (a copy of the floor 6 cm up), so that it hides
        // the lower part of the far one whatever the camera's elevation.
        let mut stand = plane.clone();
        stand.world_from_plane = glam::DMat4::from_translation(DVec3::new(0.0, 0.06, 0.0)) * plane.world_from_plane;
        // Broadside to the camera: the shoe's +z across the view direction.
        let yaw = (-away.y).atan2(away.x);
        let size = catalog.meshes[0].box_size;
        let object = |id: u16, xz: DVec2, on: &crate::scene::Plane| PlacedObject {
            id,
            mesh: 0,
            variant: None,
            plane: 0,
            scale: 1.0,
            lying: Lying::Upright,
            plane_xz: xz,
            world_box: lying_box(on, xz, yaw, size, &Lying::Upright),
            pair: None,
        };
        let objects = vec![object(1, near_xz, &stand), object(2, far_xz, plane)];
        let materials = vec![Default::default(); objects.len()];
        let plan = SequencePlan {
            unit: 0,
            scene: 0,
            sequence: 0,
            name: "occlusion".into(),
            frames: vec![0],
            objects,
            materials,
            warnings: vec![],
            camera_distance_m: [0.2, 3.0],
        };
        let job = Job {
            config: config.clone(),
            scenes: scenes.clone(),
            catalog,
            sequences: vec![plan],
            environments: vec![None],
            warnings: vec![],
            environment_warnings: vec![],
            placement_ms: 0.0,
        };
        let ctx = GpuContext::new(config.render.backend).unwrap();
        let mut renderer = PreparedRenderer::new(ctx, &job, scene.width, scene.height).unwrap();
        let frame = FrameRef { sequence: 0, index: 0, scene_frame: 0 };
        let spec = job.frame_spec(frame);
        let out = renderer.render(&job, &spec, None).unwrap();
        let labels = frame_labels(&FrameContext::of(&job, frame), &spec, &out, String::new());
        assert_eq!(labels.objects.len(), 2);
        let near = &labels.objects[0];
        let far = &labels.objects[1];
        assert_eq!(near.visibility, 1.0, "nothing stands in front of the near shoe");
        assert!(far.visibility < 0.95 && far.visibility > 0.05, "far shoe visibility {}", far.visibility);
        // The denominator is the far shoe's own unoccluded coverage: more than what is visible.
        let solo = |id: u16| out.objects.iter().find(|o| o.id == id).unwrap().solo_pixels;
        assert!(solo(2).unwrap() > far.pixels);
        assert_eq!(solo(1), Some(near.pixels));
    }
}
