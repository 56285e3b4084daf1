//! Points of a capture without depth, triangulated from its images with their known poses:
//! corners (Shi–Tomasi) in each frame, matched between frames a few apart by the normalized
//! cross-correlation of their patches along the epipolar line (the poses give it), kept when
//! the match is mutual and unambiguous, then triangulated and kept when they re-project
//! within a pixel and a half in both frames and the rays meet at a useful angle.

use super::super::{frames::undistorted_rgb, Capture, CaptureFrame};
use crate::conventions::Intrinsics;
use anyhow::{bail, Result};
use glam::{DMat3, DVec2, DVec3};
use rayon::prelude::*;

/// Frames used at most, evenly spread; images are worked on at most this wide.
const MAX_FRAMES: usize = 80;
const MAX_SIDE: u32 = 960;
/// Patch half side (an 11 × 11 patch), corners kept per 32 × 32 tile.
const HALF: i32 = 5;
const TILE: u32 = 32;
const PER_TILE: usize = 4;
/// Side of the cells corners are bucketed in, to find those near an epipolar line.
const CELL: f64 = 16.0;
/// A match: correlation at least this, better than the runner-up by this, within this many
/// pixels of the epipolar line.
const MIN_NCC: f32 = 0.85;
const MIN_MARGIN: f32 = 0.04;
const LINE_PX: f64 = 1.5;
/// A triangulated point: re-projection error at most, ray angle at least.
const MAX_REPROJECTION_PX: f64 = 1.5;
const MIN_ANGLE_DEG: f64 = 4.0;
/// Frames ahead each frame is matched with.
const PARTNERS: usize = 6;

/// A frame prepared for matching: grey levels, its camera at the working size, corners and
/// their normalized patches.
struct View {
    k: Intrinsics,
    world_from_camera: glam::DMat4,
    size: (u32, u32),
    corners: Vec<DVec2>,
    patches: Vec<[f32; ((2 * HALF + 1) * (2 * HALF + 1)) as usize]>,
    /// Corner indices by `CELL`-pixel cell, row-major.
    cells: Vec<Vec<u32>>,
}

impl View {
    fn cols(&self) -> usize {
        (self.size.0 as f64 / CELL).ceil() as usize
    }

    /// The corners within `LINE_PX` of the line through `p` along unit `dir`: the cells it
    /// crosses inside the image (the line clipped to it first), and their neighbours.
    fn near_line(&self, p: DVec2, dir: DVec2) -> impl Iterator<Item = usize> + '_ {
        let (w, h) = (self.size.0 as f64, self.size.1 as f64);
        let mut visited = std::collections::BTreeSet::new();
        if let Some((t0, t1)) = clip_line(p, dir, DVec2::splat(-CELL), DVec2::new(w + CELL, h + CELL)) {
            let steps = ((t1 - t0) / (CELL * 0.5)).ceil() as i64;
            for k in 0..=steps {
                let q = p + dir * (t0 + k as f64 * CELL * 0.5);
                let (cx, cy) = ((q.x / CELL).floor() as i64, (q.y / CELL).floor() as i64);
                for (dx, dy) in [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)] {
                    let (x, y) = (cx + dx, cy + dy);
                    if x >= 0 && y >= 0 && (x as usize) < self.cols() && ((y as f64) * CELL) < h {
                        visited.insert(y as usize * self.cols() + x as usize);
                    }
                }
            }
        }
        visited.into_iter().flat_map(move |c| self.cells[c].iter().map(|&i| i as usize)).filter(move |&j| {
            let off = self.corners[j] - p;
            (off.x * dir.y - off.y * dir.x).abs() <= LINE_PX
        })
    }
}

/// The stretch of the line `p + t·dir` inside the rectangle [lo, hi] (Liang–Barsky): its
/// entry and exit `t`, or `None` when it misses.
fn clip_line(p: DVec2, dir: DVec2, lo: DVec2, hi: DVec2) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for (o, d, a, b) in [(p.x, dir.x, lo.x, hi.x), (p.y, dir.y, lo.y, hi.y)] {
        if d.abs() < 1e-12 {
            if o < a || o > b {
                return None;
            }
            continue;
        }
        let (mut ta, mut tb) = ((a - o) / d, (b - o) / d);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        (t0, t1) = (t0.max(ta), t1.min(tb));
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Triangulated points (in the capture's own world and units), each with the two frames
/// (indices into `Capture::frames`) that saw it.
pub(crate) struct Triangulated {
    pub points: Vec<DVec3>,
    pub seen_from: Vec<[usize; 2]>,
}

/// The triangulated points of `capture`.
pub(crate) fn triangulate(capture: &Capture, progress: bool) -> Result<Triangulated> {
    let frames: Vec<(usize, &CaptureFrame)> = capture.frames.iter().enumerate().filter(|(_, f)| f.image.is_some()).collect();
    let step = frames.len().div_ceil(MAX_FRAMES).max(1);
    let picked: Vec<(usize, &CaptureFrame)> = frames.into_iter().step_by(step).collect();
    if picked.len() < 2 {
        bail!("finding planes without depth needs at least 2 frames with images, the capture has {}", picked.len());
    }
    let bar = crate::progress::bar(progress, picked.len() * 2, "triangulating", "steps");
    let views: Vec<View> = picked
        .par_iter()
        .map(|(_, f)| {
            let v = view(f);
            bar.inc(1);
            v
        })
        .collect::<Result<_>>()?;
    let pairs: Vec<(usize, usize)> =
        (0..views.len()).flat_map(|a| (a + 1..(a + 1 + PARTNERS).min(views.len())).map(move |b| (a, b))).collect();
    let points: Vec<Vec<DVec3>> = pairs
        .par_iter()
        .map(|&(a, b)| {
            let p = match_pair(&views[a], &views[b]);
            bar.inc(1);
            p
        })
        .collect();
    bar.finish_and_clear();
    let mut out = Triangulated { points: Vec::new(), seen_from: Vec::new() };
    for (&(a, b), found) in pairs.iter().zip(points) {
        out.seen_from.extend(std::iter::repeat_n([picked[a].0, picked[b].0], found.len()));
        out.points.extend(found);
    }
    Ok(out)
}

fn view(f: &CaptureFrame) -> Result<View> {
    let (rgb, w, h) = undistorted_rgb(f)?;
    let scale = (MAX_SIDE as f64 / w.max(h) as f64).min(1.0);
    let (sw, sh) = (((w as f64 * scale).round() as u32).max(1), ((h as f64 * scale).round() as u32).max(1));
    let img = image::RgbImage::from_raw(w, h, rgb).expect("size");
    let grey = image::imageops::grayscale(&img);
    let grey = if scale < 1.0 { image::imageops::resize(&grey, sw, sh, image::imageops::FilterType::Triangle) } else { grey };
    let k = f.k.scaled((w, h), (sw, sh));
    let g: Vec<f32> = grey.pixels().map(|p| p.0[0] as f32 / 255.0).collect();
    let corners = corners(&g, sw as usize, sh as usize);
    let mut kept = Vec::with_capacity(corners.len());
    let mut patches = Vec::with_capacity(corners.len());
    for c in corners {
        if let Some(p) = patch(&g, sw as usize, c) {
            kept.push(DVec2::new(c.0 as f64 + 0.5, c.1 as f64 + 0.5));
            patches.push(p);
        }
    }
    let cols = (sw as f64 / CELL).ceil() as usize;
    let mut cells = vec![Vec::new(); cols * (sh as f64 / CELL).ceil() as usize];
    for (i, c) in kept.iter().enumerate() {
        cells[(c.y / CELL) as usize * cols + (c.x / CELL) as usize].push(i as u32);
    }
    Ok(View { k, world_from_camera: f.world_from_camera, size: (sw, sh), corners: kept, patches, cells })
}

/// Shi–Tomasi corners (the smaller eigenvalue of the 5 × 5 structure tensor), the strongest
/// few of each tile, away from the border.
fn corners(g: &[f32], w: usize, h: usize) -> Vec<(usize, usize)> {
    let mut gx = vec![0f32; w * h];
    let mut gy = vec![0f32; w * h];
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            gx[i] = (g[i + 1] - g[i - 1]) * 0.5;
            gy[i] = (g[i + w] - g[i - w]) * 0.5;
        }
    }
    let r = 2usize;
    let margin = HALF as usize + 2;
    let mut response = vec![0f32; w * h];
    for y in margin..h.saturating_sub(margin) {
        for x in margin..w.saturating_sub(margin) {
            let (mut a, mut b, mut c) = (0f32, 0f32, 0f32);
            for yy in y - r..=y + r {
                for xx in x - r..=x + r {
                    let i = yy * w + xx;
                    a += gx[i] * gx[i];
                    b += gx[i] * gy[i];
                    c += gy[i] * gy[i];
                }
            }
            response[y * w + x] = 0.5 * (a + c - ((a - c) * (a - c) + 4.0 * b * b).sqrt());
        }
    }
    let floor = response.iter().copied().fold(0f32, f32::max) * 0.01;
    let mut out = Vec::new();
    for ty in (0..h).step_by(TILE as usize) {
        for tx in (0..w).step_by(TILE as usize) {
            let mut tile: Vec<(f32, usize, usize)> = Vec::new();
            for y in ty..(ty + TILE as usize).min(h) {
                for x in tx..(tx + TILE as usize).min(w) {
                    let v = response[y * w + x];
                    if v > floor && local_max(&response, w, h, x, y) {
                        tile.push((v, x, y));
                    }
                }
            }
            tile.sort_by(|a, b| b.0.total_cmp(&a.0));
            out.extend(tile.into_iter().take(PER_TILE).map(|(_, x, y)| (x, y)));
        }
    }
    out
}

fn local_max(r: &[f32], w: usize, h: usize, x: usize, y: usize) -> bool {
    let v = r[y * w + x];
    for yy in y.saturating_sub(3)..(y + 4).min(h) {
        for xx in x.saturating_sub(3)..(x + 4).min(w) {
            if (xx, yy) != (x, y) && r[yy * w + xx] >= v {
                return false;
            }
        }
    }
    true
}

/// The zero-mean, unit-norm patch around `c`; `None` when it is flat.
fn patch(g: &[f32], w: usize, c: (usize, usize)) -> Option<[f32; ((2 * HALF + 1) * (2 * HALF + 1)) as usize]> {
    let mut p = [0f32; ((2 * HALF + 1) * (2 * HALF + 1)) as usize];
    let mut k = 0;
    for dy in -HALF..=HALF {
        for dx in -HALF..=HALF {
            p[k] = g[(c.1 as i32 + dy) as usize * w + (c.0 as i32 + dx) as usize];
            k += 1;
        }
    }
    let mean = p.iter().sum::<f32>() / p.len() as f32;
    p.iter_mut().for_each(|v| *v -= mean);
    let norm = p.iter().map(|v| v * v).sum::<f32>().sqrt();
    if norm < 0.02 {
        return None;
    }
    p.iter_mut().for_each(|v| *v /= norm);
    Some(p)
}

/// The camera centre and the world ray through pixel `uv`.
fn ray(v: &View, uv: DVec2) -> (DVec3, DVec3) {
    let o = v.world_from_camera.transform_point3(DVec3::ZERO);
    (o, v.world_from_camera.transform_vector3(v.k.ray(uv)).normalize())
}

/// The epipolar line of `uv` (in `a`) in `b`, as (point, unit direction) in `b`'s pixels;
/// `None` when `a`'s camera is behind `b`'s.
fn epipolar(a: &View, b: &View, uv: DVec2) -> Option<(DVec2, DVec2)> {
    let (o, d) = ray(a, uv);
    let to_b = b.world_from_camera.inverse();
    let project = |p: DVec3| b.k.project(to_b.transform_point3(p));
    // Points of the ray from a fiftieth of the baseline to 30,000 times it (the capture's
    // units are any): their images lie on the line.
    let base = (o - b.world_from_camera.w_axis.truncate()).length().max(1e-12);
    let near = (0..40).map(|i| base * 0.02 * 1.3f64.powi(i)).filter_map(|t| project(o + d * t)).collect::<Vec<_>>();
    let (p, q) = (*near.first()?, *near.last()?);
    let dir = (q - p).normalize_or_zero();
    (dir != DVec2::ZERO).then_some((p, dir))
}

fn best_along(a: &View, b: &View, i: usize) -> Option<usize> {
    let (p, dir) = epipolar(a, b, a.corners[i])?;
    let (mut best, mut second, mut at) = (f32::MIN, f32::MIN, None);
    for j in b.near_line(p, dir) {
        let s: f32 = a.patches[i].iter().zip(&b.patches[j]).map(|(x, y)| x * y).sum();
        if s > best {
            (second, best, at) = (best, s, Some(j));
        } else if s > second {
            second = s;
        }
    }
    (best >= MIN_NCC && best - second >= MIN_MARGIN).then_some(at?)
}

/// The points two views agree on.
fn match_pair(a: &View, b: &View) -> Vec<DVec3> {
    let axes = |v: &View| DMat3::from_mat4(v.world_from_camera) * -DVec3::Z;
    if axes(a).dot(axes(b)) < 40f64.to_radians().cos() {
        return Vec::new();
    }
    let mut out = Vec::new();
    for i in 0..a.corners.len() {
        let Some(j) = best_along(a, b, i) else { continue };
        if best_along(b, a, j) != Some(i) {
            continue;
        }
        if let Some(p) = intersect(a, b, a.corners[i], b.corners[j]) {
            out.push(p);
        }
    }
    out
}

/// The midpoint of the closest points of the two rays, when both see it in front, it
/// re-projects near both pixels and the rays meet at a useful angle.
fn intersect(a: &View, b: &View, ua: DVec2, ub: DVec2) -> Option<DVec3> {
    let ((oa, da), (ob, db)) = (ray(a, ua), ray(b, ub));
    let cos = da.dot(db);
    if cos > MIN_ANGLE_DEG.to_radians().cos() {
        return None;
    }
    let w0 = oa - ob;
    let (bb, d, e) = (cos, da.dot(w0), db.dot(w0));
    let denom = 1.0 - bb * bb;
    let (s, t) = ((bb * e - d) / denom, (e - bb * d) / denom);
    if s <= 0.0 || t <= 0.0 {
        return None;
    }
    let p = (oa + da * s + ob + db * t) * 0.5;
    for (v, uv) in [(a, ua), (b, ub)] {
        let q = v.k.project(v.world_from_camera.inverse().transform_point3(p))?;
        if (q - uv).length() > MAX_REPROJECTION_PX {
            return None;
        }
    }
    Some(p)
}
