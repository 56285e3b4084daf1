//! MobilePose training targets (paper §3.2, MediaPipe's one-stage layout) and the
//! one-stage decoder that turns a heatmap and displacement fields back into boxes.
//!
//! Grid coordinates: a point at pixel (u, v) is at `(u/W·cols, v/H·rows)` in the
//! heatmap grid, and cell (col, row) is the grid point (col, row), as MediaPipe's
//! decoder reads it (`keypoint = (cell + offset·offset_scale) / (cols, rows)` in
//! normalized image units).
//!
//! - heatmap (rows × cols): `max_i exp(−‖p − μᵢ‖² / 2σᵢ²)` over objects with visible pixels,
//!   μᵢ the projected box centre
//!   (fraction kept), σᵢ = `sigma_scale` × the longer side of the object's projected
//!   box, in cells (at least `sigma_min`);
//! - displacements (rows × cols × 16): for the object whose Gaussian is largest at p,
//!   `D_k(p) = x_k − p` for the 8 vertices, divided by `min(rows, cols)`; 0 where no
//!   object is;
//! - shape (H/4 × W/4 × 4): NOCS xyz (mean over the 4×4 block's pixels of its most
//!   frequent object) and segmentation (fraction of the block covered by objects).

use super::labels::ObjectLabel;
use crate::config::MobilePoseTargetConfig;
use crate::conventions::{Intrinsics, OrientedBox};
use crate::geometry::epnp;
use anyhow::{ensure, Result};
use glam::DVec2;
use serde::{Deserialize, Serialize};

/// Heatmap and displacement stride in pixels (MediaPipe: 30 × 40 for 640 × 480).
pub(crate) const HEATMAP_STRIDE: u32 = 16;
/// Shape target stride in pixels.
pub(crate) const SHAPE_STRIDE: u32 = 4;
pub(crate) const NUM_OFFSETS: usize = 16;

/// The three targets of one frame, row-major, channels last.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Targets {
    pub rows: usize,
    pub cols: usize,
    pub heatmap: Vec<f32>,
    pub offsets: Vec<f32>,
    pub shape_rows: usize,
    pub shape_cols: usize,
    pub shape: Vec<f32>,
}

pub(crate) fn grid_size(width: u32, height: u32) -> (usize, usize) {
    ((height / HEATMAP_STRIDE) as usize, (width / HEATMAP_STRIDE) as usize)
}

/// Targets from one frame's labels, mask and NOCS (as written by `generate`).
pub(crate) fn targets(
    objects: &[ObjectLabel],
    width: u32,
    height: u32,
    ids: &[u16],
    nocs: &[[f32; 3]],
    cfg: &MobilePoseTargetConfig,
) -> Result<Targets> {
    let (rows, cols) = grid_size(width, height);
    ensure!(rows > 0 && cols > 0, "image {width}×{height} is smaller than one {HEATMAP_STRIDE}-pixel heatmap cell");
    let n = (width * height) as usize;
    ensure!(ids.len() == n && nocs.len() == n, "mask or NOCS size does not match {width}×{height}");
    let to_grid = DVec2::new(cols as f64 / width as f64, rows as f64 / height as f64);
    // Objects hidden entirely (in view but no visible pixel) get no peak: nothing shows them.
    let peaks: Vec<Peak> = objects
        .iter()
        .filter(|o| o.pixels > 0)
        .map(|o| {
            let kp: Vec<DVec2> = o.keypoints_2d.iter().map(|p| DVec2::from_array(*p) * to_grid).collect();
            let [u0, v0, u1, v1] = o.bbox_projected;
            let long_side = ((u1 - u0) * to_grid.x).max((v1 - v0) * to_grid.y);
            Peak { centre: kp[0], sigma: (cfg.sigma_scale * long_side).max(cfg.sigma_min), vertices: std::array::from_fn(|k| kp[k + 1]) }
        })
        .collect();
    let (heatmap, offsets) = heatmap_and_offsets(&peaks, rows, cols);
    let (shape_rows, shape_cols) = ((height / SHAPE_STRIDE) as usize, (width / SHAPE_STRIDE) as usize);
    let shape = shape_target(ids, nocs, width as usize, shape_rows, shape_cols);
    Ok(Targets { rows, cols, heatmap, offsets, shape_rows, shape_cols, shape })
}

/// One object's heatmap peak and box vertices, in grid units.
struct Peak {
    centre: DVec2,
    sigma: f64,
    vertices: [DVec2; 8],
}

/// The heatmap (largest Gaussian at each cell) and the displacements to that object's vertices.
fn heatmap_and_offsets(peaks: &[Peak], rows: usize, cols: usize) -> (Vec<f32>, Vec<f32>) {
    let offset_scale = rows.min(cols) as f64;
    let mut heatmap = vec![0f32; rows * cols];
    let mut offsets = vec![0f32; rows * cols * NUM_OFFSETS];
    for row in 0..rows {
        for col in 0..cols {
            let p = DVec2::new(col as f64, row as f64);
            let best = peaks
                .iter()
                .map(|pk| (-(p - pk.centre).length_squared() / (2.0 * pk.sigma * pk.sigma)).exp())
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let Some((i, value)) = best else { continue };
            let cell = row * cols + col;
            heatmap[cell] = value as f32;
            for (k, v) in peaks[i].vertices.iter().enumerate() {
                let d = (*v - p) / offset_scale;
                offsets[cell * NUM_OFFSETS + 2 * k] = d.x as f32;
                offsets[cell * NUM_OFFSETS + 2 * k + 1] = d.y as f32;
            }
        }
    }
    (heatmap, offsets)
}

/// Per SHAPE_STRIDE² block: the mean NOCS of its most frequent object, and the share of it
/// objects cover.
fn shape_target(ids: &[u16], nocs: &[[f32; 3]], width: usize, shape_rows: usize, shape_cols: usize) -> Vec<f32> {
    let mut shape = vec![0f32; shape_rows * shape_cols * 4];
    let s = SHAPE_STRIDE as usize;
    let mut counts: Vec<(u16, u32)> = Vec::with_capacity(s * s);
    for r in 0..shape_rows {
        for c in 0..shape_cols {
            counts.clear();
            let mut covered = 0u32;
            for y in r * s..(r + 1) * s {
                for x in c * s..(c + 1) * s {
                    let id = ids[y * width + x];
                    if id == 0 {
                        continue;
                    }
                    covered += 1;
                    match counts.iter_mut().find(|e| e.0 == id) {
                        Some(e) => e.1 += 1,
                        None => counts.push((id, 1)),
                    }
                }
            }
            let out = &mut shape[(r * shape_cols + c) * 4..][..4];
            out[3] = covered as f32 / (s * s) as f32;
            let Some(&(major, count)) = counts.iter().max_by_key(|e| (e.1, std::cmp::Reverse(e.0))) else { continue };
            let mut sum = [0f64; 3];
            for y in r * s..(r + 1) * s {
                for x in c * s..(c + 1) * s {
                    let i = y * width + x;
                    if ids[i] == major {
                        for ch in 0..3 {
                            sum[ch] += nocs[i][ch] as f64;
                        }
                    }
                }
            }
            for ch in 0..3 {
                out[ch] = (sum[ch] / count as f64) as f32;
            }
        }
    }
    shape
}

/// Peak extraction settings of the decoder (MediaPipe's `local_max_distance` and
/// `heatmap_threshold`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DecoderConfig {
    /// A peak is the maximum of the (2·distance + 1)² window around it.
    pub local_max_distance: usize,
    pub heatmap_threshold: f32,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        Self { local_max_distance: 2, heatmap_threshold: 0.6 }
    }
}

/// One decoded object: heatmap value at its peak, the 9 keypoints in pixels (the
/// centre is the peak cell), and the EPnP box up to scale.
#[derive(Clone, Debug)]
pub struct Detection {
    pub score: f64,
    pub keypoints_2d: [DVec2; 9],
    pub box_up_to_scale: Option<OrientedBox>,
}

/// Peaks: cells that are the maximum of their window and at least the threshold.
pub(crate) fn peaks(heatmap: &[f32], rows: usize, cols: usize, cfg: &DecoderConfig) -> Vec<(usize, usize)> {
    let r = cfg.local_max_distance;
    let mut out = vec![];
    for row in 0..rows {
        for col in 0..cols {
            let v = heatmap[row * cols + col];
            if v < cfg.heatmap_threshold || !v.is_finite() {
                continue;
            }
            let is_max = (row.saturating_sub(r)..(row + r + 1).min(rows))
                .all(|y| (col.saturating_sub(r)..(col + r + 1).min(cols)).all(|x| heatmap[y * cols + x] <= v));
            if is_max {
                out.push((row, col));
            }
        }
    }
    out
}

/// A one-stage model's two heads, row-major, channels last: the heatmap (rows × cols) and
/// the displacement fields (rows × cols × 16).
#[derive(Clone, Copy, Debug)]
pub struct Heads<'a> {
    pub heatmap: &'a [f32],
    pub offsets: &'a [f32],
    pub rows: usize,
    pub cols: usize,
}

/// MediaPipe's `DecodeByPeak`, then EPnP: vertices = peak + displacement·offset_scale, in
/// pixels of a `width × height` image with intrinsics `k`.
pub fn decode(heads: &Heads, width: u32, height: u32, k: &Intrinsics, cfg: &DecoderConfig) -> Vec<Detection> {
    let Heads { heatmap, offsets, rows, cols } = *heads;
    let offset_scale = rows.min(cols) as f64;
    let to_pixels = DVec2::new(width as f64 / cols as f64, height as f64 / rows as f64);
    peaks(heatmap, rows, cols, cfg)
        .into_iter()
        .map(|(row, col)| {
            let cell = row * cols + col;
            let p = DVec2::new(col as f64, row as f64);
            let mut kp = [p * to_pixels; 9];
            for (k, out) in kp[1..].iter_mut().enumerate() {
                let d = DVec2::new(offsets[cell * NUM_OFFSETS + 2 * k] as f64, offsets[cell * NUM_OFFSETS + 2 * k + 1] as f64);
                *out = (p + d * offset_scale) * to_pixels;
            }
            Detection { score: heatmap[cell] as f64, keypoints_2d: kp, box_up_to_scale: epnp::solve_box(&kp, k) }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peaks_respect_window_and_threshold() {
        let (rows, cols) = (5, 6);
        let mut h = vec![0f32; rows * cols];
        h[2 * cols + 2] = 0.9;
        h[2 * cols + 3] = 0.8; // inside the first peak's window: not a peak
        h[4 * cols + 5] = 0.5; // below the threshold
        let cfg = DecoderConfig { local_max_distance: 1, heatmap_threshold: 0.6 };
        assert_eq!(peaks(&h, rows, cols, &cfg), vec![(2, 2)]);
        let cfg = DecoderConfig { local_max_distance: 1, heatmap_threshold: 0.4 };
        assert_eq!(peaks(&h, rows, cols, &cfg), vec![(2, 2), (4, 5)]);
    }
}
