//! A capture's points in a grid of 2 cm voxels, counting per voxel the points and those on a
//! horizontal surface (from the depth map's own normals; points without normals count as
//! horizontal candidates, and the free surface then comes from where they agree on a height).

use super::super::{Capture, DepthMap, DepthSource};
use crate::conventions::Intrinsics;
use anyhow::{Context, Result};
use glam::{DVec2, DVec3};
use std::collections::BTreeMap;

/// Voxel side, metres.
pub(crate) const VOXEL_M: f64 = 0.02;
/// Depth beyond which LiDAR (and phone depth) is too noisy to find a surface.
const MAX_DEPTH_M: f32 = 5.0;
const MIN_DEPTH_M: f32 = 0.15;
/// A depth-map point is on a horizontal surface when its normal is within this of up.
const HORIZONTAL_DEG: f64 = 15.0;
/// Frames of depth fused at most (evenly spread over the capture).
const MAX_DEPTH_FRAMES: usize = 400;

/// Per voxel: its points, those on a horizontal surface, and the sum of their positions (a
/// plane's height and tilt come from their means, finer than the voxel).
#[derive(Clone, Copy, Default)]
pub(crate) struct Cell {
    pub points: u32,
    pub horizontal: u32,
    pub horizontal_sum: DVec3,
}

impl Cell {
    /// The mean of its horizontal points.
    pub(crate) fn horizontal_mean(&self) -> Option<DVec3> {
        (self.horizontal > 0).then(|| self.horizontal_sum / self.horizontal as f64)
    }
}

/// In a `BTreeMap`: walked in the same order every run, so that sums over it (a plane's
/// height) are the same to the last bit.
#[derive(Default)]
pub(crate) struct Voxels {
    pub cells: BTreeMap<(i32, i32, i32), Cell>,
}

impl Voxels {
    pub(crate) fn len(&self) -> usize {
        self.cells.len()
    }

    pub(crate) fn index(p: DVec3) -> (i32, i32, i32) {
        let v = p / VOXEL_M;
        (v.x.floor() as i32, v.y.floor() as i32, v.z.floor() as i32)
    }

    fn add(&mut self, p: DVec3, horizontal: bool) {
        let e = self.cells.entry(Voxels::index(p)).or_default();
        e.points += 1;
        if horizontal {
            e.horizontal += 1;
            e.horizontal_sum += p;
        }
    }
}

/// Points without normals (a point cloud, triangulated features).
pub(crate) fn from_points(points: &[DVec3]) -> Voxels {
    let mut v = Voxels::default();
    for p in points.iter().filter(|p| p.is_finite()) {
        v.add(*p, true);
    }
    v
}

/// Every high-confidence depth pixel of (up to `MAX_DEPTH_FRAMES`) frames, back-projected
/// through its frame's pose, in voxels.
pub(crate) fn from_depth(capture: &Capture, progress: bool, notes: &mut Vec<String>) -> Result<Voxels> {
    let mut v = Voxels::default();
    for (p, horizontal) in depth_points(capture, progress, notes)? {
        v.add(p, horizontal);
    }
    Ok(v)
}

/// Every high-confidence depth pixel of (up to `MAX_DEPTH_FRAMES`) frames, back-projected
/// through its frame's pose, each with whether its surface is horizontal (+y up).
pub(crate) fn depth_points(capture: &Capture, progress: bool, notes: &mut Vec<String>) -> Result<Vec<(DVec3, bool)>> {
    use rayon::prelude::*;
    let with_depth: Vec<_> = capture.frames.iter().filter(|f| f.depth.is_some()).collect();
    let step = with_depth.len().div_ceil(MAX_DEPTH_FRAMES).max(1);
    let picked: Vec<_> = with_depth.iter().step_by(step).collect();
    if step > 1 {
        notes.push(format!("depth of {} of {} frames fused (every {step}th)", picked.len(), with_depth.len()));
    }
    let bar = crate::progress::bar(progress, picked.len(), "reading depth", "frames");
    let clouds: Vec<Result<Vec<(DVec3, bool)>>> = picked
        .par_iter()
        .map(|f| {
            let depth = read(f.depth.as_ref().expect("filtered"))?;
            let k = f.k.scaled(f.size, (depth.width, depth.height));
            let points = back_project(&depth, &k, &f.world_from_camera);
            bar.inc(1);
            Ok(points)
        })
        .collect();
    bar.finish_and_clear();
    Ok(clouds.into_iter().collect::<Result<Vec<_>>>()?.into_iter().flatten().collect())
}

/// A depth map, from wherever the capture keeps it.
pub(crate) fn read(source: &DepthSource) -> Result<DepthMap> {
    match source {
        DepthSource::PngMm { depth, confidence } => {
            let (w, h, mm) = crate::io::codec::read_mask(depth).with_context(|| format!("reading depth {}", depth.display()))?;
            let confidence = match confidence {
                Some(c) => {
                    let img = image::open(c).with_context(|| format!("reading confidence {}", c.display()))?.to_luma8();
                    anyhow::ensure!(img.dimensions() == (w, h), "confidence {} is not {w}×{h} as its depth", c.display());
                    img.into_raw()
                }
                None => vec![2; (w * h) as usize],
            };
            Ok(DepthMap { width: w, height: h, metres: mm.iter().map(|&v| v as f32 * 1e-3).collect(), confidence })
        }
        DepthSource::Record3d { archive, depth, confidence, size } => {
            super::super::formats::record3d::read_depth(archive, depth, confidence.as_deref(), *size)
        }
    }
}

/// The confident pixels of `depth` as world points, each with whether its surface is
/// horizontal (its normal from the neighbouring pixels within `HORIZONTAL_DEG` of +y).
fn back_project(depth: &DepthMap, k: &Intrinsics, world_from_camera: &glam::DMat4) -> Vec<(DVec3, bool)> {
    let (w, h) = (depth.width as usize, depth.height as usize);
    let at = |x: usize, y: usize| -> Option<DVec3> {
        let i = y * w + x;
        let d = depth.metres[i];
        (depth.confidence[i] >= 2 && (MIN_DEPTH_M..=MAX_DEPTH_M).contains(&d))
            .then(|| world_from_camera.transform_point3(k.unproject(DVec2::new(x as f64 + 0.5, y as f64 + 0.5), d as f64)))
            .filter(|p| p.is_finite())
    };
    let cos = HORIZONTAL_DEG.to_radians().cos();
    let mut out = Vec::with_capacity(w * h / 2);
    for y in 0..h.saturating_sub(2) {
        for x in 0..w.saturating_sub(2) {
            let Some(p) = at(x, y) else { continue };
            let normal = match (at(x + 2, y), at(x, y + 2)) {
                (Some(a), Some(b)) if (a - p).length() < 0.1 && (b - p).length() < 0.1 => (a - p).cross(b - p).normalize_or_zero(),
                _ => DVec3::ZERO,
            };
            out.push((p, normal.y.abs() > cos));
        }
    }
    out
}
