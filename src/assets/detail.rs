//! Levels of detail: simplified copies of a mesh's triangle lists, each with its measured
//! geometric error, so the renderer can draw an object that is small on screen with fewer
//! triangles while staying within a fraction of a pixel of the full mesh.
//!
//! A level only drops and rewires triangles (meshoptimizer's edge collapses onto existing
//! vertices): every vertex it draws is one of the original's, with its own position, normal
//! and UV, so NOCS at a vertex is the original's and the level lies inside the mesh's box.
//! The whole mesh is simplified at once (not primitive by primitive), so the borders between
//! materials collapse the same way on both sides and open no cracks.
//!
//! meshoptimizer's own error is a quadric estimate, several times below the real distance on
//! a scanned shoe, so each level's error is measured instead: the two-sided distance between
//! the level's surface and the original's at dense sample points, as Metro does.

use super::MeshAsset;
use glam::Vec3;
use rayon::prelude::*;

/// Each level has about 1 / LEVEL_STEP of the previous one's triangles.
const LEVEL_STEP: usize = 2;
/// A level is kept only when it has at most this share of the previous kept level's triangles.
const MIN_REDUCTION: f64 = 0.7;
/// Fewer triangles than this gain nothing worth a level.
const MIN_TRIANGLES: usize = 256;

/// One simplified copy of a mesh.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct DetailLevel {
    /// The largest distance measured between the level's surface and the original's, in the
    /// mesh's canonical units (never less than a finer level's).
    pub error: f32,
    /// Per primitive (in the mesh's order): its triangles at this level, indexing the
    /// primitive's own vertices.
    pub indices: Vec<Vec<u32>>,
}

impl DetailLevel {
    pub(crate) fn triangles(&self) -> usize {
        self.indices.iter().map(Vec::len).sum::<usize>() / 3
    }
}

/// The mesh's coarser levels, finest first, each with fewer triangles than the one before
/// (empty for a mesh too small to gain from one). Deterministic: the same mesh gives the
/// same levels, whatever the number of threads.
pub(crate) fn detail_levels(mesh: &MeshAsset) -> Vec<DetailLevel> {
    let mut positions: Vec<[f32; 3]> = Vec::new();
    let mut indices: Vec<u32> = Vec::new();
    let mut starts = Vec::with_capacity(mesh.primitives.len() + 1);
    for p in &mesh.primitives {
        let base = positions.len() as u32;
        starts.push(base);
        positions.extend(p.vertices.iter().map(|v| v.position));
        indices.extend(p.indices.iter().map(|i| i + base));
    }
    starts.push(positions.len() as u32);
    if indices.len() / 3 < 2 * MIN_TRIANGLES || positions.iter().flatten().any(|c| !c.is_finite()) {
        return Vec::new();
    }
    let adapter = meshopt::VertexDataAdapter::new(bytemuck::cast_slice(&positions), 12, 0).expect("tightly packed f32 positions");
    // Each level from the original, independently (so side by side), with a share of its
    // triangles; how far it strays is measured below.
    let full_triangles = indices.len() / 3;
    let targets: Vec<usize> =
        std::iter::successors(Some(full_triangles / LEVEL_STEP), |n| Some(n / LEVEL_STEP)).take_while(|&n| n >= MIN_TRIANGLES).collect();
    let simplified: Vec<Vec<u32>> =
        targets.par_iter().map(|&n| meshopt::simplify(&indices, &adapter, 3 * n, f32::MAX, meshopt::SimplifyOptions::None, None)).collect();
    let mut kept: Vec<Vec<u32>> = Vec::new();
    let mut previous = indices.len();
    for level in simplified {
        // Where the simplifier cannot go much further, a level would cost without gaining.
        if !level.is_empty() && (level.len() as f64) <= MIN_REDUCTION * previous as f64 {
            previous = level.len();
            kept.push(level);
        }
    }
    let points: Vec<Vec3> = positions.iter().map(|p| Vec3::from_array(*p)).collect();
    let full = Surface::new(&points, &indices);
    let full_samples = surface_samples(&points, &indices);
    let errors: Vec<f32> = kept.iter().map(|level| full.distance_to(&Surface::new(&points, level), &full_samples)).collect();
    let mut levels: Vec<DetailLevel> = Vec::new();
    for (level, error) in kept.iter().zip(errors) {
        let error = error.max(levels.last().map_or(0.0, |l| l.error));
        levels.push(DetailLevel { error, indices: split_by_primitive(level, &starts) });
    }
    levels
}

/// Splits a whole-mesh triangle list back into the primitives' own lists. An edge collapse
/// only joins vertices an edge connects, and edges never cross primitives (each has its own
/// vertices), so a triangle's three vertices belong to one primitive.
fn split_by_primitive(triangles: &[u32], starts: &[u32]) -> Vec<Vec<u32>> {
    let mut out = vec![Vec::new(); starts.len() - 1];
    for t in triangles.chunks_exact(3) {
        let p = starts.partition_point(|&s| s <= t[0]) - 1;
        debug_assert!(t.iter().all(|&i| (starts[p]..starts[p + 1]).contains(&i)), "a triangle across primitives");
        out[p].extend(t.iter().map(|i| i - starts[p]));
    }
    out
}

/// A triangle surface with its triangles bucketed in a uniform grid, for distances to it.
struct Surface {
    triangles: Vec<[Vec3; 3]>,
    /// Per triangle: its plane (unit normal, offset) and bounding sphere (centre, radius),
    /// two cheap lower bounds on a point's distance to it.
    planes: Vec<(Vec3, f32)>,
    spheres: Vec<(Vec3, f32)>,
    origin: Vec3,
    cell: f32,
    dims: [usize; 3],
    /// Per cell (x fastest), the triangles its box overlaps: `cells[offsets[c]..offsets[c + 1]]`.
    offsets: Vec<u32>,
    cells: Vec<u32>,
}

impl Surface {
    fn new(points: &[Vec3], indices: &[u32]) -> Surface {
        let triangles: Vec<[Vec3; 3]> =
            indices.chunks_exact(3).map(|t| [points[t[0] as usize], points[t[1] as usize], points[t[2] as usize]]).collect();
        let (lo, hi) = triangles.iter().flatten().fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
        // Cells about the mean edge, a few triangles each.
        let mean_edge = triangles.iter().map(|[a, b, c]| a.distance(*b) + b.distance(*c) + c.distance(*a)).sum::<f32>()
            / (3 * triangles.len().max(1)) as f32;
        let size = (hi - lo).max(Vec3::splat(1e-6));
        // At most 129 cells along the longest side: the grid stays a few MiB whatever the mesh.
        let cell = mean_edge.max(size.max_element() / 128.0).max(1e-6);
        let dims = [0, 1, 2].map(|a| ((size[a] / cell).floor() as usize + 1).min(512));
        let index_of = |c: [usize; 3]| c[0] + dims[0] * (c[1] + dims[1] * c[2]);
        let mut counts = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
        let visit = |t: &[Vec3; 3], f: &mut dyn FnMut(usize)| {
            let (a, b) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
            let (c0, c1) = (cell_of(a, lo, cell, dims), cell_of(b, lo, cell, dims));
            for z in c0[2]..=c1[2] {
                for y in c0[1]..=c1[1] {
                    for x in c0[0]..=c1[0] {
                        f(index_of([x, y, z]));
                    }
                }
            }
        };
        for t in &triangles {
            visit(t, &mut |c| counts[c + 1] += 1);
        }
        for c in 1..counts.len() {
            counts[c] += counts[c - 1];
        }
        let mut fill = counts.clone();
        let mut cells = vec![0u32; *counts.last().expect("one cell at least") as usize];
        for (i, t) in triangles.iter().enumerate() {
            visit(t, &mut |c| {
                cells[fill[c] as usize] = i as u32;
                fill[c] += 1;
            });
        }
        let planes = triangles
            .iter()
            .map(|[a, b, c]| {
                let n = (*b - *a).cross(*c - *a).normalize_or_zero();
                (n, n.dot(*a))
            })
            .collect();
        let spheres = triangles
            .iter()
            .map(|[a, b, c]| {
                let centre = (*a + *b + *c) / 3.0;
                (centre, centre.distance(*a).max(centre.distance(*b)).max(centre.distance(*c)))
            })
            .collect();
        Surface { triangles, planes, spheres, origin: lo, cell, dims, offsets: counts, cells }
    }

    /// Distance from `p` to the surface where it exceeds `floor`, else some value up to
    /// `floor` (enough for a running maximum, which most samples do not raise). `hint`: a
    /// triangle to try first (the last sample's nearest: samples come in runs along the
    /// surface), updated to this one's.
    fn distance_beyond(&self, p: Vec3, floor: f32, hint: &mut u32) -> f32 {
        self.within(p, floor, hint).unwrap_or_else(|| self.nearest(p, hint))
    }

    /// A cheap lower bound on the distance from `p` to triangle `t`: to its plane, and to its
    /// bounding sphere.
    fn bound(&self, p: Vec3, t: usize) -> f32 {
        let ((n, offset), (centre, radius)) = (self.planes[t], self.spheres[t]);
        (n.dot(p) - offset).abs().max(p.distance(centre) - radius)
    }

    fn exact(&self, p: Vec3, t: usize) -> f32 {
        let [a, b, c] = self.triangles[t];
        distance_to_triangle(p, a, b, c)
    }

    /// The distance to a triangle within `floor` of `p`, if one is.
    fn within(&self, p: Vec3, floor: f32, hint: &mut u32) -> Option<f32> {
        let d = self.exact(p, *hint as usize);
        if d <= floor {
            return Some(d);
        }
        let (c0, c1) = (cell_of(p - floor, self.origin, self.cell, self.dims), cell_of(p + floor, self.origin, self.cell, self.dims));
        for z in c0[2]..=c1[2] {
            for y in c0[1]..=c1[1] {
                for x in c0[0]..=c1[0] {
                    let c = x + self.dims[0] * (y + self.dims[1] * z);
                    for &t in &self.cells[self.offsets[c] as usize..self.offsets[c + 1] as usize] {
                        if self.bound(p, t as usize) > floor {
                            continue;
                        }
                        let d = self.exact(p, t as usize);
                        if d <= floor {
                            *hint = t;
                            return Some(d);
                        }
                    }
                }
            }
        }
        None
    }

    /// The distance from `p` to the surface: the grid searched in growing shells of cells
    /// around p's (clamped) cell until no unsearched cell can hold anything nearer (a cell
    /// k + 1 cells away lies at least k cells away).
    fn nearest(&self, p: Vec3, hint: &mut u32) -> f32 {
        let mut best = self.exact(p, *hint as usize);
        let centre = cell_of(p, self.origin, self.cell, self.dims);
        let widest = self.dims.into_iter().max().expect("three axes");
        for k in 0..=widest {
            let range = |a: usize| centre[a].saturating_sub(k)..=(centre[a] + k).min(self.dims[a] - 1);
            let on_shell = |a: usize, i: usize| i.abs_diff(centre[a]) == k;
            for z in range(2) {
                for y in range(1) {
                    let row_on_shell = on_shell(2, z) || on_shell(1, y);
                    for x in range(0) {
                        if !row_on_shell && !on_shell(0, x) {
                            continue;
                        }
                        // Cells farther than the nearest triangle found cannot hold a nearer one.
                        let lo = self.origin + self.cell * Vec3::new(x as f32, y as f32, z as f32);
                        let gap = (lo - p).max(p - (lo + Vec3::splat(self.cell))).max(Vec3::ZERO);
                        if gap.length_squared() >= best * best {
                            continue;
                        }
                        let c = x + self.dims[0] * (y + self.dims[1] * z);
                        for &t in &self.cells[self.offsets[c] as usize..self.offsets[c + 1] as usize] {
                            if self.bound(p, t as usize) >= best {
                                continue;
                            }
                            let d = self.exact(p, t as usize);
                            if d < best {
                                (best, *hint) = (d, t);
                            }
                        }
                    }
                }
            }
            if best <= k as f32 * self.cell {
                break;
            }
        }
        best
    }

    /// The two-sided distance between this surface and `other` (whose vertices are some of
    /// this one's): the largest distance from a sample of either to the other. `other`'s
    /// triangles are sampled on a barycentric grid about twice this surface's mean edge apart (its
    /// vertices lie on this surface); this one at `samples` (`surface_samples`).
    fn distance_to(&self, other: &Surface, samples: &[Vec3]) -> f32 {
        let mut on_other = Vec::new();
        for &[a, b, c] in &other.triangles {
            let n = (a.distance(b).max(b.distance(c)).max(c.distance(a)) / (2.0 * self.cell)).ceil().max(2.0) as usize;
            for i in 0..=n {
                for j in 0..=n - i {
                    let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                    on_other.push(a + (b - a) * u + (c - a) * v);
                }
            }
        }
        // The largest distance, each chunk skipping what cannot beat its running maximum: the
        // same value whatever the chunks or threads.
        let worst = |surface: &Surface, samples: &[Vec3]| {
            samples
                .par_chunks(2048)
                .map(|chunk| {
                    let mut hint = 0;
                    chunk.iter().fold(0.0f32, |w, &p| w.max(surface.distance_beyond(p, w, &mut hint)))
                })
                .reduce(|| 0.0, f32::max)
        };
        worst(self, &on_other).max(worst(other, samples))
    }
}

/// Where a full mesh is sampled against its levels: every vertex a triangle uses (a stray one
/// is no part of the surface) and every centroid (its triangles are small: the levels' are
/// what need a denser sampling).
fn surface_samples(points: &[Vec3], indices: &[u32]) -> Vec<Vec3> {
    let mut used = indices.to_vec();
    used.sort_unstable();
    used.dedup();
    let centroids = indices.chunks_exact(3).map(|t| (points[t[0] as usize] + points[t[1] as usize] + points[t[2] as usize]) / 3.0);
    used.iter().map(|&i| points[i as usize]).chain(centroids).collect()
}

fn cell_of(p: Vec3, origin: Vec3, cell: f32, dims: [usize; 3]) -> [usize; 3] {
    [0, 1, 2].map(|a| (((p[a] - origin[a]) / cell).max(0.0) as usize).min(dims[a] - 1))
}

/// Distance from `p` to triangle `abc` (Ericson, Real-Time Collision Detection, 5.1.5).
fn distance_to_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return p.distance(a);
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return p.distance(b);
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return p.distance(c);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return p.distance(a + ab * (d1 / (d1 - d3)));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return p.distance(a + ac * (d2 / (d2 - d6)));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return p.distance(b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))));
    }
    let denom = 1.0 / (va + vb + vc);
    p.distance(a + ab * (vb * denom) + ac * (vc * denom))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assets::{load_mesh_with, MeshAsset};
    use crate::config::MeshOverrides;
    use glam::Vec3;
    use std::path::Path;

    fn bundled_shoe() -> MeshAsset {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("meshes/procedural-shoe/shoe.obj");
        load_mesh_with(&path, &MeshOverrides::default(), false).unwrap()
    }

    /// The triangles of `indices` per primitive, as world triangles.
    fn triangles(mesh: &MeshAsset, indices: &[Vec<u32>]) -> Vec<[Vec3; 3]> {
        let mut out = Vec::new();
        for (p, list) in mesh.primitives.iter().zip(indices) {
            let at = |i: u32| Vec3::from_array(p.vertices[i as usize].position);
            out.extend(list.chunks_exact(3).map(|t| [at(t[0]), at(t[1]), at(t[2])]));
        }
        out
    }

    /// The largest distance from sample points of `from` (vertices, edge midpoints, centroids)
    /// to the surface `to`.
    fn one_sided_distance(from: &[[Vec3; 3]], to: &[[Vec3; 3]]) -> f32 {
        let samples: Vec<Vec3> =
            from.iter().flat_map(|[a, b, c]| [*a, (*a + *b) * 0.5, (*b + *c) * 0.5, (*c + *a) * 0.5, (*a + *b + *c) / 3.0]).collect();
        samples
            .par_iter()
            .map(|&p| to.iter().map(|&[a, b, c]| distance_to_triangle(p, a, b, c)).fold(f32::MAX, f32::min))
            .reduce(|| 0.0, f32::max)
    }

    #[test]
    fn levels_use_the_original_vertices_and_shrink_with_growing_error() {
        let mesh = bundled_shoe();
        let levels = detail_levels(&mesh);
        assert!(levels.len() >= 3, "{} levels", levels.len());
        let full: usize = mesh.primitives.iter().map(|p| p.indices.len() / 3).sum();
        let mut previous = (full, 0.0);
        for level in &levels {
            assert!(level.triangles() as f64 <= MIN_REDUCTION * previous.0 as f64);
            assert!(level.error >= previous.1, "errors grow: {} after {}", level.error, previous.1);
            for (p, indices) in mesh.primitives.iter().zip(&level.indices) {
                assert!(indices.iter().all(|&i| (i as usize) < p.vertices.len()));
            }
            previous = (level.triangles(), level.error);
        }
        let original: Vec<Vec<u32>> = mesh.primitives.iter().map(|p| p.indices.clone()).collect();
        let full = triangles(&mesh, &original);
        for level in &levels {
            let simplified = triangles(&mesh, &level.indices);
            let measured = one_sided_distance(&simplified, &full).max(one_sided_distance(&full, &simplified));
            eprintln!("{} tris claimed {:.5} measured {:.5}", level.triangles(), level.error, measured);
            assert!(
                measured <= level.error * 1.25 + 1e-6,
                "{} triangles: measured {measured} m, claimed {} m",
                level.triangles(),
                level.error
            );
        }
        assert_eq!(detail_levels(&mesh), levels, "deterministic");
    }
}
