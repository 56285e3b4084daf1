//! The free horizontal surfaces of a capture, found in its depth (LiDAR) or, without depth,
//! in a point cloud (given with the capture, or triangulated from its images: `sparse`).
//!
//! Every point goes into a grid of 2 cm voxels in the (metric, +y up) world (`voxels`). The
//! heights where many points lie on horizontal surfaces are the candidate planes; on each,
//! the free surface is where such points were seen, less where anything stands on it (points
//! from 4 cm to 1.8 m above: a bin, a wall, a chair leg, the object on a desk), a margin
//! around those kept clear (`surface`). Small and noisy planes are dropped with a note.

pub(crate) mod cloud;
pub(crate) mod sparse;
mod surface;

use super::Capture;
use crate::geometry::polygon::{point_in_polygon, segments_meet};
use anyhow::{bail, Result};
use cloud::VOXEL_M;
use glam::{DVec2, DVec3};

/// A free horizontal surface found in a capture: its height in the world (metres, +y up) and
/// its free region in world (x, z): a boundary and the holes where real objects stand.
#[derive(Clone, Debug)]
pub(crate) struct FoundPlane {
    pub id: String,
    pub height: f64,
    pub boundary: Vec<DVec2>,
    pub holes: Vec<Vec<DVec2>>,
    /// Square metres of free surface.
    pub area: f64,
    /// Degrees its points' least-squares plane is off horizontal.
    pub tilt_deg: f64,
}

/// A real object standing on a found plane, as a prism: its footprint in world (x, z) (with
/// a clearance) from the plane's height `base` up to `top` (metres, +y up).
#[derive(Clone, Debug)]
pub(crate) struct FoundObstacle {
    pub footprint: Vec<DVec2>,
    pub base: f64,
    pub top: f64,
}

impl FoundObstacle {
    fn contains(&self, p: DVec3) -> bool {
        (self.base..=self.top).contains(&p.y) && point_in_polygon(DVec2::new(p.x, p.z), &self.footprint)
    }

    /// Whether the segment from `a` to `b` passes through the prism.
    fn blocks(&self, a: DVec3, b: DVec3) -> bool {
        // The part of the segment between the base and top heights...
        let dy = b.y - a.y;
        let (t0, t1) = if dy.abs() < 1e-12 {
            if !(self.base..=self.top).contains(&a.y) {
                return false;
            }
            (0.0, 1.0)
        } else {
            let (ta, tb) = ((self.base - a.y) / dy, (self.top - a.y) / dy);
            (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
        };
        if t0 > t1 {
            return false;
        }
        // ... seen from above, meets the footprint: an end inside, or an edge crossed.
        let at = |t: f64| {
            let p = a + (b - a) * t;
            DVec2::new(p.x, p.z)
        };
        let (p, q, f) = (at(t0), at(t1), &self.footprint);
        point_in_polygon(p, f) || point_in_polygon(q, f) || (0..f.len()).any(|i| segments_meet(p, q, f[i], f[(i + 1) % f.len()]))
    }
}

/// What was found, and what was dropped and why.
pub(crate) struct Found {
    pub planes: Vec<FoundPlane>,
    pub obstacles: Vec<FoundObstacle>,
    pub notes: Vec<String>,
}

/// Points farther than this beyond the cameras' bounding box are not used for the planes.
const REACH_M: f64 = 15.0;

/// The free horizontal planes of `capture` (metric, +y up by now).
pub(crate) fn find(capture: &Capture, progress: bool) -> Result<Found> {
    let mut notes = Vec::new();
    let cameras: Vec<DVec3> = capture.frames.iter().map(|f| f.world_from_camera.w_axis.truncate()).collect();
    let depth = capture.frames.iter().any(|f| f.depth.is_some());
    let triangulated;
    let (points, seen_from) = match (&capture.points, &capture.seen_from) {
        (Some(p), seen) => (p.as_slice(), seen.as_deref()),
        (None, _) if depth => (&[][..], None),
        (None, _) => {
            triangulated = sparse::triangulate(capture, progress)?;
            notes.push(format!("no depth: the planes come from {} points triangulated between the frames", triangulated.points.len()));
            (triangulated.points.as_slice(), Some(triangulated.seen_from.as_slice()))
        }
    };
    // Points far from every camera (outliers of a COLMAP cloud) would only stretch the grid.
    let (lo, hi) = cameras.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), c| (lo.min(*c), hi.max(*c)));
    let near = |p: &DVec3| (*p - lo).min_element() > -REACH_M && (hi - *p).min_element() > -REACH_M;
    let kept: Vec<usize> = (0..points.len()).filter(|&i| near(&points[i])).collect();
    if kept.len() < points.len() {
        notes
            .push(format!("{} more than {REACH_M} m from every camera: ignored", crate::words::plural(points.len() - kept.len(), "point")));
    }
    let near_points: Vec<DVec3> = kept.iter().map(|&i| points[i]).collect();
    let near_seen: Option<Vec<[usize; 2]>> = seen_from.map(|s| kept.iter().map(|&i| s[i]).collect());
    let (points, seen_from) = (near_points.as_slice(), near_seen.as_deref());
    let voxels = if depth { cloud::from_depth(capture, progress, &mut notes)? } else { cloud::from_points(points) };
    let mut first_notes = Vec::new();
    let (mut planes, mut obstacles) = surface::planes(&voxels, &cameras, &mut first_notes);
    let mut voxel_count = voxels.len();
    if let (false, Some(seen_from)) = (depth, seen_from) {
        let heights: Vec<f64> = planes.iter().map(|p| p.height).collect();
        let ghosts = seen_through(&obstacles, points, seen_from, &cameras, &heights);
        if !ghosts.is_empty() {
            let kept: Vec<DVec3> = points.iter().copied().filter(|p| !ghosts.iter().any(|g| g.contains(*p))).collect();
            notes.push(format!(
                "{} of what seemed to stand on the planes seen through from the cameras (mismatched features): their {} dropped",
                crate::words::plural(ghosts.len(), "part"),
                crate::words::plural(points.len() - kept.len(), "point")
            ));
            let voxels = cloud::from_points(&kept);
            voxel_count = voxels.len();
            first_notes.clear();
            (planes, obstacles) = surface::planes(&voxels, &cameras, &mut first_notes);
        }
    }
    notes.append(&mut first_notes);
    if planes.is_empty() {
        bail!(
            "no horizontal plane found in the capture ({} voxels of points; {}): is the floor or table in view, and is up right?",
            voxel_count,
            if notes.is_empty() { "nothing was dropped".to_string() } else { notes.join("; ") }
        );
    }
    Ok(Found { planes, obstacles, notes })
}

/// A prism is a ghost when this many times more sight lines pass through it than points lie
/// inside it. Real objects graze sight lines to the plane just behind them (their prisms are
/// a clearance wider than they are): up to 3.5 times on the stitch toy and the table's block;
/// ghosts over the stitch capture's table from 15 to 60 times.
const SEEN_THROUGH: usize = 8;

/// Space carving: of `obstacles` (prisms found from triangulated `points`, each seen from the
/// two frames in `seen_from`), those the cameras see through: more of the sight lines from
/// the frames to the plane points they saw (at `heights`) pass through the prism than points
/// lie inside it. Mismatched features of the background triangulate into such ghosts over a
/// table; a real object hides the plane behind it. (Carving single voxels instead eats into
/// real objects too: their triangulated points are sparse and a little off.)
fn seen_through(
    obstacles: &[FoundObstacle],
    points: &[DVec3],
    seen_from: &[[usize; 2]],
    cameras: &[DVec3],
    heights: &[f64],
) -> Vec<FoundObstacle> {
    use rayon::prelude::*;
    let on_plane: Vec<(DVec3, [usize; 2])> =
        points.iter().zip(seen_from).filter(|(p, _)| heights.iter().any(|h| (p.y - h).abs() < VOXEL_M)).map(|(p, s)| (*p, *s)).collect();
    let ghost: Vec<bool> = obstacles
        .par_iter()
        .map(|o| {
            let inside = points.iter().filter(|p| o.contains(**p)).count();
            let through = on_plane.iter().map(|(p, s)| s.iter().filter(|&&c| o.blocks(cameras[c], *p)).count()).sum::<usize>();
            through > SEEN_THROUGH * inside
        })
        .collect();
    obstacles.iter().zip(ghost).filter(|(_, g)| *g).map(|(o, _)| o.clone()).collect()
}

/// The plane most points lie on that the cameras look down at: a RANSAC fit over `points`
/// with an inlier distance `tolerance`, the cameras (`cameras`, their up axes `ups`) all on
/// its upper side and its normal within 60° of their mean up where they agree on one. Its
/// unit normal (toward the cameras) and a point on it.
pub(crate) fn dominant_plane(points: &[DVec3], cameras: &[DVec3], ups: &[DVec3], tolerance: f64) -> Option<(DVec3, DVec3)> {
    use rand::{Rng, SeedableRng};
    if points.len() < 3 {
        return None;
    }
    let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(0x9a7e);
    let mean_up = ups.iter().sum::<DVec3>() / ups.len().max(1) as f64;
    let prior = (mean_up.length() > 0.5).then(|| mean_up.normalize());
    let acceptable = |n: DVec3, p: DVec3| {
        let above = cameras.iter().filter(|c| (**c - p).dot(n) > 0.0).count();
        above * 10 >= cameras.len() * 9 && prior.is_none_or(|u| u.dot(n) > 0.5)
    };
    let (mut best, mut best_count) = (None, 0usize);
    for _ in 0..3000 {
        let (a, b, c) = (
            points[rng.random_range(0..points.len())],
            points[rng.random_range(0..points.len())],
            points[rng.random_range(0..points.len())],
        );
        let n = (b - a).cross(c - a);
        if n.length() < 1e-12 {
            continue;
        }
        let mut n = n.normalize();
        let toward = cameras.iter().map(|c| (*c - a).dot(n)).sum::<f64>();
        if toward < 0.0 {
            n = -n;
        }
        if !acceptable(n, a) {
            continue;
        }
        let count = points.iter().filter(|p| ((**p - a).dot(n)).abs() < tolerance).count();
        if count > best_count {
            (best, best_count) = (Some((n, a)), count);
        }
    }
    let (mut n, mut p) = best?;
    // Least squares over the inliers, twice.
    for _ in 0..2 {
        let inliers: Vec<DVec3> = points.iter().copied().filter(|q| ((*q - p).dot(n)).abs() < tolerance).collect();
        let (fit_n, centroid) = fit_plane(&inliers)?;
        n = if fit_n.dot(n) < 0.0 { -fit_n } else { fit_n };
        p = centroid;
    }
    Some((n, p))
}

/// The least-squares plane through `points`: its unit normal and their centroid.
pub(super) fn fit_plane(points: &[DVec3]) -> Option<(DVec3, DVec3)> {
    if points.len() < 3 {
        return None;
    }
    let c = points.iter().sum::<DVec3>() / points.len() as f64;
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for p in points {
        let d = nalgebra::Vector3::new(p.x - c.x, p.y - c.y, p.z - c.z);
        m += d * d.transpose();
    }
    let eig = m.symmetric_eigen();
    let (i, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let v = eig.eigenvectors.column(i);
    Some((DVec3::new(v[0], v[1], v[2]).normalize(), c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dominant_plane_under_the_cameras_wins_over_a_wall() {
        // A floor of 900 points at y = 0 and a wall of 1200 at x = 2; cameras above the floor.
        let mut points: Vec<DVec3> = (0..900).map(|i| DVec3::new((i % 30) as f64 * 0.05, 0.0, (i / 30) as f64 * 0.05)).collect();
        points.extend((0..1200).map(|i| DVec3::new(2.0, (i % 40) as f64 * 0.05, (i / 40) as f64 * 0.05)));
        let cameras: Vec<DVec3> = (0..10).map(|i| DVec3::new(0.5 + 0.1 * i as f64, 1.4, 0.8)).collect();
        let ups = vec![DVec3::new(0.1, 0.95, 0.1).normalize(); 10];
        let (n, p) = dominant_plane(&points, &cameras, &ups, 0.01).unwrap();
        assert!(n.dot(DVec3::Y) > 0.9999 && p.y.abs() < 1e-9, "{n} {p}");
        // Without the cameras' up to go by, the bigger wall (the cameras all on its one side)
        // would be taken: why the prior is there.
        let (n, _) = dominant_plane(&points, &cameras, &[], 0.01).unwrap();
        assert!(n.dot(DVec3::X).abs() > 0.9999, "{n}");
    }
}
