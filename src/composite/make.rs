//! Making one composite: its layout drawn from its own random stream (background crop,
//! pastes), occlusion resolved, the labels and masks from the layout, one rendering per
//! blending mode, every file written atomically (labels last) and recorded for the journal.

use super::paste::{self, BackgroundCrop, Coverage, Paste};
use super::{blend, inputs, output_labels, CompositeJob, CompositeLabels, DistractorRecord, ObjectRecord};
use crate::formats::coco;
use crate::io::codec::{encode_grey8, encode_mask, encode_rgb};
use crate::io::fs::portable_path;
use crate::io::fs::write_atomic;
use crate::io::journal::FileRecord;
use crate::io::layout::CompositeFiles;
use anyhow::Result;
use blend::Canvas;
use image::{RgbImage, RgbaImage};
use indicatif::ProgressBar;
use rand::seq::SliceRandom;
use rand::Rng;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Decoded images shared by the workers; bounded, so memory stays flat on big inputs.
pub(super) struct Cache<T> {
    map: Mutex<HashMap<PathBuf, Arc<T>>>,
    capacity: usize,
}

impl<T> Cache<T> {
    pub(super) fn new(capacity: usize) -> Self {
        Self { map: Mutex::new(HashMap::new()), capacity }
    }
    pub(super) fn get(&self, path: &Path, load: impl FnOnce(&Path) -> Result<T>) -> Result<Arc<T>> {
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

/// One composite made: its images, labelled objects, mask, dropped objects, files written.
pub(super) struct Made {
    pub images: Vec<String>,
    /// (id, COCO category id, visible bounds).
    pub objects: Vec<(u16, u32, [f64; 4])>,
    pub mask: Vec<u16>,
    pub dropped: usize,
    pub files: Vec<FileRecord>,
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

pub(super) fn make_one(
    job: &CompositeJob,
    index: usize,
    out: &Path,
    cutouts: &Cache<RgbaImage>,
    backgrounds: &Cache<RgbImage>,
) -> Result<Made> {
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
    let mut written = Vec::new();
    let mut write = |name: &str, bytes: Vec<u8>| -> Result<()> {
        written.push(FileRecord::of(name.to_string(), &bytes));
        write_atomic(&out.join(name), &bytes)
    };
    for mode in cfg.blend.modes() {
        let canvas = blend::render(&background, &visible, mode, cfg);
        let file = files.rgb(mode.name(), cfg.rgb_format);
        write(&file, encode_rgb(canvas.as_bytes(), w, h, cfg.rgb_format, cfg.jpeg_quality)?)?;
        images.push(file);
    }
    write(&files.mask, encode_mask(&occ.mask, w, h)?)?;
    write(&files.semantic, encode_grey8(&semantic, w, h)?)?;
    let distractors: Vec<DistractorRecord> = drawn
        .pastes
        .iter()
        .filter(|(p, _)| p.distractor)
        .map(|(p, _)| DistractorRecord {
            cutout: portable_path(job.distractors_root.as_deref().expect("distractors have a root"), &job.distractors[p.source].file),
            paste: p.clone(),
        })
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
            background: portable_path(&job.backgrounds_root, &drawn.bg_path),
            background_crop: drawn.crop,
            mask: files.mask.clone(),
            semantic: files.semantic.clone(),
        },
        objects: objects.clone(),
        distractors,
        dropped,
    };
    // Labels last: a composite with labels has all its files.
    write(&files.labels, serde_json::to_vec_pretty(&labels)?)?;
    let categories = objects.iter().map(|o| (o.id, job.categories.binary_search(&o.category).unwrap() as u32 + 1, o.bbox_mask)).collect();
    Ok(Made { images, objects: categories, mask: occ.mask, dropped, files: written })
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
        let mut paste = paste::sample_paste(&mut rng, cfg, source, distractor, img.width(), img.height());
        paste.order = pastes.len();
        pastes.push((paste, img));
    }
    let coverages: Vec<Coverage> = pastes.iter().map(|(p, img)| paste::coverage(img, &p.image_from_cutout, w, h)).collect();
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
        let mask = paste::instance_mask(&covs, &kept_ids, w, h);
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
            cutout: portable_path(&job.cutouts_root, &c.file),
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

/// One labelled object's COCO annotation: id, RLE, area, box.
pub(super) type Annotated = (u16, coco::Rle, u64, [f64; 4]);

/// Makes composite `index` and its objects' COCO annotations.
pub(super) fn make_annotated(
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
