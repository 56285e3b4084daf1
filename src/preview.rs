//! `arsynth preview`: renders a few frames of one scene exactly as `generate` would and
//! lays them out as a contact sheet: RGB with projected box wireframes and keypoint numbers,
//! mask overlay with mask boxes, NOCS, depth. One PNG per scene; no dataset is written.

use crate::conventions::BOX_EDGES;
use crate::generate::{composite_frame, decode_background, Job, PreparedRenderer};
use crate::labels::{frame_labels, FrameLabels, LabelInput};
use crate::render::GpuContext;
use anyhow::{bail, Context, Result};
use image::{Rgb, RgbImage};
use std::path::{Path, PathBuf};

/// 3×5 glyphs for the digits 0–9, rows top to bottom, 3 bits per row.
const DIGITS: [[u8; 5]; 10] = [
    [7, 5, 5, 5, 7],
    [2, 6, 2, 2, 7],
    [7, 1, 7, 4, 7],
    [7, 1, 7, 1, 7],
    [5, 5, 7, 1, 1],
    [7, 4, 7, 1, 7],
    [7, 4, 7, 5, 7],
    [7, 1, 1, 1, 1],
    [7, 5, 7, 5, 7],
    [7, 5, 7, 1, 7],
];

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// A line from a to b (pixel coordinates, continuous), `thickness` pixels wide.
pub fn draw_line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: [u8; 3], thickness: i64) {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    if !len.is_finite() || len > 1e5 {
        return;
    }
    let steps = (len.ceil() as usize).max(1) * 2;
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let x = a[0] + (b[0] - a[0]) * t;
        let y = a[1] + (b[1] - a[1]) * t;
        for dy in 0..thickness {
            for dx in 0..thickness {
                put(img, x.floor() as i64 + dx - thickness / 2, y.floor() as i64 + dy - thickness / 2, c);
            }
        }
    }
}

fn draw_number(img: &mut RgbImage, n: usize, x: i64, y: i64, c: [u8; 3], scale: i64) {
    let digits: Vec<usize> = n.to_string().bytes().map(|b| (b - b'0') as usize).collect();
    for (k, d) in digits.iter().enumerate() {
        for (row, bits) in DIGITS[*d].iter().enumerate() {
            for col in 0..3 {
                if bits >> (2 - col) & 1 == 1 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            put(img, x + (k as i64 * 4 + col) * scale + sx, y + row as i64 * scale + sy, c);
                        }
                    }
                }
            }
        }
    }
}

fn id_color(id: u16) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 8] =
        [[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230]];
    PALETTE[(id as usize - 1) % PALETTE.len()]
}

fn turbo(t: f32) -> [u8; 3] {
    // A compact approximation of the Turbo colour map.
    let t = t.clamp(0.0, 1.0);
    let r = 0.1357 + t * (4.5974 - t * (42.3277 - t * (130.5887 - t * (150.5666 - t * 58.1375))));
    let g = 0.0914 + t * (2.1856 + t * (4.8052 - t * (14.0195 - t * (4.2109 + t * 2.7747))));
    let b = 0.1067 + t * (12.5925 - t * (60.1097 - t * (109.0745 - t * (88.5066 - t * 26.8183))));
    [r, g, b].map(|v| (v.clamp(0.0, 1.0) * 255.0) as u8)
}

/// Draws the labelled boxes (wireframe, front face red) and numbered keypoints.
pub fn draw_labels(img: &mut RgbImage, labels: &FrameLabels) {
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

pub struct PreviewResult {
    pub path: PathBuf,
    pub frames: usize,
    pub labels: Vec<FrameLabels>,
}

/// The first planned sequence of scene `scene_index` and `count` of its frame indices,
/// spread evenly, first and last included.
fn pick_frames(job: &Job, scene_index: usize, count: usize) -> Result<(&crate::generate::SequencePlan, Vec<usize>)> {
    let plan = job.plans.iter().find(|p| p.scene == scene_index).context("the scene has no planned sequence")?;
    if count == 0 {
        bail!("preview needs at least one frame");
    }
    let (n, len) = (count.min(plan.frames.len()), plan.frames.len());
    Ok((plan, (0..n).map(|i| if n == 1 { 0 } else { i * (len - 1) / (n - 1) }).collect()))
}

/// Writes a sheet as `out_dir/name` (PNG, atomically).
fn write_sheet(sheet: &RgbImage, out_dir: &Path, name: &str) -> Result<PathBuf> {
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let path = out_dir.join(name);
    let mut png = Vec::new();
    sheet.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).context("encoding the sheet")?;
    crate::output::write_atomic(&path, &png)?;
    Ok(path)
}

/// Renders `count` frames of the first sequence of scene `scene_index` into a contact sheet.
pub fn preview(job: &Job, scene_index: usize, count: usize, out_dir: &Path) -> Result<PreviewResult> {
    let (plan, picks) = pick_frames(job, scene_index, count)?;
    let scene = &job.scenes[scene_index];
    let n = picks.len();
    let ctx = GpuContext::new(job.config.render.backend)?;
    let mut renderer = PreparedRenderer::new(ctx, job, scene.width, scene.height)?;
    let (w, h) = (scene.width, scene.height);
    let mut sheet = RgbImage::new(w * 4, h * n as u32);
    let mut all_labels = Vec::new();
    for (row, &pick) in picks.iter().enumerate() {
        let scene_frame = plan.frames[pick];
        let background = decode_background(&scene.frames[scene_frame].image, w, h, job.config.camera.enabled)?;
        let out = renderer.render(job, plan, scene_frame)?;
        let (rgb, _) = composite_frame(job, plan, pick, scene_frame, background, &out);
        let labels = frame_labels(&LabelInput {
            scene,
            sequence: &plan.name,
            index: pick,
            scene_frame,
            image_file: String::new(),
            objects: &plan.objects,
            meshes: &job.meshes,
            ids: &out.ids,
            solo_pixels: &out.solo_pixels,
        mesh_bounds: &out.mesh_bounds,
        });
        let mut rgb_tile = RgbImage::from_raw(w, h, rgb.clone()).expect("size");
        draw_labels(&mut rgb_tile, &labels);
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
        let valid: Vec<f32> = out.depth.iter().copied().filter(|d| *d > 0.0).collect();
        let (dmin, dmax) = valid.iter().fold((f32::MAX, f32::MIN), |(a, b), &d| (a.min(d), b.max(d)));
        let depth_tile = RgbImage::from_fn(w, h, |x, y| {
            let d = out.depth[(y * w + x) as usize];
            if d <= 0.0 {
                Rgb([0, 0, 0])
            } else {
                Rgb(turbo((d - dmin) / (dmax - dmin).max(1e-6)))
            }
        });
        for (col, tile) in [rgb_tile, mask_tile, nocs_tile, depth_tile].iter().enumerate() {
            image::imageops::replace(&mut sheet, tile, (col as u32 * w) as i64, (row as u32 * h) as i64);
        }
        all_labels.push(labels);
    }
    let path = write_sheet(&sheet, out_dir, &format!("{}.preview.png", scene.name))?;
    Ok(PreviewResult { path, frames: n, labels: all_labels })
}

/// A side-by-side sheet: per row one frame rendered with realism off (`plain`) and on
/// (`job`); the two jobs must share their placements (same seed, scenes and meshes).
pub fn realism_sheet(plain: &Job, job: &Job, scene_index: usize, count: usize, out_dir: &Path, name: &str) -> Result<PathBuf> {
    let (plan, picks) = pick_frames(job, scene_index, count)?;
    let (plain_plan, _) = pick_frames(plain, scene_index, count)?;
    let scene = &job.scenes[scene_index];
    let n = picks.len();
    let (w, h) = (scene.width, scene.height);
    let mut on = PreparedRenderer::new(GpuContext::new(job.config.render.backend)?, job, w, h)?;
    let mut off = PreparedRenderer::new(GpuContext::new(plain.config.render.backend)?, plain, w, h)?;
    let mut sheet = RgbImage::new(w * 2, h * n as u32);
    for (row, &pick) in picks.iter().enumerate() {
        let scene_frame = plan.frames[pick];
        for (col, (j, p, r)) in [(plain, plain_plan, &mut off), (job, plan, &mut on)].into_iter().enumerate() {
            let background = decode_background(&scene.frames[scene_frame].image, w, h, j.config.camera.enabled)?;
            let out = r.render(j, p, scene_frame)?;
            let (rgb, _) = composite_frame(j, p, pick, scene_frame, background, &out);
            let tile = RgbImage::from_raw(w, h, rgb).expect("size");
            image::imageops::replace(&mut sheet, &tile, (col as u32 * w) as i64, (row as u32 * h) as i64);
        }
    }
    write_sheet(&sheet, out_dir, &format!("{name}.realism.png"))
}
