//! The Synthetic-3D job: validate everything up front, plan sequences and placements,
//! then stream frames: a decoder thread reads background frames ahead, the calling thread
//! renders, a pool of encoder threads composites, labels, encodes and writes. At most
//! `output.max_in_flight` rendered frames wait for their encoder, so memory stays bounded.

use crate::assets::{load_mesh, MeshAsset};
use crate::color::composite_covered;
use crate::config::Config;
use crate::config::TargetsKind;
use crate::labels::{frame_labels, LabelInput};
use crate::mobilepose;
use crate::lighting::environment::Environment;
use crate::lighting::{frame_lights, lighting_for, PreparedEnvironment};
use crate::output::manifest::{self, Counts, Manifest, MeshInfo, PlacedInfo, SceneInfo, SequenceInfo};
use crate::output::{self, FrameFiles};
use crate::placement::{place, PlacedObject, PlacementRequest};
use crate::render::{
    DrawInstance, EnvironmentHandle, FrameRequest, GpuContext, MaterialJitter, MeshHandle, PlaneHandle, RenderOutput, Renderer, ShadowCatcher,
    Ticket,
};
use crate::rng;
use crate::scene::Scene;
use anyhow::{bail, Context, Result};
use rand::Rng;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// Everything validated and decided before the first frame renders.
pub struct Job {
    pub config: Config,
    pub scenes: Vec<Scene>,
    pub meshes: Vec<MeshAsset>,
    pub plans: Vec<SequencePlan>,
    /// Per scene: its environment map (the config's wins over the scene's), if any.
    pub environments: Vec<Option<Arc<PreparedEnvironment>>>,
    pub warnings: Vec<String>,
    pub placement_ms: f64,
}

pub struct SequencePlan {
    pub scene: usize,
    /// Index of the sequence within its scene (the rng streams' key).
    pub sequence: usize,
    pub name: String,
    pub frames: Vec<usize>,
    pub objects: Vec<PlacedObject>,
    /// Per object: its material variation (constant through the sequence).
    pub materials: Vec<MaterialJitter>,
}

/// Loads scenes and meshes (every input error surfaces here, before rendering).
pub fn load_inputs(config: &Config) -> Result<(Vec<Scene>, Vec<MeshAsset>, Vec<String>)> {
    config.validate()?;
    let mut warnings = Vec::new();
    let mut scenes = Vec::new();
    for entry in &config.scenes {
        let scene = Scene::load(&entry.path)?;
        if scene.horizontal_planes().next().is_none() {
            bail!("scene {}: no horizontal plane to place objects on", entry.path.display());
        }
        if scenes.iter().any(|s: &Scene| s.name == scene.name) {
            bail!("scene {}: another scene is also named {:?}", entry.path.display(), scene.name);
        }
        scenes.push(scene);
    }
    let mut meshes: Vec<MeshAsset> = Vec::new();
    for entry in &config.meshes {
        let mut mesh = load_mesh(&entry.path, &entry.overrides)?;
        // Two entries may load the same file; ids stay distinct.
        let base = mesh.id.clone();
        let mut n = 1;
        while meshes.iter().any(|m| m.id == mesh.id) {
            n += 1;
            mesh.id = format!("{base}-{n}");
        }
        warnings.extend(mesh.warnings.iter().cloned());
        meshes.push(mesh);
    }
    Ok((scenes, meshes, warnings))
}

/// Chooses the frames and places the objects of every sequence.
pub fn plan(config: Config, scenes: Vec<Scene>, meshes: Vec<MeshAsset>, mut warnings: Vec<String>) -> Result<Job> {
    let t0 = Instant::now();
    let weights: Vec<f64> = config.meshes.iter().map(|m| m.weight).collect();
    let mut plans = Vec::new();
    for (si, scene) in scenes.iter().enumerate() {
        let strided: Vec<usize> = (0..scene.frames.len()).step_by(config.sequences.stride).collect();
        for s in 0..config.sequences.per_scene {
            let name = format!("seq{s:03}");
            let mut frame_rng = rng::stream(config.seed, &scene.name, s, None, "frames");
            let n = config.sequences.frames;
            let frames = if n == 0 || n >= strided.len() {
                strided.clone()
            } else {
                let start = frame_rng.random_range(0..=strided.len() - n);
                strided[start..start + n].to_vec()
            };
            let mut place_rng = rng::stream(config.seed, &scene.name, s, None, "placement");
            let [lo, hi] = config.sequences.objects;
            let count = place_rng.random_range(lo..=hi);
            let request = PlacementRequest {
                scene,
                frames: &frames,
                meshes: &meshes,
                weights: &weights,
                count,
                config: &config.placement,
            };
            let objects = place(&request, &mut place_rng, &mut warnings).with_context(|| format!("placing objects for {}/{name}", scene.name))?;
            let mut material_rng = rng::stream(config.seed, &scene.name, s, None, "materials");
            let materials = objects.iter().map(|_| material_jitter(&config.materials, &mut material_rng)).collect();
            plans.push(SequencePlan { scene: si, sequence: s, name, frames, objects, materials });
        }
    }
    let environments = load_environments(&config, &scenes, &mut warnings)?;
    let placement_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(Job { config, scenes, meshes, plans, environments, warnings, placement_ms })
}

fn material_jitter(cfg: &crate::config::MaterialConfig, rng: &mut impl Rng) -> MaterialJitter {
    let mut pick = |r: [f64; 2]| rng::in_range(rng, r) as f32;
    let t = cfg.tint;
    let tint = [pick([1.0 - t, 1.0 + t]), pick([1.0 - t, 1.0 + t]), pick([1.0 - t, 1.0 + t])];
    MaterialJitter { tint, roughness: pick(cfg.roughness_scale), specular: pick(cfg.specular_scale) }
}

/// Loads each environment map once (the config's for every scene, else each scene's own).
fn load_environments(config: &Config, scenes: &[Scene], warnings: &mut Vec<String>) -> Result<Vec<Option<Arc<PreparedEnvironment>>>> {
    let mut loaded: HashMap<std::path::PathBuf, Arc<PreparedEnvironment>> = HashMap::new();
    let mut out = Vec::new();
    for scene in scenes {
        let path = config.lighting.environment.clone().or_else(|| scene.environment.clone()).filter(|_| config.lighting.use_environment);
        let Some(path) = path else {
            out.push(None);
            continue;
        };
        if !loaded.contains_key(&path) {
            let env = Environment::load(&path, config.lighting.environment_rotation_deg)?;
            if env.clamped > 0 {
                warnings.push(format!(
                    "environment {}: {} of {} pixels had negative values (lossy encoding); clamped to 0",
                    path.display(),
                    env.clamped,
                    env.width * env.height
                ));
            }
            loaded.insert(path.clone(), Arc::new(PreparedEnvironment::new(env, &config.lighting)));
        }
        out.push(Some(Arc::clone(&loaded[&path])));
    }
    Ok(out)
}

/// Stage timings, milliseconds summed over frames.
#[derive(Clone, Debug, Default)]
pub struct StageTimes {
    pub decode: f64,
    pub render: f64,
    pub readback: f64,
    pub composite_labels: f64,
    pub encode: f64,
    pub write: f64,
}

#[derive(Clone, Debug)]
pub struct Summary {
    pub frames: usize,
    pub objects: usize,
    pub seconds: f64,
    pub bytes: u64,
    pub adapter: String,
    pub placement_ms: f64,
    pub stages: StageTimes,
}

impl Summary {
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }
}

struct FrameResult {
    objects: usize,
    composite_labels_ms: f64,
    encode_ms: f64,
    write_ms: f64,
}

/// A frame handed from the renderer to an encoder.
/// A frame submitted to renderer `renderer`, not yet read back.
struct SubmittedFrame {
    renderer: usize,
    ticket: Ticket,
    plan: usize,
    index: usize,
    scene_frame: usize,
    background: Background,
}

impl SubmittedFrame {
    fn collect(self, renderers: &mut [((u32, u32), PreparedRenderer)]) -> Result<RenderedFrame> {
        let render = renderers[self.renderer].1.renderer.collect(self.ticket)?;
        Ok(RenderedFrame { plan: self.plan, index: self.index, scene_frame: self.scene_frame, background: self.background, render })
    }
}

struct RenderedFrame {
    plan: usize,
    index: usize,
    scene_frame: usize,
    background: Background,
    render: RenderOutput,
}

/// A decoded background frame and what the camera effects need to know about it.
pub struct Background {
    pub image: image::RgbImage,
    /// Its noise level (8-bit σ), when camera effects are on.
    pub noise_sigma: f32,
    /// Its JPEG quality, when it is a JPEG.
    pub jpeg_quality: Option<u8>,
}

/// A renderer with the job's meshes uploaded, for frames of one size; scene planes and
/// environment maps are uploaded when a frame first needs them.
pub struct PreparedRenderer {
    pub renderer: Renderer,
    pub handles: Vec<MeshHandle>,
    planes: HashMap<usize, Vec<PlaneHandle>>,
    /// By map file: scenes lit by the same map share one upload.
    environments: HashMap<std::path::PathBuf, EnvironmentHandle>,
}

impl PreparedRenderer {
    pub fn new(ctx: GpuContext, job: &Job, width: u32, height: u32) -> Result<Self> {
        let mut renderer = Renderer::new(ctx, width, height, job.config.render.msaa, job.config.lighting.shadows.map_size)?;
        let handles = job.meshes.iter().map(|m| renderer.add_mesh(m)).collect();
        Ok(PreparedRenderer { renderer, handles, planes: HashMap::new(), environments: HashMap::new() })
    }

    pub fn render(&mut self, job: &Job, plan: &SequencePlan, scene_frame: usize) -> Result<RenderOutput> {
        let ticket = self.submit(job, plan, scene_frame)?;
        self.renderer.collect(ticket)
    }

    pub fn submit(&mut self, job: &Job, plan: &SequencePlan, scene_frame: usize) -> Result<Ticket> {
        let scene = &job.scenes[plan.scene];
        let frame = &scene.frames[scene_frame];
        let lighting_cfg = &job.config.lighting;
        let instances: Vec<DrawInstance> = plan
            .objects
            .iter()
            .zip(&plan.materials)
            .map(|(o, m)| DrawInstance {
                mesh: self.handles[o.mesh],
                variant: o.variant,
                world_from_object: o.world_from_object_scaled(),
                id: o.id,
                material: *m,
            })
            .collect();
        let env = job.environments[plan.scene].as_deref();
        let environment = match env {
            Some(e) => Some(*self.environments.entry(e.env.path.clone()).or_insert_with(|| self.renderer.add_environment(&e.env))),
            None => None,
        };
        let handles: Vec<PlaneHandle> = match self.planes.get(&plan.scene) {
            Some(p) => p.clone(),
            None => {
                let uploaded: Vec<PlaneHandle> = scene
                    .horizontal_planes()
                    .map(|p| self.renderer.add_plane(&p.world_polygon(), p.normal(), &p.triangles()))
                    .collect();
                self.planes.insert(plan.scene, uploaded.clone());
                uploaded
            }
        };
        let catcher = (lighting_cfg.shadows.enabled || lighting_cfg.contact_shadow.enabled).then(|| ShadowCatcher {
            planes: &handles,
            contact_strength: if lighting_cfg.contact_shadow.enabled { lighting_cfg.contact_shadow.strength as f32 } else { 0.0 },
            contact_radius: lighting_cfg.contact_shadow.radius as f32,
            support: plan.objects.iter().map(|o| (scene.planes[o.plane].world_point(glam::DVec2::ZERO), scene.planes[o.plane].normal())).collect(),
        });
        self.renderer.submit(&FrameRequest {
            intrinsics: frame.intrinsics,
            world_from_camera: frame.world_from_camera,
            lighting: lighting_for(&frame.light, lighting_cfg, env),
            instances: &instances,
            environment,
            shadow_catcher: catcher,
        })
    }
}

pub fn decode_background(path: &Path, width: u32, height: u32, camera_effects: bool) -> Result<Background> {
    let bytes = std::fs::read(path).with_context(|| format!("reading frame image {}", path.display()))?;
    let img = image::load_from_memory(&bytes).with_context(|| format!("decoding frame image {}", path.display()))?.to_rgb8();
    if img.dimensions() != (width, height) {
        bail!("frame image {} is {}×{}, the scene says {width}×{height}", path.display(), img.width(), img.height());
    }
    let noise_sigma = if camera_effects { crate::camera_effects::noise_sigma(img.as_raw(), width as usize, height as usize) } else { 0.0 };
    Ok(Background { image: img, noise_sigma, jpeg_quality: crate::camera_effects::jpeg_quality(&bytes) })
}

/// Runs the job into `out`. `progress` shows a bar on stderr.
pub fn run(job: Job, out: &Path, progress: bool) -> Result<Summary> {
    let job = Arc::new(job);
    output::ensure_writable_dir(out)?;
    let ctx = GpuContext::new(job.config.render.backend)?;
    let adapter = ctx.adapter.clone();
    // A dataset already here is incomplete from now until this run writes its manifest.
    let old_manifest = out.join("manifest.json");
    if old_manifest.exists() {
        std::fs::remove_file(&old_manifest).with_context(|| format!("removing the old {}", old_manifest.display()))?;
        log::warn!("{} held a dataset; its files are overwritten where they coincide", out.display());
    }
    let start = Instant::now();
    let total: usize = job.plans.iter().map(|p| p.frames.len()).sum();
    for plan in &job.plans {
        let dir = out.join(&job.scenes[plan.scene].name).join(&plan.name);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let threads = match job.config.threads {
        0 => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        n => n,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("arsynth-encode-{i}"))
        .build()
        .context("starting encoder threads")?;
    let bar = if progress {
        let bar = indicatif::ProgressBar::new(total as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} frames  {per_sec}  eta {eta}")
                .expect("valid template"),
        );
        bar
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.println(format!("adapter: {} ({}, {})", adapter.name, adapter.backend, adapter.device_type));

    // Background decoding runs ahead on its own thread.
    let work: Vec<(usize, usize, usize)> = job
        .plans
        .iter()
        .enumerate()
        .flat_map(|(pi, p)| p.frames.iter().enumerate().map(move |(i, &f)| (pi, i, f)))
        .collect();
    let (bg_tx, bg_rx) = crossbeam_channel::bounded::<(Result<Background>, f64)>(4);
    let decoder = {
        let job = Arc::clone(&job);
        let work = work.clone();
        std::thread::Builder::new().name("arsynth-decode".into()).spawn(move || {
            for (pi, _, f) in work {
                let scene = &job.scenes[job.plans[pi].scene];
                let t = Instant::now();
                let img = decode_background(&scene.frames[f].image, scene.width, scene.height, job.config.camera.enabled);
                if bg_tx.send((img, t.elapsed().as_secs_f64() * 1e3)).is_err() {
                    return;
                }
            }
        })?
    };

    let mut stages = StageTimes::default();
    let mut objects = 0usize;
    let mut first_error: Option<anyhow::Error> = None;
    let (done_tx, done_rx) = crossbeam_channel::unbounded::<Result<FrameResult>>();
    let (token_tx, token_rx) = crossbeam_channel::bounded::<()>(job.config.output.max_in_flight);
    let mut renderers: Vec<((u32, u32), PreparedRenderer)> = Vec::new();
    let mut ctx = Some(ctx);
    let collect = |r: Result<FrameResult>, stages: &mut StageTimes, objects: &mut usize, first_error: &mut Option<anyhow::Error>| match r {
        Ok(fr) => {
            *objects += fr.objects;
            stages.composite_labels += fr.composite_labels_ms;
            stages.encode += fr.encode_ms;
            stages.write += fr.write_ms;
            bar.inc(1);
        }
        Err(e) => {
            if first_error.is_none() {
                *first_error = Some(e);
            }
        }
    };
    let mut pending: Option<SubmittedFrame> = None;
    // Hands a rendered frame to an encoder thread, waiting while max_in_flight are queued.
    let dispatch = |scope: &rayon::Scope<'_>, frame: RenderedFrame, stages: &mut StageTimes| {
        stages.render += frame.render.gpu_ms;
        stages.readback += frame.render.readback_ms;
        token_tx.send(()).expect("token channel open");
        let job = Arc::clone(&job);
        let done_tx = done_tx.clone();
        let token_rx = token_rx.clone();
        let dir = out.join(&job.scenes[job.plans[frame.plan].scene].name).join(&job.plans[frame.plan].name);
        scope.spawn(move |_| {
            let r = encode_and_write(&job, &dir, frame);
            let _ = done_tx.send(r);
            let _ = token_rx.recv();
        });
    };
    let rendered = pool.in_place_scope(|scope| -> Result<()> {
        for &(pi, index, scene_frame) in &work {
            if first_error.is_some() {
                break;
            }
            let plan = &job.plans[pi];
            let scene = &job.scenes[plan.scene];
            let (background, decode_ms) = bg_rx.recv().context("background decoder stopped")?;
            stages.decode += decode_ms;
            let background = background?;
            let size = (scene.width, scene.height);
            let slot = match renderers.iter().position(|(s, _)| *s == size) {
                Some(i) => i,
                None => {
                    let c = match ctx.take() {
                        Some(c) => c,
                        None => GpuContext::new(job.config.render.backend)?,
                    };
                    renderers.push((size, PreparedRenderer::new(c, &job, size.0, size.1)?));
                    renderers.len() - 1
                }
            };
            // Submit this frame, then read back the previous one while the GPU works.
            let ticket = renderers[slot].1.submit(&job, plan, scene_frame)?;
            let submitted = SubmittedFrame { renderer: slot, ticket, plan: pi, index, scene_frame, background };
            if let Some(previous) = pending.replace(submitted) {
                dispatch(scope, previous.collect(&mut renderers)?, &mut stages);
            }
            while let Ok(r) = done_rx.try_recv() {
                collect(r, &mut stages, &mut objects, &mut first_error);
            }
        }
        if let Some(last) = pending.take() {
            dispatch(scope, last.collect(&mut renderers)?, &mut stages);
        }
        Ok(())
    });
    drop(done_tx);
    for r in done_rx.iter() {
        collect(r, &mut stages, &mut objects, &mut first_error);
    }
    drop(bg_rx);
    let _ = decoder.join();
    bar.finish_and_clear();
    if let Err(e) = rendered {
        first_error.get_or_insert(e);
    }
    if let Some(e) = first_error {
        return Err(e.context(format!("generation into {} stopped; manifest.json was not written, so the dataset is incomplete", out.display())));
    }

    let mut manifest = Manifest {
        tool: "arsynth",
        version: env!("CARGO_PKG_VERSION"),
        seed: job.config.seed,
        config: job.config.clone(),
        adapter: adapter.clone(),
        counts: Counts {
            sequences: job.plans.len(),
            frames: total,
            objects,
            placed_objects: job.plans.iter().map(|p| p.objects.len()).sum(),
        },
        scenes: job.scenes.iter().zip(&job.environments).map(|(s, e)| SceneInfo::of(s, e.as_ref().map(|e| e.env.path.as_path()))).collect(),
        meshes: job.meshes.iter().map(MeshInfo::of).collect(),
        sequences: job
            .plans
            .iter()
            .map(|p| SequenceInfo {
                scene: job.scenes[p.scene].name.clone(),
                sequence: p.name.clone(),
                frames: p.frames.len(),
                scene_frames: p.frames.clone(),
                objects: p
                    .objects
                    .iter()
                    .zip(&p.materials)
                    .map(|(o, material)| PlacedInfo {
                        id: o.id,
                        mesh: job.meshes[o.mesh].id.clone(),
                        variant: o.variant.map(|v| job.meshes[o.mesh].variants[v].clone()),
                        world_rotation: crate::conventions::mat3_to_rows(&o.world_box.rotation),
                        world_translation: o.world_box.translation.to_array(),
                        scale: o.world_box.scale.to_array(),
                        material: *material,
                    })
                    .collect(),
            })
            .collect(),
        attributions: manifest::attributions(&job.scenes, &job.meshes),
        warnings: job.warnings.clone(),
        objectron: None,
    };
    if job.config.output.objectron.export {
        let categories = job.meshes.iter().map(|m| (m.id.clone(), m.category.clone())).collect();
        let t = Instant::now();
        let s = output::objectron::export(out, &manifest.sequences, &categories, job.config.output.objectron.shard_frames)
            .with_context(|| format!("Objectron export into {}; manifest.json was not written", out.display()))?;
        log::info!("Objectron export: {} frames in {:.1} s", s.frames, t.elapsed().as_secs_f64());
        manifest.objectron = Some(s);
    }
    let json = serde_json::to_vec_pretty(&manifest).context("serializing the manifest")?;
    output::write_atomic(&out.join("manifest.json"), &json)?;
    let seconds = start.elapsed().as_secs_f64();
    Ok(Summary {
        frames: total,
        objects,
        seconds,
        bytes: output::folder_size(out),
        adapter: format!("{} ({}, {})", adapter.name, adapter.backend, adapter.device_type),
        placement_ms: job.placement_ms,
        stages,
    })
}

/// The frame's RGB: the background darkened by the shadow catcher, the objects composited
/// over it with the camera effects (when on). Also the JPEG quality to encode it with when
/// it must match the background's.
pub fn composite_frame(job: &Job, plan: &SequencePlan, index: usize, scene_frame: usize, background: Background, render: &RenderOutput) -> (Vec<u8>, Option<u8>) {
    let scene = &job.scenes[plan.scene];
    let (w, h) = (render.width, render.height);
    let noise_sigma = background.noise_sigma;
    let jpeg = background.jpeg_quality;
    let mut bg = background.image.into_raw();
    if let Some(shade) = &render.shade {
        crate::color::darken(&mut bg, shade);
    }
    let camera = &job.config.camera;
    if !camera.enabled {
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        composite_covered(&render.color, &render.coverage, w as usize, &bg, &mut rgb);
        return (rgb, None);
    }
    let frame = &scene.frames[scene_frame];
    let lights = frame_lights(&frame.light, &job.config.lighting, job.environments[plan.scene].as_deref());
    let centres: Vec<glam::DVec3> = plan.objects.iter().map(|o| o.world_box.translation).collect();
    let mut rng = rng::stream(job.config.seed, &scene.name, plan.sequence, Some(index), "camera");
    let fx = crate::camera_effects::draw(camera, scene, scene_frame, &centres, lights.temperature_tint, noise_sigma, &mut rng);
    let rgb = crate::camera_effects::composite(&render.color, &render.coverage, w as usize, &bg, &fx, &mut rng);
    // The objects get the frame's own compression.
    (rgb, jpeg.filter(|_| camera.match_jpeg).map(|q| q.clamp(30, 100)))
}

fn encode_and_write(job: &Job, dir: &Path, f: RenderedFrame) -> Result<FrameResult> {
    let plan = &job.plans[f.plan];
    let scene = &job.scenes[plan.scene];
    let cfg = &job.config.output;
    let files = FrameFiles::new(f.index, cfg.rgb_format);
    let (w, h) = (f.render.width, f.render.height);
    let t0 = Instant::now();
    let (rgb, jpeg_quality) = composite_frame(job, plan, f.index, f.scene_frame, f.background, &f.render);
    let labels = frame_labels(&LabelInput {
        scene,
        sequence: &plan.name,
        index: f.index,
        scene_frame: f.scene_frame,
        image_file: files.rgb.clone(),
        objects: &plan.objects,
        meshes: &job.meshes,
        ids: &f.render.ids,
        solo_pixels: &f.render.solo_pixels,
        mesh_bounds: &f.render.mesh_bounds,
    });
    let t1 = Instant::now();
    let rgb_bytes = match jpeg_quality {
        Some(q) => output::encode_rgb(&rgb, w, h, &crate::config::OutputConfig { jpeg_quality: q, ..cfg.clone() })?,
        None => output::encode_rgb(&rgb, w, h, cfg)?,
    };
    let mask = output::encode_mask(&f.render.ids, w, h)?;
    let nocs = output::encode_nocs(&f.render.nocs, w, h, cfg.exr_compression)?;
    let depth = output::encode_depth(&f.render.depth, w, h, cfg.exr_compression)?;
    let json = serde_json::to_vec_pretty(&labels).context("serializing labels")?;
    let targets = match cfg.targets {
        TargetsKind::None => None,
        TargetsKind::Mobilepose => {
            let nocs: Vec<[f32; 3]> = f.render.nocs.chunks_exact(4).map(|c| [c[0].to_f32(), c[1].to_f32(), c[2].to_f32()]).collect();
            let t = mobilepose::targets(&labels.objects, w, h, &f.render.ids, &nocs, &cfg.mobilepose)?;
            Some([
                output::encode_npy(&t.heatmap, &[t.rows as u64, t.cols as u64])?,
                output::encode_npy(&t.offsets, &[t.rows as u64, t.cols as u64, mobilepose::NUM_OFFSETS as u64])?,
                output::encode_npy(&t.shape, &[t.shape_rows as u64, t.shape_cols as u64, 4])?,
            ])
        }
    };
    let t2 = Instant::now();
    output::write_atomic(&dir.join(&files.rgb), &rgb_bytes)?;
    output::write_atomic(&dir.join(&files.mask), &mask)?;
    output::write_atomic(&dir.join(&files.nocs), &nocs)?;
    output::write_atomic(&dir.join(&files.depth), &depth)?;
    if let Some([heatmap, offsets, shape]) = targets {
        output::write_atomic(&dir.join(&files.heatmap), &heatmap)?;
        output::write_atomic(&dir.join(&files.offsets), &offsets)?;
        output::write_atomic(&dir.join(&files.shape), &shape)?;
    }
    // Labels last: a frame with labels has all its files.
    output::write_atomic(&dir.join(&files.labels), &json)?;
    let t3 = Instant::now();
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok(FrameResult {
        objects: labels.objects.len(),
        composite_labels_ms: ms(t0, t1),
        encode_ms: ms(t1, t2),
        write_ms: ms(t2, t3),
    })
}
