//! Headless wgpu renderer. Pipelines, targets and staging buffers are built once per image
//! size; meshes, planes and environment maps are uploaded once; each frame only writes
//! uniforms and records its passes, in the order of [`Pass`] (`passes/`), the last one a
//! copy of every target into a staging buffer (`readback`). Where the passes may touch
//! pixels is CPU geometry (`extents`), tested without a GPU. This module is the facade:
//! what a caller uploads, submits and collects.

pub(crate) mod extents;
pub(crate) mod gpu;
mod passes;
mod pipelines;
mod readback;
pub(crate) mod request;
mod targets;
pub(crate) mod timing;
mod uploads;

use crate::assets::MeshAsset;
use crate::conventions::MAX_OBJECTS_PER_FRAME;
use anyhow::{bail, Result};
use extents::{Placed, View};
use glam::Vec3;
pub(crate) use gpu::{AdapterReport, GpuContext};
pub(crate) use passes::Pass;
use passes::{
    catcher::CatcherFrame, catcher::CatcherPass, composite::CompositeFrame, composite::CompositePass, coverage::CoveragePass,
    main_pass::MainPass, shadow::ShadowPass, visibility::Solo, visibility::VisibilityPass,
};
use passes::{DrawList, PassContext};
use pipelines::{EnvironmentBinding, Pipelines};
use readback::{Copies, InFlight, Readback};
use request::HOLDOUT_ID;
pub(crate) use request::{
    CompositeRequest, DrawInstance, EnvironmentHandle, FrameEffects, FrameRequest, HoldoutHandle, MeshHandle, MeshUpload, PlaneHandle,
    RenderOutput, RenderedObject, ShadowCatcher,
};
use std::time::Instant;
use targets::Targets;
use uploads::{GpuEnvironment, GpuMeshes, GpuPlane};

pub(crate) struct Renderer {
    ctx: GpuContext,
    width: u32,
    height: u32,
    shared: Pipelines,
    default_textures: [wgpu::TextureView; 2],
    shadow: ShadowPass,
    main: MainPass,
    catcher: CatcherPass,
    coverage: CoveragePass,
    visibility: VisibilityPass,
    /// `None`: the CPU composites (`render.compositing = "cpu"`, or the adapter cannot).
    composite: Option<CompositePass>,
    targets: Targets,
    readback: Readback,
    timer: Option<timing::PassTimer>,
    meshes: GpuMeshes,
    planes: Vec<GpuPlane>,
    /// Real objects' prisms, with their corners (for their screen rectangles).
    holdouts: Vec<(GpuPlane, Vec<glam::DVec3>)>,
    /// Index 0: none (a black 1×1 map), so every frame binds the same layout.
    environments: Vec<GpuEnvironment>,
}

/// What the CPU works out of a frame before its passes are recorded: each object's screen
/// rectangle and level of detail, the catcher's frame, the shadow map's key, the environment.
struct FrameGeometry<'a> {
    rects: Vec<extents::Rect>,
    /// The holdouts' screen rectangles: the objects they overlap may be hidden.
    holdout_rects: Vec<extents::Rect>,
    levels: Vec<usize>,
    catcher: Option<CatcherFrame<'a>>,
    shadow: Option<passes::shadow::ShadowKey>,
    env: usize,
}

/// A submitted frame, to hand to [`Renderer::collect`].
pub(crate) struct Ticket {
    in_flight: InFlight,
    ids: Vec<u16>,
    triangles: Vec<u32>,
    needs_solo: Vec<bool>,
    mesh_bounds: Vec<Option<[f64; 4]>>,
    /// Holdouts were drawn: their pixels are turned back into background.
    holdouts: bool,
    submit_ms: f64,
}

impl Renderer {
    /// Builds pipelines and targets for `width × height` frames with `msaa` colour samples (1 or 4)
    /// and a `shadow_map_size`² shadow map; with the composite pass when `gpu_compositing`
    /// (the caller asks [`cannot_composite`] first).
    pub(crate) fn new(
        ctx: GpuContext,
        width: u32,
        height: u32,
        msaa: u32,
        shadow_map_size: u32,
        gpu_compositing: bool,
    ) -> Result<Renderer> {
        if width == 0 || height == 0 {
            bail!("cannot render a {width}×{height} image");
        }
        if !matches!(msaa, 1 | 4) {
            bail!("render.msaa must be 1 or 4, got {msaa}");
        }
        let max = ctx.device.limits().max_texture_dimension_2d;
        if width > max || height > max {
            bail!("{width}×{height} exceeds the adapter's texture limit {max}");
        }
        let device = &ctx.device;
        // An adapter that lacks a format or feature the pipelines need fails here, with its
        // name, rather than panicking later.
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let shared = Pipelines::new(device, shadow_map_size);
        // The coverage resolve in a compute pass within the objects' rectangles, except on GL (`passes::coverage`).
        let targets = Targets::new(device, width, height, msaa, ctx.backend != wgpu::Backend::Gl);
        let (shadow, main, catcher) = (ShadowPass::new(device, &shared), MainPass::new(device, &shared), CatcherPass::new(device, &shared));
        let (coverage, visibility) = (CoveragePass::new(device, &shared, &targets, msaa), VisibilityPass::new(device, &shared, &targets));
        let readback = Readback::new(device, width, height);
        let composite = gpu_compositing.then(|| CompositePass::new(device, &ctx.queue, &targets, width, height));
        let default_textures = uploads::default_textures(&ctx);
        let none = uploads::upload_environment(&ctx, &shared, &uploads::no_environment());
        if let Some(e) = pollster::block_on(scope.pop()) {
            bail!("GPU adapter {} ({}) cannot build arsynth's pipelines: {e}", ctx.adapter.name, ctx.adapter.backend);
        }
        let (meshes, planes, holdouts, environments) = (GpuMeshes::default(), Vec::new(), Vec::new(), vec![none]);
        Ok(Renderer {
            ctx,
            width,
            height,
            shared,
            default_textures,
            shadow,
            main,
            catcher,
            coverage,
            visibility,
            composite,
            targets,
            readback,
            timer: None,
            meshes,
            planes,
            holdouts,
            environments,
        })
    }

    /// Whether this renderer composites frames on the GPU (given [`FrameRequest::composite`]).
    pub(crate) fn gpu_compositing(&self) -> bool {
        self.composite.is_some()
    }

    /// Writes timestamps between the passes from now on, where the adapter can (`bench`'s
    /// per-pass times); returns whether it can. Off unless asked: lavapipe finishes every
    /// pass before a timestamp, which costs 2–4 % of a frame.
    pub(crate) fn time_passes(&mut self) -> bool {
        self.timer = timing::PassTimer::new(&self.ctx.device, &self.ctx.queue);
        self.timer.is_some()
    }

    /// Uploads a mesh: vertices, indices, and `materials` (`MeshAsset::materials_drawn` of the
    /// variants it will be drawn with) with their textures, decoded now, with mipmaps.
    pub(crate) fn add_mesh(&mut self, mesh: &MeshAsset, materials: &[usize]) -> MeshUpload {
        let (gpu, warnings) = uploads::upload_mesh(&self.ctx, &self.shared, &self.default_textures, mesh, materials);
        let bytes = gpu.bytes;
        MeshUpload { handle: MeshHandle(self.meshes.insert(gpu)), bytes, warnings }
    }

    /// Adds `materials` (with the textures they sample) to an uploaded mesh that lacks them:
    /// a variant drawn for the first time. `bytes` is what they added.
    pub(crate) fn add_materials(&mut self, handle: MeshHandle, mesh: &MeshAsset, materials: &[usize]) -> MeshUpload {
        let gpu = self.meshes.get_mut(handle.0);
        let before = gpu.bytes;
        let warnings = uploads::add_materials(&self.ctx, &self.shared, &self.default_textures, gpu, mesh, materials);
        MeshUpload { handle, bytes: gpu.bytes - before, warnings }
    }

    /// Frees an uploaded mesh; its handle is invalid afterwards.
    pub(crate) fn remove_mesh(&mut self, handle: MeshHandle) {
        self.meshes.remove(handle.0);
    }

    /// Uploads a plane for the shadow-catcher pass: a triangulated polygon in world
    /// coordinates with its unit normal.
    pub(crate) fn add_plane(&mut self, positions: &[glam::DVec3], normal: glam::DVec3, triangles: &[[u32; 3]]) -> PlaneHandle {
        self.planes.push(uploads::upload_plane(&self.ctx, positions, normal, triangles));
        PlaneHandle(self.planes.len() - 1)
    }

    /// Uploads a real object of the scene (a closed triangle mesh in world coordinates) that
    /// hides what stands behind it: [`FrameRequest::holdouts`].
    pub(crate) fn add_holdout(&mut self, positions: &[glam::DVec3], triangles: &[[u32; 3]]) -> HoldoutHandle {
        self.holdouts.push((uploads::upload_plane(&self.ctx, positions, glam::DVec3::Y, triangles), positions.to_vec()));
        HoldoutHandle(self.holdouts.len() - 1)
    }

    /// Uploads an environment map (RGBA half mip chain, level 0 first) for
    /// [`FrameRequest::environment`].
    pub(crate) fn add_environment(&mut self, levels: &[(u32, u32, Vec<half::f16>)]) -> EnvironmentHandle {
        self.environments.push(uploads::upload_environment(&self.ctx, &self.shared, levels));
        EnvironmentHandle(self.environments.len() - 1)
    }

    /// Renders one frame and reads every target back.
    pub(crate) fn render(&mut self, req: &FrameRequest) -> Result<RenderOutput> {
        let ticket = self.submit(req)?;
        self.collect(ticket)
    }

    /// Records and submits one frame; its targets are copied to a staging buffer that
    /// [`Renderer::collect`] reads. At most two frames may be outstanding, collected in order.
    pub(crate) fn submit(&mut self, req: &FrameRequest) -> Result<Ticket> {
        let started = Instant::now();
        self.validate(req)?;
        let view =
            View { intrinsics: req.intrinsics, camera_from_world: req.world_from_camera.inverse(), width: self.width, height: self.height };
        let light_dir = req.lighting.direction.normalize_or(Vec3::NEG_Y);
        let placed: Vec<Placed> = req
            .instances
            .iter()
            .map(|i| Placed { mesh: &self.meshes.get(i.mesh.0).bounds, world_from_object: i.world_from_object })
            .collect();
        let shadow_fit = if req.lighting.shadows { extents::fit_shadow_map(&placed, light_dir, self.shared.shadow_map_size) } else { None };
        let env = req.environment.map_or(0, |e| e.0);
        let binding = EnvironmentBinding { index: env, levels: self.environments[env].levels };
        self.shared.write_camera(&self.ctx.queue, req, &view, light_dir, shadow_fit, &binding);
        let nocs_scales: Vec<f32> = req.instances.iter().map(|i| self.meshes.get(i.mesh.0).inv_diagonal).collect();
        self.shared.write_instances(&self.ctx.queue, req.instances, &nocs_scales);
        let mesh_bounds: Vec<Option<[f64; 4]>> =
            placed.iter().map(|p| p.projected_bounds(&view.camera_from_world, &req.intrinsics)).collect();
        let frame = FrameGeometry {
            rects: mesh_bounds.iter().map(|b| view.screen_rect(*b)).collect(),
            holdout_rects: req.holdouts.iter().map(|h| view.screen_rect(view.projected_points(&self.holdouts[h.0].1))).collect(),
            levels: self.detail_levels(req, &placed, &view),
            catcher: catcher_frame(req, &placed, &view, shadow_fit.map(|f| (f.texel_m, light_dir))),
            shadow: shadow_fit.map(|fit| passes::shadow::ShadowKey {
                fit,
                light_dir,
                casters: req.instances.iter().map(|i| (i.mesh.0, i.world_from_object)).collect(),
            }),
            env,
        };
        let mut encoder = self.ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        let (slot, copies, needs_solo) = self.record_passes(&mut encoder, req, &frame)?;
        let submission = self.ctx.queue.submit([encoder.finish()]);
        let in_flight = self.readback.map(slot, submission, copies);
        let ids = req.instances.iter().map(|i| i.id).collect();
        let triangles = req.instances.iter().zip(&frame.levels).map(|(i, &l)| self.meshes.get(i.mesh.0).triangles_at(l)).collect();
        let holdouts = !req.holdouts.is_empty();
        Ok(Ticket { in_flight, ids, triangles, needs_solo, mesh_bounds, holdouts, submit_ms: started.elapsed().as_secs_f64() * 1e3 })
    }

    /// Records every [`Pass`] of the frame in order, a timestamp after each when timed;
    /// the staging slot, what it copies, and which objects got a solo silhouette.
    fn record_passes(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        req: &FrameRequest,
        frame: &FrameGeometry,
    ) -> Result<(usize, Copies, Vec<bool>)> {
        let Renderer {
            ctx,
            shared,
            shadow,
            main,
            catcher,
            coverage,
            visibility,
            composite,
            targets,
            readback,
            timer,
            meshes,
            planes,
            holdouts,
            environments,
            ..
        } = self;
        let half = timer.as_mut().map(timing::PassTimer::begin);
        let timer = timer.as_ref().zip(half);
        let stamp = |e: &mut wgpu::CommandEncoder, after| timer.inspect(|(t, h)| t.mark(e, *h, after));
        stamp(encoder, None);
        let camera_group = &environments[frame.env].camera_group;
        let drawn_holdouts: Vec<&GpuPlane> = req.holdouts.iter().map(|h| &holdouts[h.0].0).collect();
        let draw = DrawList { camera_group, meshes, planes, instances: req.instances, levels: &frame.levels, holdouts: &drawn_holdouts };
        let mut cx = PassContext { encoder, queue: &ctx.queue, pipelines: shared, targets, draw };
        if let Some(key) = &frame.shadow {
            shadow.record(&mut cx, key.clone());
        }
        stamp(cx.encoder, Some(Pass::Shadow));
        main.record(&mut cx);
        stamp(cx.encoder, Some(Pass::Main));
        if let Some(c) = &frame.catcher {
            catcher.record(&mut cx, c)?;
        }
        stamp(cx.encoder, Some(Pass::Catcher));
        let covered = coverage.record(&mut cx, &extents::coverage_rects(&frame.rects));
        stamp(cx.encoder, Some(Pass::Coverage));
        let needs_solo = extents::may_be_occluded(&frame.rects, &frame.holdout_rects);
        visibility.record(&mut cx, &Solo { needed: &needs_solo, rects: &frame.rects });
        stamp(cx.encoder, Some(Pass::Visibility));
        let composited = composite.as_ref().zip(req.composite.as_ref()).map(|(pass, request)| {
            let shade_rects = frame.catcher.as_ref().map_or(&[][..], |c| &c.rects[..]);
            pass.record(&mut cx, &CompositeFrame { request, objects: &frame.rects, shade_rects, holdouts: !req.holdouts.is_empty() });
            pass.rgb()
        });
        stamp(cx.encoder, Some(Pass::Composite));
        let copies = Copies { coverage: covered, shade: frame.catcher.is_some(), stamps: timer.is_some(), rgb: composited.is_some() };
        let slot = readback.record(cx.encoder, targets, &visibility.counts, composited, copies)?;
        if let Some((t, h)) = timer {
            t.mark(cx.encoder, h, Some(Pass::Readback));
            let offset = t.resolve(cx.encoder, h);
            readback.record_stamps(cx.encoder, slot, &t.resolved, offset);
        }
        Ok((slot, copies, needs_solo))
    }

    /// Per instance, the level of detail every pass draws it at.
    fn detail_levels(&self, req: &FrameRequest, placed: &[Placed], view: &View) -> Vec<usize> {
        req.instances
            .iter()
            .zip(placed)
            .map(|(i, p)| {
                let errors: Vec<f32> = self.meshes.get(i.mesh.0).levels.iter().map(|l| l.error).collect();
                p.detail_level(&errors, &view.camera_from_world, &req.intrinsics, req.lod_max_error_px as f64)
            })
            .collect()
    }

    fn validate(&self, req: &FrameRequest) -> Result<()> {
        let n = req.instances.len();
        if n > MAX_OBJECTS_PER_FRAME {
            bail!("{n} objects in one frame; at most {MAX_OBJECTS_PER_FRAME}");
        }
        let env = req.environment.map_or(0, |e| e.0);
        if env >= self.environments.len() {
            bail!("environment handle {env} was never uploaded");
        }
        if let Some(inst) = req.instances.iter().find(|i| !self.meshes.contains(i.mesh.0)) {
            bail!("mesh handle {} was never uploaded, or was removed", inst.mesh.0);
        }
        if let Some(inst) = req.instances.iter().find(|i| i.id == HOLDOUT_ID) {
            bail!("instance id {} is the holdouts' mask value", inst.id);
        }
        if let Some(h) = req.holdouts.iter().find(|h| h.0 >= self.holdouts.len()) {
            bail!("holdout handle {} was never uploaded", h.0);
        }
        if let Some(c) = req.composite.as_ref().filter(|c| c.background.len() != self.width as usize * self.height as usize * 3) {
            bail!(
                "a background of {} bytes to composite a {}×{} frame over (RGB8: {})",
                c.background.len(),
                self.width,
                self.height,
                self.width * self.height * 3
            );
        }
        Ok(())
    }

    /// Waits for a submitted frame and copies its targets out.
    pub(crate) fn collect(&mut self, ticket: Ticket) -> Result<RenderOutput> {
        let Ticket { in_flight, ids, triangles, needs_solo, mesh_bounds, holdouts, submit_ms } = ticket;
        let started = Instant::now();
        self.readback.wait(&self.ctx.device, &in_flight)?;
        let gpu_done = Instant::now();
        let mut out = self.readback.read(in_flight)?;
        let mut coverage = out.coverage.take().unwrap_or_else(|| out.color.chunks_exact(4).map(|c| c[3]).collect());
        if holdouts {
            hold_out(&mut out.ids, &mut coverage, out.shade.as_deref_mut());
        }
        let objects = (0..ids.len())
            .map(|i| RenderedObject {
                id: ids[i],
                triangles: triangles[i],
                solo_pixels: needs_solo[i].then_some(out.counts[i]),
                mesh_bounds: mesh_bounds[i],
            })
            .collect();
        Ok(RenderOutput {
            width: self.width,
            height: self.height,
            color: out.color,
            coverage,
            ids: out.ids,
            nocs: out.nocs,
            depth: out.depth,
            shade: out.shade,
            rgb: out.rgb,
            objects,
            pass_ms: out.stamps.as_deref().zip(self.timer.as_ref()).map(|(s, t)| t.pass_ms(s)),
            gpu_ms: submit_ms + (gpu_done - started).as_secs_f64() * 1e3,
            readback_ms: gpu_done.elapsed().as_secs_f64() * 1e3,
        })
    }
}

/// Why the adapter of `ctx` cannot composite frames of `sizes` on the GPU, if it cannot.
pub(crate) fn cannot_composite(ctx: &GpuContext, sizes: &[(u32, u32)]) -> Option<String> {
    passes::composite::unsupported(&ctx.device, sizes)
}

/// Where a holdout is nearest (its id): background in the mask, no object coverage (the
/// objects' MSAA silhouette is drawn without the holdouts), no shade on the planes (a real
/// object in front of a plane is not darkened by a shadow on the plane behind it).
fn hold_out(ids: &mut [u16], coverage: &mut [u8], mut shade: Option<&mut [u8]>) {
    for (i, id) in ids.iter_mut().enumerate() {
        if *id == HOLDOUT_ID {
            *id = 0;
            if let Some(c) = coverage.get_mut(i) {
                *c = 0;
            }
            if let Some(s) = shade.as_deref_mut() {
                s[i] = 255;
            }
        }
    }
}

/// The catcher pass's frame, when the request has one with planes: contact footprints
/// (when contact shadows are on) and the rectangles where the objects can darken their
/// planes; `shadow`: the shadow map's texel size and the light's direction, when it has one.
fn catcher_frame<'a>(req: &'a FrameRequest, placed: &[Placed], view: &View, shadow: Option<(f32, Vec3)>) -> Option<CatcherFrame<'a>> {
    let catcher = req.shadow_catcher.as_ref().filter(|c| !c.planes.is_empty())?;
    let reach = shadow.map(|(texel_m, dir)| extents::ShadowReach::new(dir, texel_m, req.lighting.shadow_softness));
    let feet = extents::footprints(placed, &catcher.support, catcher.contact_radius);
    let rects = view.shade_rects(placed, &catcher.support, &feet, catcher.planes.len(), reach);
    // The shader's contact term loops over the footprints it is given: none when off.
    let footprints = if catcher.contact_strength <= 0.0 { Vec::new() } else { feet };
    Some(CatcherFrame { catcher, footprints, rects })
}
