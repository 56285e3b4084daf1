//! Synthetic-2D (`arsynth composite`): alpha-cut photos pasted onto background photos,
//! as the paper's second synthetic set. Cut-outs are filtered for trivial errors first;
//! each composite's layout (background crop, pastes, occlusion) is drawn once and rendered
//! with one or every blending mode; labels come from the layout, never from the blending.
//!
//! Per composite: `<index>.<blend>.rgb.jpg` per mode, `<index>.mask.png` (16-bit
//! instances), `<index>.semantic.png` (8-bit category index), `<index>.labels.json`; then
//! `coco.json`, `rejected.json` and `manifest.json` (written last).

pub mod blend;
pub mod coco;
pub mod config;
pub mod inputs;
pub mod layout;

use crate::io::codec::{encode_grey8, encode_mask, encode_rgb};
use crate::io::fs::{ensure_writable_dir, write_atomic};
use crate::io::layout::{CompositeFiles, COCO_FILE, MANIFEST_FILE, REJECTED_FILE};
use anyhow::{bail, Context, Result};
use blend::Canvas;
use config::CompositeConfig;
use image::{RgbImage, RgbaImage};
use indicatif::{ProgressBar, ProgressStyle};
use inputs::{Cutout, Rejected};
use layout::{BackgroundCrop, Coverage, Paste};
use rand::seq::SliceRandom;
use rand::Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// The command line's choices; each `Some` overrides the config.
#[derive(Clone, Debug)]
pub struct CommandOptions {
    pub cutouts: PathBuf,
    pub backgrounds: PathBuf,
    pub distractors: Option<PathBuf>,
    pub count: Option<usize>,
    pub out: PathBuf,
    pub config: Option<PathBuf>,
    pub seed: Option<u64>,
    pub blend: Option<config::Blend>,
    /// Worker threads, 0 = all cores.
    pub threads: usize,
    pub progress: bool,
}

/// The whole command (rejected cut-outs listed on stderr); what to print.
pub fn command(c: &CommandOptions) -> Result<String> {
    if c.threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(c.threads).build_global().context("starting the thread pool")?;
    }
    let mut cfg = match &c.config {
        Some(p) => CompositeConfig::load(p)?,
        None => CompositeConfig::default(),
    };
    cfg.count = c.count.unwrap_or(cfg.count);
    cfg.seed = c.seed.unwrap_or(cfg.seed);
    cfg.blend = c.blend.unwrap_or(cfg.blend);
    let job = prepare(cfg, &c.cutouts, &c.backgrounds, c.distractors.as_deref())?;
    for r in &job.rejected {
        eprintln!("rejected cut-out {}: {:?}, {}", r.file, r.reason, r.detail);
    }
    let s = run(&job, &c.out, c.progress)?;
    Ok(format!(
        "wrote {} composites ({} images, {} objects, {} dropped as covered) to {} in {:.1} s ({:.1} images/s); {} of {} cut-outs rejected (see {REJECTED_FILE})",
        s.composites,
        s.images,
        s.objects,
        s.dropped,
        c.out.display(),
        s.seconds,
        s.images_per_second(),
        s.rejected,
        s.rejected + job.cutouts.len() + job.distractors.len()
    ))
}

/// Everything validated before the first composite is made.
pub struct CompositeJob {
    pub config: CompositeConfig,
    pub cutouts_root: PathBuf,
    pub backgrounds_root: PathBuf,
    pub cutouts: Vec<Cutout>,
    pub distractors: Vec<Cutout>,
    pub backgrounds: Vec<PathBuf>,
    pub rejected: Vec<Rejected>,
    /// Sorted; a category's COCO id and semantic value is its index + 1.
    pub categories: Vec<String>,
    pub attributions: Vec<String>,
}

/// `SOURCE.txt` / `LICENSE*` texts found in the input roots (licences must reach users).
fn attributions(roots: &[&Path]) -> Vec<String> {
    let mut out = vec![];
    for root in roots {
        for name in ["SOURCE.txt", "LICENSE", "LICENSE.txt", "NOTICE"] {
            if let Ok(text) = std::fs::read_to_string(root.join(name)) {
                out.push(format!("{}: {}", root.join(name).display(), text.trim()));
            }
        }
    }
    out
}

pub fn prepare(
    config: CompositeConfig,
    cutouts_root: &Path,
    backgrounds_root: &Path,
    distractors_root: Option<&Path>,
) -> Result<CompositeJob> {
    config.validate()?;
    let (cutouts, mut rejected) = inputs::load_cutouts(cutouts_root, &config.filter, &config.categories, &config.default_category)
        .with_context(|| format!("cut-outs {}", cutouts_root.display()))?;
    if cutouts.is_empty() {
        bail!("every cut-out under {} was rejected ({} files; reasons in the error list above)", cutouts_root.display(), rejected.len());
    }
    let distractors = match distractors_root {
        Some(d) => {
            let (ok, rej) = inputs::load_cutouts(d, &config.filter, &config.categories, &config.default_category)
                .with_context(|| format!("distractors {}", d.display()))?;
            rejected.extend(rej);
            ok
        }
        None => vec![],
    };
    let backgrounds = inputs::find_backgrounds(backgrounds_root)?;
    let mut categories: Vec<String> = cutouts.iter().map(|c| c.category.clone()).collect();
    categories.sort();
    categories.dedup();
    if categories.len() > 255 {
        bail!("{} categories; the semantic mask holds at most 255", categories.len());
    }
    let mut roots = vec![cutouts_root, backgrounds_root];
    roots.extend(distractors_root);
    Ok(CompositeJob {
        attributions: attributions(&roots),
        config,
        cutouts_root: cutouts_root.to_path_buf(),
        backgrounds_root: backgrounds_root.to_path_buf(),
        cutouts,
        distractors,
        backgrounds,
        rejected,
        categories,
    })
}

/// Decoded images shared by the workers; bounded, so memory stays flat on big inputs.
struct Cache<T> {
    map: Mutex<HashMap<PathBuf, Arc<T>>>,
    capacity: usize,
}

impl<T> Cache<T> {
    fn new(capacity: usize) -> Self {
        Self { map: Mutex::new(HashMap::new()), capacity }
    }
    fn get(&self, path: &Path, load: impl FnOnce(&Path) -> Result<T>) -> Result<Arc<T>> {
        if let Some(v) = self.map.lock().unwrap().get(path) {
            return Ok(v.clone());
        }
        let v = Arc::new(load(path)?);
        let mut map = self.map.lock().unwrap();
        if map.len() >= self.capacity {
            map.clear();
        }
        map.insert(path.to_path_buf(), v.clone());
        Ok(v)
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct ObjectRecord {
    pub id: u16,
    pub category: String,
    pub cutout: String,
    /// [u0, v0, u1, v1] pixel edges of the visible mask.
    pub bbox_mask: [f64; 4],
    pub pixels: u32,
    /// Pixels it covers when drawn alone.
    pub full_pixels: u32,
    pub visibility: f64,
    pub truncated: bool,
    pub paste: Paste,
}

/// An unlabelled distractor: it covers objects but is background in the masks.
#[derive(Clone, Debug, Serialize)]
pub struct DistractorRecord {
    pub cutout: String,
    pub paste: Paste,
}

#[derive(Clone, Debug, Serialize)]
pub struct CompositeLabels {
    pub image: output_labels::ImageRef,
    /// Every rendering of this layout, one per blending mode.
    pub images: Vec<output_labels::BlendImage>,
    pub frame: output_labels::FrameRef,
    pub objects: Vec<ObjectRecord>,
    pub distractors: Vec<DistractorRecord>,
    /// Objects drawn but dropped for being covered beyond `min_visibility`.
    pub dropped: usize,
}

/// The parts of the Synthetic-3D label layout that apply here.
pub mod output_labels {
    use serde::Serialize;
    #[derive(Clone, Debug, Serialize)]
    pub struct ImageRef {
        pub width: u32,
        pub height: u32,
        pub file: String,
    }
    #[derive(Clone, Debug, Serialize)]
    pub struct BlendImage {
        pub blend: String,
        pub file: String,
    }
    #[derive(Clone, Debug, Serialize)]
    pub struct FrameRef {
        pub index: usize,
        pub background: String,
        pub background_crop: super::BackgroundCrop,
        pub mask: String,
        pub semantic: String,
    }
}

struct Made {
    images: Vec<String>,
    /// (id, COCO category id, visible bounds).
    objects: Vec<(u16, u32, [f64; 4])>,
    mask: Vec<u16>,
    dropped: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub composites: usize,
    pub images: usize,
    pub objects: usize,
    pub dropped: usize,
    pub rejected: usize,
    pub seconds: f64,
}

impl Summary {
    pub fn images_per_second(&self) -> f64 {
        self.images as f64 / self.seconds.max(1e-9)
    }
}

fn sample_background(img: &RgbImage, crop: &BackgroundCrop, w: u32, h: u32) -> Canvas {
    let (bw, bh) = (img.width() as i64, img.height() as i64);
    let pixels: &[[u8; 3]] = bytemuck::cast_slice(img.as_raw());
    // Bilinear taps per column and per row, computed once; weights in 1/256 (fixed point).
    let taps = |n: u32, origin: f64, max: i64, stride: usize| -> Vec<(usize, usize, u32)> {
        (0..n)
            .map(|i| {
                let f = origin + (i as f64 + 0.5) * crop.step - 0.5;
                let f0 = f.floor();
                let i0 = (f0 as i64).clamp(0, max - 1) as usize;
                let i1 = (f0 as i64 + 1).clamp(0, max - 1) as usize;
                (i0 * stride, i1 * stride, ((f - f0) * 256.0).round().min(256.0) as u32)
            })
            .collect()
    };
    let (cols, rows) = (taps(w, crop.origin[0], bw, 1), taps(h, crop.origin[1], bh, bw as usize));
    let mut rgb = Vec::with_capacity((w * h) as usize);
    for &(r0, r1, ay) in &rows {
        let (top, bottom) = (&pixels[r0..r0 + bw as usize], &pixels[r1..r1 + bw as usize]);
        rgb.extend(cols.iter().map(|&(x0, x1, ax)| {
            let (a, b, c, d) = (top[x0], top[x1], bottom[x0], bottom[x1]);
            std::array::from_fn(|k| {
                let t = a[k] as u32 * (256 - ax) + b[k] as u32 * ax;
                let u = c[k] as u32 * (256 - ax) + d[k] as u32 * ax;
                ((t * (256 - ay) + u * ay + 32768) >> 16) as u8
            })
        }));
    }
    Canvas { width: w as usize, height: h as usize, rgb }
}

/// One composite's layout: its background crop and the pastes in drawing order.
struct Drawn {
    bg_path: PathBuf,
    bg: Arc<RgbImage>,
    crop: BackgroundCrop,
    pastes: Vec<(Paste, Arc<RgbaImage>)>,
    coverages: Vec<Coverage>,
}

/// After occlusion: the instance mask, each paste's id (labelled and kept ones) and whether it is kept.
struct Occlusion {
    mask: Vec<u16>,
    ids: Vec<Option<u16>>,
    keep: Vec<bool>,
}

fn make_one(job: &CompositeJob, index: usize, out: &Path, cutouts: &Cache<RgbaImage>, backgrounds: &Cache<RgbImage>) -> Result<Made> {
    let cfg = &job.config;
    let (w, h) = (cfg.width, cfg.height);
    let drawn = draw_layout(job, index, cutouts, backgrounds)?;
    let occ = occlude(&drawn, cfg.min_visibility, w, h);
    let dropped = drawn.pastes.iter().zip(&occ.keep).filter(|((p, _), k)| !p.distractor && !**k).count();
    let files = CompositeFiles::new(index);
    let (objects, semantic) = object_records(job, &drawn, &occ, w);

    let background = sample_background(&drawn.bg, &drawn.crop, w, h);
    let visible: Vec<(&Paste, &Coverage)> =
        drawn.pastes.iter().zip(&drawn.coverages).zip(&occ.keep).filter(|(_, k)| **k).map(|(((p, _), c), _)| (p, c)).collect();
    let mut images = vec![];
    for mode in cfg.blend.modes() {
        let canvas = blend::render(&background, &visible, mode, cfg);
        let file = files.rgb(mode.name(), cfg.rgb_format);
        write_atomic(&out.join(&file), &encode_rgb(canvas.as_bytes(), w, h, cfg.rgb_format, cfg.jpeg_quality)?)?;
        images.push(file);
    }
    write_atomic(&out.join(&files.mask), &encode_mask(&occ.mask, w, h)?)?;
    write_atomic(&out.join(&files.semantic), &encode_grey8(&semantic, w, h)?)?;
    let distractors: Vec<DistractorRecord> = drawn
        .pastes
        .iter()
        .filter(|(p, _)| p.distractor)
        .map(|(p, _)| DistractorRecord { cutout: job.distractors[p.source].file.display().to_string(), paste: p.clone() })
        .collect();
    let labels = CompositeLabels {
        image: output_labels::ImageRef { width: w, height: h, file: images[0].clone() },
        images: cfg
            .blend
            .modes()
            .iter()
            .zip(&images)
            .map(|(m, f)| output_labels::BlendImage { blend: m.name().into(), file: f.clone() })
            .collect(),
        frame: output_labels::FrameRef {
            index,
            background: drawn.bg_path.display().to_string(),
            background_crop: drawn.crop,
            mask: files.mask.clone(),
            semantic: files.semantic.clone(),
        },
        objects: objects.clone(),
        distractors,
        dropped,
    };
    // Labels last: a composite with labels has all its files.
    write_atomic(&out.join(&files.labels), &serde_json::to_vec_pretty(&labels)?)?;
    let categories = objects.iter().map(|o| (o.id, job.categories.binary_search(&o.category).unwrap() as u32 + 1, o.bbox_mask)).collect();
    Ok(Made { images, objects: categories, mask: occ.mask, dropped })
}

/// Draws composite `index`'s layout from its own random stream: background and crop, then
/// the pastes (objects and distractors in random order) with their coverage.
fn draw_layout(job: &CompositeJob, index: usize, cutouts: &Cache<RgbaImage>, backgrounds: &Cache<RgbImage>) -> Result<Drawn> {
    let cfg = &job.config;
    let mut rng = crate::rng::stream(cfg.seed, "composite", 0, Some(index), "layout");
    let (w, h) = (cfg.width, cfg.height);
    let bg_index = rng.random_range(0..job.backgrounds.len());
    let bg_path = &job.backgrounds[bg_index];
    let bg = backgrounds.get(bg_path, inputs::decode_background)?;
    // Cover the output with a random crop at up to 1.25× zoom.
    let cover = (bg.width() as f64 / w as f64).min(bg.height() as f64 / h as f64);
    let step = cover / rng.random_range(1.0..1.25);
    let origin = [
        rng.random_range(0.0..=(bg.width() as f64 - w as f64 * step).max(0.0)),
        rng.random_range(0.0..=(bg.height() as f64 - h as f64 * step).max(0.0)),
    ];
    let crop = BackgroundCrop { source: bg_index, origin, step };
    let n_objects = rng.random_range(cfg.objects[0]..=cfg.objects[1]);
    let n_distractors = if job.distractors.is_empty() { 0 } else { rng.random_range(cfg.distractors[0]..=cfg.distractors[1]) };
    let mut kinds: Vec<bool> = std::iter::repeat_n(false, n_objects).chain(std::iter::repeat_n(true, n_distractors)).collect();
    kinds.shuffle(&mut rng);
    let mut pastes: Vec<(Paste, Arc<RgbaImage>)> = Vec::with_capacity(kinds.len());
    for distractor in kinds {
        let pool = if distractor { &job.distractors } else { &job.cutouts };
        let source = rng.random_range(0..pool.len());
        let img = cutouts.get(&pool[source].file, |p| Ok(inputs::decode(p)?.to_rgba8()))?;
        let mut paste = layout::sample_paste(&mut rng, cfg, source, distractor, img.width(), img.height());
        paste.order = pastes.len();
        pastes.push((paste, img));
    }
    let coverages: Vec<Coverage> = pastes.iter().map(|(p, img)| layout::coverage(img, &p.image_from_cutout, w, h)).collect();
    Ok(Drawn { bg_path: bg_path.clone(), bg, crop, pastes, coverages })
}

/// Occlusion: drops labelled pastes left below `min_visibility`, until none is.
fn occlude(drawn: &Drawn, min_visibility: f64, w: u32, h: u32) -> Occlusion {
    let (pastes, coverages) = (&drawn.pastes, &drawn.coverages);
    let mut keep: Vec<bool> = vec![true; pastes.len()];
    loop {
        let mut ids: Vec<Option<u16>> = vec![None; pastes.len()];
        let mut next = 1u16;
        for (i, (p, _)) in pastes.iter().enumerate() {
            if keep[i] && !p.distractor {
                ids[i] = Some(next);
                next += 1;
            }
        }
        let kept: Vec<usize> = (0..pastes.len()).filter(|&i| keep[i]).collect();
        let covs: Vec<&Coverage> = kept.iter().map(|&i| &coverages[i]).collect();
        let kept_ids: Vec<Option<u16>> = kept.iter().map(|&i| ids[i]).collect();
        let mask = layout::instance_mask(&covs, &kept_ids, w, h);
        // Visible pixels per id, counted within each paste's own rectangle.
        let mut visible = vec![0u32; next as usize];
        for (i, id) in ids.iter().enumerate() {
            let (Some(id), true) = (id, keep[i]) else { continue };
            let r = coverages[i].rect;
            for y in r[1]..r[3] {
                visible[*id as usize] += mask[y * w as usize + r[0]..y * w as usize + r[2]].iter().filter(|&&v| v == *id).count() as u32;
            }
        }
        let mut changed = false;
        for i in 0..pastes.len() {
            if let Some(id) = ids[i] {
                let full = coverages[i].pixels as f64;
                if full == 0.0 || (visible[id as usize] as f64) < min_visibility * full {
                    keep[i] = false;
                    changed = true;
                }
            }
        }
        if !changed {
            return Occlusion { mask, ids, keep };
        }
    }
}

/// The labelled objects' records (visible bounds and pixels from the mask) and the semantic mask.
fn object_records(job: &CompositeJob, drawn: &Drawn, occ: &Occlusion, w: u32) -> (Vec<ObjectRecord>, Vec<u8>) {
    let mut objects = vec![];
    let mut id_category = vec![0u8; 256];
    for (i, (p, _)) in drawn.pastes.iter().enumerate() {
        let Some(id) = occ.ids[i].filter(|_| occ.keep[i]) else { continue };
        let c = &job.cutouts[p.source];
        let cat_index = job.categories.binary_search(&c.category).expect("category listed") as u8 + 1;
        id_category[id as usize] = cat_index;
        let (mut x0, mut y0, mut x1, mut y1, mut n) = (u32::MAX, u32::MAX, 0, 0, 0u32);
        // Its visible pixels lie within its own coverage rectangle.
        let cov = &drawn.coverages[i];
        let r = cov.rect;
        for y in r[1]..r[3] {
            for x in r[0]..r[2] {
                if occ.mask[y * w as usize + x] == id {
                    let (x, y) = (x as u32, y as u32);
                    (x0, y0, x1, y1, n) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y), n + 1);
                }
            }
        }
        objects.push(ObjectRecord {
            id,
            category: c.category.clone(),
            cutout: c.file.display().to_string(),
            bbox_mask: [x0 as f64, y0 as f64, x1 as f64 + 1.0, y1 as f64 + 1.0],
            pixels: n,
            full_pixels: cov.pixels as u32,
            visibility: n as f64 / cov.pixels as f64,
            truncated: cov.truncated,
            paste: p.clone(),
        });
    }
    let semantic = occ.mask.iter().map(|&m| id_category[m as usize]).collect();
    (objects, semantic)
}

#[derive(Serialize)]
struct Manifest<'a> {
    tool: String,
    config: &'a CompositeConfig,
    cutouts: String,
    backgrounds: String,
    counts: ManifestCounts,
    rejected_by_reason: BTreeMap<String, usize>,
    categories: &'a [String],
    attributions: &'a [String],
}

#[derive(Serialize)]
struct ManifestCounts {
    composites: usize,
    images: usize,
    objects: usize,
    dropped_objects: usize,
    cutouts_accepted: usize,
    cutouts_rejected: usize,
    distractors: usize,
    backgrounds: usize,
}

/// Makes every composite; writes `coco.json`, `rejected.json` and `manifest.json` at the end.
pub fn run(job: &CompositeJob, out: &Path, progress: bool) -> Result<Summary> {
    ensure_writable_dir(out)?;
    for stale in [MANIFEST_FILE, COCO_FILE] {
        let p = out.join(stale);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("removing the old {}", p.display()))?;
        }
    }
    let cfg = &job.config;
    write_atomic(&out.join(REJECTED_FILE), &serde_json::to_vec_pretty(&job.rejected)?)?;
    let start = std::time::Instant::now();
    let bar = if progress { ProgressBar::new(cfg.count as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{spinner} compositing [{bar:40}] {pos}/{len} ({per_sec}, eta {eta})").unwrap().progress_chars("=> "),
    );
    let caches = (Cache::new(512), Cache::new(16));
    let mut coco = coco::Dataset {
        info: serde_json::json!({"description": "arsynth composite (Synthetic-2D)", "version": env!("CARGO_PKG_VERSION")}),
        images: vec![],
        annotations: vec![],
        categories: job
            .categories
            .iter()
            .enumerate()
            .map(|(i, c)| coco::Category { id: i as u32 + 1, name: c.clone(), supercategory: c.clone() })
            .collect(),
    };
    let (mut objects, mut dropped) = (0, 0);
    const CHUNK: usize = 64;
    for chunk_start in (0..cfg.count).step_by(CHUNK) {
        let indices: Vec<usize> = (chunk_start..(chunk_start + CHUNK).min(cfg.count)).collect();
        let made: Vec<Result<(Made, Vec<Annotated>)>> = indices.par_iter().map(|&i| make_annotated(job, i, out, &caches, &bar)).collect();
        for (i, r) in indices.iter().zip(made) {
            let (m, anns) = r.with_context(|| {
                format!("composite {i} failed; {MANIFEST_FILE} and {COCO_FILE} were not written, so the dataset is incomplete")
            })?;
            objects += m.objects.len();
            dropped += m.dropped;
            add_to_coco(&mut coco, &m, &anns, cfg.width, cfg.height);
        }
    }
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    write_atomic(&out.join(COCO_FILE), &serde_json::to_vec(&coco)?)?;
    let counts = ManifestCounts {
        composites: cfg.count,
        images: coco.images.len(),
        objects,
        dropped_objects: dropped,
        cutouts_accepted: job.cutouts.len(),
        cutouts_rejected: job.rejected.len(),
        distractors: job.distractors.len(),
        backgrounds: job.backgrounds.len(),
    };
    write_manifest(job, out, counts)?;
    Ok(Summary { composites: cfg.count, images: coco.images.len(), objects, dropped, rejected: job.rejected.len(), seconds })
}

/// One labelled object's COCO annotation: id, RLE, area, box.
type Annotated = (u16, coco::Rle, u64, [f64; 4]);

/// Makes composite `index` and its objects' COCO annotations.
fn make_annotated(
    job: &CompositeJob,
    index: usize,
    out: &Path,
    (cutouts, backgrounds): &(Cache<RgbaImage>, Cache<RgbImage>),
    bar: &ProgressBar,
) -> Result<(Made, Vec<Annotated>)> {
    let (w, h) = (job.config.width as usize, job.config.height as usize);
    let m = make_one(job, index, out, cutouts, backgrounds)?;
    let anns = m
        .objects
        .iter()
        .filter_map(|&(id, _, bbox)| coco::annotation(&m.mask, w, h, id, bbox).map(|(rle, area, bbox)| (id, rle, area, bbox)))
        .collect();
    bar.inc(1);
    Ok((m, anns))
}

/// One COCO image per rendering of the composite, each with every object's annotation.
fn add_to_coco(coco: &mut coco::Dataset, m: &Made, anns: &[Annotated], width: u32, height: u32) {
    for file in &m.images {
        let image_id = coco.images.len() as u64 + 1;
        coco.images.push(coco::Image { id: image_id, file_name: file.clone(), width, height });
        for (id, rle, area, bbox) in anns {
            let category_id = m.objects.iter().find(|o| o.0 == *id).unwrap().1;
            coco.annotations.push(coco::Annotation {
                id: coco.annotations.len() as u64 + 1,
                image_id,
                category_id,
                segmentation: rle.clone(),
                area: *area,
                bbox: *bbox,
                iscrowd: 0,
            });
        }
    }
}

fn write_manifest(job: &CompositeJob, out: &Path, counts: ManifestCounts) -> Result<()> {
    let mut by_reason = BTreeMap::new();
    for r in &job.rejected {
        *by_reason.entry(serde_json::to_value(r.reason)?.as_str().unwrap_or("").to_string()).or_default() += 1;
    }
    let manifest = Manifest {
        tool: format!("arsynth {}", env!("CARGO_PKG_VERSION")),
        config: &job.config,
        cutouts: job.cutouts_root.display().to_string(),
        backgrounds: job.backgrounds_root.display().to_string(),
        counts,
        rejected_by_reason: by_reason,
        categories: &job.categories,
        attributions: &job.attributions,
    };
    write_atomic(&out.join(MANIFEST_FILE), &serde_json::to_vec_pretty(&manifest)?)
}
