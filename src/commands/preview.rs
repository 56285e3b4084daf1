//! `arsynth preview`: renders a few frames of one scene exactly as `generate` would and
//! lays them out as a contact sheet: RGB with projected box wireframes and keypoint numbers,
//! mask overlay with mask boxes, NOCS, depth. One PNG per scene; no dataset is written.

use crate::config::{Config, SceneEntry};
use crate::conventions::BOX_EDGES;
use crate::draw::{depth_legend, draw_line, draw_number, id_color, put, title_strip, turbo};
use crate::gpu_job::PreparedRenderer;
use crate::io::fs::write_atomic;
use crate::plan::{self, load, FrameRef, Job};
use crate::products::labels::FrameLabels;
use crate::products::{background, produce, FrameContext, FrameProducts};
use crate::render::{GpuContext, RenderOutput};
use anyhow::{bail, Context, Result};
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};

/// `arsynth preview`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct PreviewOptions {
    /// A scene name from the config, or a scene folder.
    #[arg(long)]
    pub scene: String,
    /// TOML config whose settings the frames are made with [default: the bundled defaults].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Folder for the sheet (`<scene>.preview.png`).
    #[arg(long, default_value = "preview")]
    pub out: PathBuf,
    /// Frames on the sheet.
    #[arg(long, default_value_t = 4)]
    pub frames: usize,
    /// Master seed [default: the config's `seed`, 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Instead: a sheet of the same frames with realism off (left) and on (right).
    #[arg(long)]
    pub compare_realism: bool,
    /// Light the scene with this equirectangular HDR environment (sets lighting.environment).
    #[arg(long)]
    pub environment: Option<PathBuf>,
    /// Print nothing but the summary.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub cache: super::cache_args::MeshCacheArgs,
}

/// What `preview` wrote.
pub(crate) enum PreviewOutcome {
    Sheet(PreviewResult),
    Realism { path: PathBuf, frames: usize },
}

impl std::fmt::Display for PreviewOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PreviewOutcome::Sheet(r) => {
                let objects: usize = r.labels.iter().map(|l| l.objects.len()).sum();
                let (frames, objects) = (crate::words::plural(r.frames, "frame"), crate::words::plural(objects, "labelled object"));
                write!(f, "wrote {} ({frames}, {objects})", r.path.display())
            }
            PreviewOutcome::Realism { path, frames } => write!(f, "wrote {} ({frames} frames; left realism off, right on)", path.display()),
        }
    }
}

/// The whole command: the config narrowed to one sequence of the scene, then the sheet.
pub fn command(opts: &PreviewOptions) -> Result<String> {
    outcome(opts).map(|o| o.to_string())
}

/// What `preview` wrote.
pub(crate) fn outcome(opts: &PreviewOptions) -> Result<PreviewOutcome> {
    let mut config = Config::load_or_bundled(opts.config.as_deref())?;
    if let Some(s) = opts.seed {
        config.seed = s;
    }
    let as_path = crate::config::scene_folder(Path::new(&opts.scene));
    if as_path.join(crate::scene::SCENE_FILE).exists() {
        config.scenes = vec![SceneEntry { path: as_path.clone() }];
    }
    config.sequences.per_scene = 1;
    if let Some(env) = &opts.environment {
        config.lighting.environment = Some(env.clone());
    }
    let inputs = load::inputs(&config, opts.cache.open(None)?)?;
    for w in &inputs.warnings {
        eprintln!("warning: {w}");
    }
    let Some(index) = inputs.scenes.iter().position(|s| s.name == opts.scene || s.dir == as_path) else {
        bail!(
            "no scene {:?}: give a scene folder or one of {:?}",
            opts.scene,
            inputs.scenes.iter().map(|s| s.name.as_str()).collect::<Vec<_>>()
        );
    };
    if !opts.compare_realism {
        let job = plan::plan(config, inputs.scenes, inputs.catalog, inputs.warnings)?;
        return Ok(PreviewOutcome::Sheet(preview(&job, index, opts.frames, &opts.out, !opts.quiet)?));
    }
    let name = match &config.lighting.environment {
        Some(e) => format!("{}-{}", inputs.scenes[index].name, e.file_stem().and_then(|s| s.to_str()).unwrap_or("environment")),
        None => inputs.scenes[index].name.clone(),
    };
    let plain = plan::plan(config.without_realism(), inputs.scenes.clone(), inputs.catalog.clone(), vec![])?;
    let job = plan::plan(config, inputs.scenes, inputs.catalog, inputs.warnings)?;
    let path = realism_sheet(&plain, &job, index, opts.frames, &opts.out, &name)?;
    Ok(PreviewOutcome::Realism { path, frames: opts.frames })
}

/// Draws the labelled boxes (wireframe, front face red) and numbered keypoints.
pub(crate) fn draw_labels(img: &mut RgbImage, labels: &FrameLabels) {
    for obj in &labels.objects {
        let kp = &obj.keypoints_2d;
        for [a, b] in BOX_EDGES {
            // Edges of the +z (front) face in red, the rest green.
            let front = labels_front(a) && labels_front(b);
            let c = if front { [255, 40, 40] } else { [40, 255, 80] };
            draw_line(img, kp[a], kp[b], c, 2);
        }
        for (i, p) in kp.iter().enumerate() {
            let (x, y) = (p[0].floor() as i64, p[1].floor() as i64);
            for dy in -2..=2 {
                for dx in -2..=2 {
                    put(img, x + dx, y + dy, [255, 230, 0]);
                }
            }
            draw_number(img, i, x + 4, y - 12, [255, 255, 255], 2);
        }
    }
}

fn labels_front(k: usize) -> bool {
    crate::conventions::BOX_VERTEX_SIGNS[k - 1][2] > 0.0
}

pub(crate) struct PreviewResult {
    pub path: PathBuf,
    pub frames: usize,
    pub labels: Vec<FrameLabels>,
}

/// `count` frames of the first planned sequence of scene `scene_index`, spread evenly, first
/// and last included.
fn pick_frames(job: &Job, scene_index: usize, count: usize) -> Result<Vec<FrameRef>> {
    let sequence = job.sequences.iter().position(|p| p.scene == scene_index).context("the scene has no planned sequence")?;
    if count == 0 {
        bail!("preview needs at least one frame");
    }
    let frames = &job.sequences[sequence].frames;
    let (n, len) = (count.min(frames.len()), frames.len());
    let pick = |i: usize| if n == 1 { 0 } else { i * (len - 1) / (n - 1) };
    Ok((0..n).map(|i| FrameRef { sequence, index: pick(i), scene_frame: frames[pick(i)] }).collect())
}

/// Writes a sheet as `out_dir/name` (PNG, atomically).
fn write_sheet(sheet: &RgbImage, out_dir: &Path, name: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let path = out_dir.join(name);
    let mut png = Vec::new();
    sheet.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).context("encoding the sheet")?;
    write_atomic(&path, &png)?;
    Ok(path)
}

/// A renderer for the job's frames of scene `scene_index`.
fn renderer_for(job: &Job, scene_index: usize) -> Result<PreparedRenderer> {
    let scene = &job.scenes[scene_index];
    PreparedRenderer::new(GpuContext::new(job.config.render.backend)?, job, scene.width, scene.height)
}

/// Renders one frame and produces it as `generate` would (without training targets).
fn produce_frame(job: &Job, renderer: &mut PreparedRenderer, frame: FrameRef) -> Result<(FrameProducts, RenderOutput)> {
    let ctx = FrameContext { targets: None, ..FrameContext::of(job, frame) };
    let spec = job.frame_spec(frame);
    let scene = ctx.scene;
    let bg = background::decode(&scene.frames[frame.scene_frame].image, scene.width, scene.height, job.config.camera.enabled)?;
    let mut render = renderer.render(job, &spec, Some(&bg))?;
    Ok((produce(&ctx, spec, bg, &mut render, String::new())?, render))
}

/// Height of a sheet's column titles, pixels.
pub(crate) const TITLE_HEIGHT: u32 = 32;

/// A sheet of `rows` rows of `titles.len()` tiles of `w` × `h`, the titles over the columns.
fn titled_sheet(titles: &[&str], w: u32, h: u32, rows: usize) -> RgbImage {
    let mut sheet = RgbImage::new(w * titles.len() as u32, TITLE_HEIGHT + h * rows as u32);
    image::imageops::replace(&mut sheet, &title_strip(titles, w, TITLE_HEIGHT), 0, 0);
    sheet
}

/// Renders `count` frames of the first sequence of scene `scene_index` into a contact sheet;
/// `progress` shows a bar on stderr.
pub(crate) fn preview(job: &Job, scene_index: usize, count: usize, out_dir: &Path, progress: bool) -> Result<PreviewResult> {
    let picks = pick_frames(job, scene_index, count)?;
    let scene = &job.scenes[scene_index];
    let mut renderer = renderer_for(job, scene_index)?;
    let (w, h) = (scene.width, scene.height);
    let titles = ["RGB, labelled boxes (front red)", "instance mask, mask boxes", "NOCS", "depth"];
    let mut sheet = titled_sheet(&titles, w, h, picks.len());
    let mut all_labels = Vec::new();
    let bar = crate::progress::bar(progress, picks.len(), "preview", "frames");
    for (row, &frame) in picks.iter().enumerate() {
        let (products, out) = produce_frame(job, &mut renderer, frame)?;
        for (col, tile) in tiles(&products, &out).iter().enumerate() {
            image::imageops::replace(&mut sheet, tile, (col as u32 * w) as i64, (TITLE_HEIGHT + row as u32 * h) as i64);
        }
        all_labels.push(products.labels);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let path = write_sheet(&sheet, out_dir, &format!("{}.preview.png", scene.name))?;
    Ok(PreviewResult { path, frames: picks.len(), labels: all_labels })
}

/// A frame's row of the sheet: RGB with the labelled boxes, the mask over a dimmed RGB with
/// mask boxes and ids, NOCS, depth.
fn tiles(products: &FrameProducts, out: &RenderOutput) -> [RgbImage; 4] {
    let (w, h) = (out.width, out.height);
    let (rgb, labels) = (&products.rgb, &products.labels);
    let mut rgb_tile = RgbImage::from_raw(w, h, rgb.clone()).expect("size");
    draw_labels(&mut rgb_tile, labels);
    let mut mask_tile = RgbImage::from_fn(w, h, |x, y| {
        let i = (y * w + x) as usize;
        let id = out.ids[i];
        let px = [rgb[i * 3], rgb[i * 3 + 1], rgb[i * 3 + 2]];
        if id == 0 {
            Rgb(px.map(|v| v / 3))
        } else {
            let c = id_color(id);
            Rgb([0, 1, 2].map(|k| ((px[k] as u16 + c[k] as u16 * 2) / 3) as u8))
        }
    });
    for obj in &labels.objects {
        let [u0, v0, u1, v1] = obj.bbox_mask;
        let c = id_color(obj.id);
        for (a, b) in [([u0, v0], [u1, v0]), ([u1, v0], [u1, v1]), ([u1, v1], [u0, v1]), ([u0, v1], [u0, v0])] {
            draw_line(&mut mask_tile, a, b, c, 1);
        }
        draw_number(&mut mask_tile, obj.id as usize, u0 as i64 + 2, v0 as i64 + 2, [255, 255, 255], 2);
    }
    let nocs_tile = RgbImage::from_fn(w, h, |x, y| {
        let i = (y * w + x) as usize;
        if out.ids[i] == 0 {
            Rgb([0, 0, 0])
        } else {
            Rgb([0, 1, 2].map(|k| (out.nocs[i * 4 + k].to_f32().clamp(0.0, 1.0) * 255.0) as u8))
        }
    });
    let (dmin, dmax) = out.depth.iter().copied().filter(|d| *d > 0.0).fold((f32::MAX, f32::MIN), |(a, b), d| (a.min(d), b.max(d)));
    let mut depth_tile = RgbImage::from_fn(w, h, |x, y| {
        let d = out.depth[(y * w + x) as usize];
        if d <= 0.0 {
            Rgb([0, 0, 0])
        } else {
            Rgb(turbo((d - dmin) / (dmax - dmin).max(1e-6)))
        }
    });
    if dmin <= dmax {
        depth_legend(&mut depth_tile, dmin, dmax, 8, h as i64 - 26);
    }
    [rgb_tile, mask_tile, nocs_tile, depth_tile]
}

/// A side-by-side sheet: per row one frame rendered with realism off (`plain`) and on
/// (`job`); the two jobs must share their placements (same seed, scenes and meshes).
pub(crate) fn realism_sheet(plain: &Job, job: &Job, scene_index: usize, count: usize, out_dir: &Path, name: &str) -> Result<PathBuf> {
    let picks = pick_frames(job, scene_index, count)?;
    let (w, h) = (job.scenes[scene_index].width, job.scenes[scene_index].height);
    let mut on = renderer_for(job, scene_index)?;
    let mut off = renderer_for(plain, scene_index)?;
    let mut sheet = titled_sheet(&["realism off", "realism on"], w, h, picks.len());
    for (row, &frame) in picks.iter().enumerate() {
        for (col, (j, r)) in [(plain, &mut off), (job, &mut on)].into_iter().enumerate() {
            let (products, _) = produce_frame(j, r, frame)?;
            let tile = RgbImage::from_raw(w, h, products.rgb).expect("size");
            image::imageops::replace(&mut sheet, &tile, (col as u32 * w) as i64, (TITLE_HEIGHT + row as u32 * h) as i64);
        }
    }
    write_sheet(&sheet, out_dir, &format!("{name}.realism.png"))
}
