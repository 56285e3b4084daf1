//! From voxels to free horizontal surfaces: the heights where horizontal points pile up are
//! the candidate planes; on each, the cells where its points were seen, closed over small
//! gaps, less the cells where anything stands on it (with a margin), split into connected
//! regions; each large enough region becomes a plane with its boundary and holes.

use super::cloud::{Voxels, VOXEL_M};
use super::{FoundObstacle, FoundPlane};
use glam::{DVec2, DVec3};
use image::{GrayImage, Luma};
use imageproc::contours::{find_contours, BorderType};
use imageproc::distance_transform::Norm;
use imageproc::region_labelling::{connected_components, Connectivity};
use std::collections::BTreeMap;

/// A height is a candidate plane when this share of all horizontal points (at least) lies
/// within a voxel of it, and it is the most of its neighbours within `PEAK_SPACING` voxels.
const MIN_PEAK_SHARE: f64 = 0.01;
const MIN_PEAK_POINTS: u32 = 200;
const PEAK_SPACING: i32 = 4;
/// What stands on a plane: points from 4 cm above it (beyond the depth's noise) up to
/// `OBSTACLE_TOP_M`, in a column of cells whose neighbourhood holds at least
/// `OBSTACLE_POINTS` of them, at least `OBSTACLE_SHARE` of the points seen on the plane
/// there, and `OBSTACLE_OVER_TYPICAL` times what a typical neighbourhood over the plane holds:
/// a stray noisy point over a well-seen floor, or the mismatches that triangulated points
/// scatter everywhere, are not an object; a bin's side, a wall or a chair leg is.
const OBSTACLE_FROM_M: f64 = 0.04;
const OBSTACLE_TOP_M: f64 = 1.8;
const OBSTACLE_POINTS: u32 = 3;
const OBSTACLE_SHARE: f64 = 0.05;
const OBSTACLE_OVER_TYPICAL: f64 = 4.0;
/// An obstacle hides what is behind it when it holds at least this many points, up to the
/// height under which all but this share of them lie.
const OBSTACLE_MIN_POINTS: u32 = 20;
const OBSTACLE_TOP_SHARE: f64 = 0.02;
/// Height of each prism an obstacle is stacked of.
const OBSTACLE_BAND_M: f64 = 0.04;
/// Kept clear around what stands on a plane, metres (beside the placement's own margin).
const CLEARANCE_M: f64 = 0.03;
/// Gaps between what stands on a plane closed up to this radius, metres.
const CLOSE_M: f64 = 0.06;
/// Gaps in the seen surface closed up to this radius, metres: LiDAR shadows, and the spaces
/// between the points triangulated on a plane (on the table-top test captures, 5 to 10 cm).
const SURFACE_CLOSE_M: f64 = 0.12;
/// Regions smaller than this are dropped (a bit of floor between chair legs): twice a
/// large shoe's footprint.
const MIN_AREA_M2: f64 = 0.06;
/// A peak whose points spread over more than this share beyond ±1 voxel is noisy, not a plane.
const MAX_SPREAD: f64 = 0.6;
/// A plane must be under the cameras by at least this much (a plane at eye height is a
/// shelf seen from the side, not a surface to stand shoes on).
const BELOW_CAMERAS_M: f64 = 0.1;

/// Every free horizontal surface in `voxels`, and what stands on each (the real objects that
/// may hide what is placed behind them); notes on what was dropped.
pub(crate) fn planes(voxels: &Voxels, cameras: &[DVec3], notes: &mut Vec<String>) -> (Vec<FoundPlane>, Vec<FoundObstacle>) {
    let mut histogram: BTreeMap<i32, u32> = BTreeMap::new();
    let mut heights: BTreeMap<i32, f64> = BTreeMap::new();
    for (&(_, y, _), cell) in &voxels.cells {
        *histogram.entry(y).or_default() += cell.horizontal;
        *heights.entry(y).or_default() += cell.horizontal_sum.y;
    }
    let total: u32 = histogram.values().sum();
    let lowest_camera = cameras.iter().map(|c| c.y).fold(f64::INFINITY, f64::min);
    let (mut found, mut obstacles) = (Vec::new(), Vec::new());
    for layer in peaks(&histogram, total) {
        let count = |d: i32| histogram.get(&(layer + d)).copied().unwrap_or(0) as f64;
        let near = count(-1) + count(0) + count(1);
        let spread = (count(-3) + count(-2) + count(2) + count(3)) / near.max(1.0);
        let height = (-1..=1).map(|d| heights.get(&(layer + d)).copied().unwrap_or(0.0)).sum::<f64>() / near.max(1.0);
        if spread > MAX_SPREAD {
            notes.push(format!("surface at y = {height:.2} m dropped: its points spread {:.0} % beyond ±2 cm (noisy)", 100.0 * spread));
            continue;
        }
        if height > lowest_camera - BELOW_CAMERAS_M {
            notes.push(format!("surface at y = {height:.2} m dropped: not below the cameras"));
            continue;
        }
        let masks = Masks::of(voxels, layer, height);
        let regions = masks.free_regions(voxels, notes);
        if !regions.is_empty() {
            obstacles.extend(masks.obstacles());
        }
        found.extend(regions);
    }
    found.sort_by(|a, b| b.area.total_cmp(&a.area));
    for (i, p) in found.iter_mut().enumerate() {
        p.id = format!("plane{i}");
    }
    (found.clone(), cut_under_planes(obstacles, &found))
}

/// `obstacles` with each prism that a found plane lies on (a bin's lid, a box's top) cut at
/// that plane's height: what stands on the lid is in view, not inside the bin's prism.
fn cut_under_planes(obstacles: Vec<FoundObstacle>, planes: &[FoundPlane]) -> Vec<FoundObstacle> {
    use crate::geometry::polygon::point_in_polygon;
    let meet = |a: &[DVec2], b: &[DVec2]| a.iter().any(|p| point_in_polygon(*p, b)) || b.iter().any(|p| point_in_polygon(*p, a));
    obstacles
        .into_iter()
        .filter_map(|mut o| {
            let lowest = planes
                .iter()
                .filter(|p| p.height > o.base && p.height < o.top && meet(&p.boundary, &o.footprint))
                .map(|p| p.height)
                .reduce(f64::min);
            o.top = lowest.unwrap_or(o.top);
            (o.top > o.base + 1e-6).then_some(o)
        })
        .collect()
}

/// The layers (voxel y) of the histogram's peaks, most points first.
fn peaks(histogram: &BTreeMap<i32, u32>, total: u32) -> Vec<i32> {
    let floor = (MIN_PEAK_SHARE * total as f64).max(MIN_PEAK_POINTS as f64);
    let at = |y: i32| histogram.get(&y).copied().unwrap_or(0);
    let mut peaks: Vec<i32> = histogram
        .keys()
        .copied()
        .filter(|&y| {
            let v = at(y);
            v as f64 >= floor && (-PEAK_SPACING..=PEAK_SPACING).all(|d| d == 0 || at(y + d) < v || (at(y + d) == v && d > 0))
        })
        .collect();
    peaks.sort_by_key(|&y| std::cmp::Reverse(at(y)));
    peaks
}

/// A grid of (x, z) cells over the voxels' extent.
struct Grid {
    x0: i32,
    z0: i32,
    width: u32,
    height: u32,
}

impl Grid {
    fn of(voxels: &Voxels) -> Grid {
        let (mut x0, mut x1, mut z0, mut z1) = (i32::MAX, i32::MIN, i32::MAX, i32::MIN);
        for &(x, _, z) in voxels.cells.keys() {
            (x0, x1, z0, z1) = (x0.min(x), x1.max(x), z0.min(z), z1.max(z));
        }
        // A margin of cells so every region is closed inside the grid.
        let pad = 8;
        Grid { x0: x0 - pad, z0: z0 - pad, width: (x1 - x0 + 1 + 2 * pad) as u32, height: (z1 - z0 + 1 + 2 * pad) as u32 }
    }

    fn pixel(&self, x: i32, z: i32) -> (u32, u32) {
        ((x - self.x0) as u32, (z - self.z0) as u32)
    }

    /// World (x, z) of a pixel's centre.
    fn world(&self, px: f64, pz: f64) -> DVec2 {
        DVec2::new((px + self.x0 as f64 + 0.5) * VOXEL_M, (pz + self.z0 as f64 + 0.5) * VOXEL_M)
    }
}

fn cells(m: f64) -> u8 {
    (m / VOXEL_M).ceil().clamp(1.0, 255.0) as u8
}

/// A column's standing points, by voxel layer: (layer, points).
type Stack = Vec<(i32, u32)>;
/// A column of cells over a plane: points on the plane, points standing on it, their stack.
type Column = (u32, u32, Stack);

/// A plane's layer of the grid: where its surface was seen, what stands on it (closed and
/// with its clearance), and how high each column's standing points reach.
struct Masks {
    grid: Grid,
    layer: i32,
    height: f64,
    seen: GrayImage,
    blocked: GrayImage,
    /// Per standing column: its standing points by voxel layer.
    stacks: BTreeMap<(i32, i32), Stack>,
}

impl Masks {
    fn of(voxels: &Voxels, layer: i32, height: f64) -> Masks {
        let grid = Grid::of(voxels);
        let (first, top) = (((height + OBSTACLE_FROM_M) / VOXEL_M).ceil() as i32, ((height + OBSTACLE_TOP_M) / VOXEL_M).floor() as i32);
        let mut seen = GrayImage::new(grid.width, grid.height);
        // Per column: points on the plane, points standing on it, those by layer.
        let mut columns: BTreeMap<(i32, i32), Column> = BTreeMap::new();
        for (&(x, y, z), cell) in &voxels.cells {
            let column = columns.entry((x, z)).or_default();
            if (layer - 1..=layer + 1).contains(&y) {
                column.0 += cell.points;
                if cell.horizontal > 0 {
                    let (px, pz) = grid.pixel(x, z);
                    seen.put_pixel(px, pz, Luma([255]));
                }
            } else if (first..=top).contains(&y) {
                column.1 += cell.points;
                column.2.push((y, cell.points));
            }
        }
        // Counted over each column and its 8 neighbours (6 cm): a real object is a dense
        // cluster, mismatched features a sparse scatter. A typical neighbourhood over the
        // plane: the median of those where the plane was seen.
        let around = |x: i32, z: i32| {
            let mut sum = (0u32, 0u32);
            for (dx, dz) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (0, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                if let Some(c) = columns.get(&(x + dx, z + dz)) {
                    sum = (sum.0 + c.0, sum.1 + c.1);
                }
            }
            sum
        };
        let mut over: Vec<u32> = columns.iter().filter(|(_, c)| c.0 > 0).map(|(&(x, z), _)| around(x, z).1).collect();
        over.sort_unstable();
        let typical = over.get(over.len() / 2).copied().unwrap_or(0) as f64;
        let least = (OBSTACLE_POINTS as f64).max(OBSTACLE_OVER_TYPICAL * typical);
        let dense: Vec<(i32, i32)> = columns
            .iter()
            .filter(|(&(x, z), c)| {
                let (on, above) = around(x, z);
                c.1 > 0 && above as f64 >= least && above as f64 >= OBSTACLE_SHARE * on as f64
            })
            .map(|(&k, _)| k)
            .collect();
        let mut standing = GrayImage::new(grid.width, grid.height);
        let mut stacks = BTreeMap::new();
        for (x, z) in dense {
            let (_, _, stack) = columns.remove(&(x, z)).expect("a column");
            let (px, pz) = grid.pixel(x, z);
            standing.put_pixel(px, pz, Luma([255]));
            stacks.insert((x, z), stack);
        }
        // What stands on the plane is solid: the gaps between its points closed as the seen
        // surface's are (or the floor seen around an object would close over its footprint).
        let mut standing = imageproc::morphology::close(&standing, Norm::L2, cells(CLOSE_M));
        drop_sparse_clusters(&mut standing, &mut stacks, &grid);
        let blocked = imageproc::morphology::dilate(&standing, Norm::L2, cells(CLEARANCE_M));
        Masks { grid, layer, height, seen, blocked, stacks }
    }

    /// The free regions large enough to keep, each a plane (its id set later).
    fn free_regions(&self, voxels: &Voxels, notes: &mut Vec<String>) -> Vec<FoundPlane> {
        let mut free = imageproc::morphology::close(&self.seen, Norm::L2, cells(SURFACE_CLOSE_M));
        for (f, b) in free.pixels_mut().zip(self.blocked.pixels()) {
            if b.0[0] > 0 {
                f.0[0] = 0;
            }
        }
        let labels = connected_components(&free, Connectivity::Four, Luma([0u8]));
        let mut areas: BTreeMap<u32, usize> = BTreeMap::new();
        for l in labels.pixels().filter(|l| l.0[0] > 0) {
            *areas.entry(l.0[0]).or_default() += 1;
        }
        let mut ids: Vec<(u32, usize)> = areas.into_iter().collect();
        ids.sort();
        let (mut out, mut small) = (Vec::new(), (0usize, 0.0f64));
        for (label, n) in ids {
            let area = n as f64 * VOXEL_M * VOXEL_M;
            if area < MIN_AREA_M2 {
                small = (small.0 + 1, small.1 + area);
                continue;
            }
            let mask = GrayImage::from_fn(self.grid.width, self.grid.height, |x, y| {
                Luma([if labels.get_pixel(x, y).0[0] == label { 255 } else { 0 }])
            });
            if let Some((boundary, holes)) = outline(&mask, &self.grid) {
                let tilt_deg = tilt(voxels, &labels, label, &self.grid, self.layer);
                out.push(FoundPlane { id: String::new(), height: self.height, boundary, holes, area, tilt_deg });
            }
        }
        if small.0 > 0 {
            notes.push(format!(
                "surface at y = {:.2} m: {} of {:.2} m² in all dropped (each under {MIN_AREA_M2} m²)",
                self.height,
                crate::words::plural(small.0, "region"),
                small.1
            ));
        }
        out
    }

    /// What stands on the plane (each cluster of standing columns, holding at least
    /// `OBSTACLE_MIN_POINTS` points: fewer are mismatched features, holes in the surface that
    /// hide nothing), as a stack of prisms `OBSTACLE_BAND_M` high, each band's footprint the
    /// columns with points in it, closed as the surface is: the shape of a chair or a figure
    /// with outstretched ears, not one block around it. Up to the height under which all but
    /// `OBSTACLE_TOP_SHARE` of its points lie.
    fn obstacles(&self) -> Vec<FoundObstacle> {
        let labels = connected_components(&self.blocked, Connectivity::Eight, Luma([0u8]));
        type Columns<'a> = Vec<((i32, i32), &'a Stack)>;
        let mut by_label: BTreeMap<u32, Columns> = BTreeMap::new();
        for (&(x, z), stack) in &self.stacks {
            let (px, pz) = self.grid.pixel(x, z);
            by_label.entry(labels.get_pixel(px, pz).0[0]).or_default().push(((x, z), stack));
        }
        let band = ((OBSTACLE_BAND_M / VOXEL_M).round() as i32).max(1);
        let mut out = Vec::new();
        for columns in by_label.values() {
            let all: Vec<(i32, u32)> = columns.iter().flat_map(|(_, s)| s.iter().copied()).collect();
            let Some(top) = robust_top(&all) else { continue };
            let first = all.iter().map(|s| s.0).min().expect("points");
            for lo in (first..=top).step_by(band as usize) {
                let hi = (lo + band - 1).min(top);
                let in_band: Vec<(i32, i32)> =
                    columns.iter().filter(|(_, s)| s.iter().any(|(y, _)| (lo..=hi).contains(y))).map(|(c, _)| *c).collect();
                let base = if lo == first { self.height } else { lo as f64 * VOXEL_M };
                for footprint in self.footprints(&in_band) {
                    out.push(FoundObstacle { footprint, base, top: (hi + 1) as f64 * VOXEL_M });
                }
            }
        }
        out
    }

    /// The outlines (world x, z) of `columns` closed over their gaps, a cell grown (their
    /// outline runs through cell centres), each part one polygon.
    fn footprints(&self, columns: &[(i32, i32)]) -> Vec<Vec<DVec2>> {
        let Some(&(x0, z0)) = columns.iter().min_by_key(|c| (c.0, c.1)) else { return Vec::new() };
        let pad = cells(CLOSE_M) as i32 + 2;
        let (x0, x1) = (columns.iter().map(|c| c.0).min().unwrap_or(x0) - pad, columns.iter().map(|c| c.0).max().unwrap_or(x0) + pad);
        let (z0, z1) = (columns.iter().map(|c| c.1).min().unwrap_or(z0) - pad, columns.iter().map(|c| c.1).max().unwrap_or(z0) + pad);
        let local = Grid { x0, z0, width: (x1 - x0 + 1) as u32, height: (z1 - z0 + 1) as u32 };
        let mut mask = GrayImage::new(local.width, local.height);
        for &(x, z) in columns {
            let (px, pz) = local.pixel(x, z);
            mask.put_pixel(px, pz, Luma([255]));
        }
        let mask = imageproc::morphology::dilate(&imageproc::morphology::close(&mask, Norm::L2, cells(CLOSE_M)), Norm::L2, 1);
        find_contours::<i32>(&mask)
            .into_iter()
            .filter(|c| c.border_type == BorderType::Outer)
            .map(|c| simplified_outline(&c.points, &local))
            .filter(|f| f.len() >= 3)
            .collect()
    }
}

/// Clears from `standing` (and `stacks`) each cluster of standing columns holding fewer than
/// `OBSTACLE_MIN_POINTS` points: a few mismatched features or stray depth, no object to keep
/// the surface free around.
fn drop_sparse_clusters(standing: &mut GrayImage, stacks: &mut BTreeMap<(i32, i32), Stack>, grid: &Grid) {
    let labels = connected_components(&*standing, Connectivity::Eight, Luma([0u8]));
    let label_of = |&(x, z): &(i32, i32)| {
        let (px, pz) = grid.pixel(x, z);
        labels.get_pixel(px, pz).0[0]
    };
    let mut points: BTreeMap<u32, u32> = BTreeMap::new();
    for (column, stack) in stacks.iter() {
        *points.entry(label_of(column)).or_default() += stack.iter().map(|s| s.1).sum::<u32>();
    }
    let sparse = |l: u32| l > 0 && points.get(&l).copied().unwrap_or(0) < OBSTACLE_MIN_POINTS;
    stacks.retain(|column, _| !sparse(label_of(column)));
    for (p, l) in standing.pixels_mut().zip(labels.pixels()) {
        if sparse(l.0[0]) {
            p.0[0] = 0;
        }
    }
}

/// The layer under which all but `OBSTACLE_TOP_SHARE` of `stack`'s points (layer, count) lie;
/// `None` for fewer than `OBSTACLE_MIN_POINTS` points.
fn robust_top(stack: &[(i32, u32)]) -> Option<i32> {
    let total: u32 = stack.iter().map(|s| s.1).sum();
    if total < OBSTACLE_MIN_POINTS {
        return None;
    }
    let mut sorted = stack.to_vec();
    sorted.sort_unstable();
    let mut below = 0;
    sorted
        .iter()
        .find(|(_, n)| {
            below += n;
            below as f64 >= (1.0 - OBSTACLE_TOP_SHARE) * total as f64
        })
        .map(|s| s.0)
}

/// How far from horizontal, degrees, the surface points of region `label` lie: the normal of
/// the least-squares plane through its cells' mean horizontal points. A surface a few degrees
/// off says the capture's up is wrong.
fn tilt(voxels: &Voxels, labels: &image::ImageBuffer<Luma<u32>, Vec<u32>>, label: u32, grid: &Grid, layer: i32) -> f64 {
    let mut points = Vec::new();
    for (px, pz, l) in labels.enumerate_pixels() {
        if l.0[0] != label {
            continue;
        }
        let (x, z) = (px as i32 + grid.x0, pz as i32 + grid.z0);
        points.extend((layer - 1..=layer + 1).filter_map(|y| voxels.cells.get(&(x, y, z)).and_then(|c| c.horizontal_mean())));
    }
    match super::fit_plane(&points) {
        Some((n, _)) => n.dot(DVec3::Y).abs().min(1.0).acos().to_degrees(),
        None => 0.0,
    }
}

/// A contour of cells, simplified, in world (x, z): within half a cell (a centimetre) of the
/// cells' centres.
fn simplified_outline(points: &[imageproc::point::Point<i32>], grid: &Grid) -> Vec<DVec2> {
    imageproc::geometry::approximate_polygon_dp(points, 0.5, true).iter().map(|p| grid.world(p.x as f64, p.y as f64)).collect()
}

/// The region's outer border and its holes, simplified, in world (x, z).
fn outline(mask: &GrayImage, grid: &Grid) -> Option<(Vec<DVec2>, Vec<Vec<DVec2>>)> {
    let contours = find_contours::<i32>(mask);
    let to_world = |points: &[imageproc::point::Point<i32>]| simplified_outline(points, grid);
    let outer = contours.iter().position(|c| c.border_type == BorderType::Outer && c.parent.is_none())?;
    let boundary = to_world(&contours[outer].points);
    if boundary.len() < 3 {
        return None;
    }
    let holes: Vec<Vec<DVec2>> = contours
        .iter()
        .filter(|c| c.border_type == BorderType::Hole && c.parent == Some(outer))
        .map(|c| to_world(&c.points))
        .filter(|h| h.len() >= 3 && crate::geometry::polygon::polygon_area(h) > VOXEL_M * VOXEL_M)
        .collect();
    Some((boundary, holes))
}

#[cfg(test)]
mod tests {
    use super::super::cloud::from_points;
    use super::*;

    /// A 2 × 2 m floor at y = 5 mm seen densely, with a 30 cm box standing on it at (0.5,
    /// 0.5), its sides and top seen too.
    fn floor_with_a_box() -> Vec<DVec3> {
        let mut p = Vec::new();
        let step = 0.01;
        for i in 0..200 {
            for j in 0..200 {
                let (x, z) = (i as f64 * step - 1.0, j as f64 * step - 1.0);
                let under_box = (x - 0.5).abs() < 0.15 && (z - 0.5).abs() < 0.15;
                if !under_box {
                    p.push(DVec3::new(x, 0.005, z));
                }
            }
        }
        for i in 0..30 {
            for k in 0..30 {
                let (a, y) = (i as f64 * step - 0.15, k as f64 * step + 0.01);
                for (x, z) in [(0.35, 0.5 + a), (0.65, 0.5 + a), (0.5 + a, 0.35), (0.5 + a, 0.65)] {
                    p.push(DVec3::new(x, y, z));
                }
                // Its top.
                p.push(DVec3::new(0.5 + a, 0.305, 0.5 + k as f64 * step - 0.15));
            }
        }
        p
    }

    #[test]
    fn a_floor_is_found_with_a_hole_where_a_box_stands() {
        let voxels = from_points(&floor_with_a_box());
        let mut notes = Vec::new();
        let (found, obstacles) = planes(&voxels, &[DVec3::new(0.0, 1.4, 0.0)], &mut notes);
        // The floor, and the box's top: a surface of its own (0.09 m², over the 0.06 kept).
        assert_eq!(found.len(), 2, "{found:?} {notes:?}");
        let (floor, top) = (&found[0], &found[1]);
        assert!((top.height - 0.305).abs() < 0.01 && (top.area - 0.09).abs() < 0.03 && top.holes.is_empty(), "{top:?}");
        assert!((floor.height - 0.005).abs() < 0.003, "{}", floor.height);
        assert!((floor.area - 4.0).abs() < 0.5, "{}", floor.area);
        assert_eq!(floor.holes.len(), 1, "the box is a hole");
        // And an obstacle as tall as it: up to its top, the plane a shoe may stand on.
        let bands: Vec<&FoundObstacle> =
            obstacles.iter().filter(|o| crate::geometry::polygon::point_in_polygon(DVec2::new(0.5, 0.5), &o.footprint)).collect();
        let (base, highest) = (bands.iter().map(|o| o.base).fold(f64::INFINITY, f64::min), bands.iter().map(|o| o.top).fold(0.0, f64::max));
        assert!((highest - top.height).abs() < 1e-9 && (base - 0.005).abs() < 0.003, "{bands:?}");
        assert!(obstacles.iter().all(|o| o.top <= top.height + 1e-9), "nothing over the box's top: {obstacles:?}");
        let plane = crate::scene::Plane {
            id: "f".into(),
            alignment: crate::scene::Alignment::Horizontal,
            world_from_plane: glam::DMat4::IDENTITY,
            polygon: floor.boundary.clone(),
            holes: floor.holes.clone(),
        };
        assert!(!plane.contains(DVec2::new(0.5, 0.5)) && !plane.contains(DVec2::new(0.5, 0.34)), "the box and its margin are not free");
        assert!(plane.contains(DVec2::new(-0.5, -0.5)) && plane.contains(DVec2::new(0.5, 0.2)));
    }

    #[test]
    fn a_plane_at_the_cameras_height_is_not_a_floor() {
        let voxels = from_points(&floor_with_a_box());
        let mut notes = Vec::new();
        assert!(planes(&voxels, &[DVec3::new(0.0, 0.05, 0.0)], &mut notes).0.is_empty());
        assert!(notes.iter().any(|n| n.contains("not below the cameras")), "{notes:?}");
    }
}
