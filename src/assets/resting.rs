//! The ways a mesh can come to rest on a plane, and how likely each is: the quasi-static
//! model of trimesh's `compute_stable_poses`. A mesh dropped in a uniformly random
//! orientation first touches the plane with some face of its convex hull; when its centre of
//! mass projects outside that face it tips over the edge it lies beyond onto the next face,
//! until it reaches a face it projects inside (a stable face). Each hull face's share of the
//! sphere of directions (its solid angle seen from the centre of mass) flows to the stable
//! face it ends on; that sum over 4π is the pose's probability.

use anyhow::{bail, Result};
use glam::{DMat3, DQuat, DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// Poses less likely than this are left out (slivers of the hull).
const MIN_PROBABILITY: f64 = 0.005;

/// One stable way to rest, in the canonical frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct RestingPose {
    /// Unit direction that points into the plane (−y for a shoe on its sole).
    pub down: DVec3,
    /// How far the plane is from the canonical origin along `down` (metres, unscaled).
    pub depth: f64,
    /// Share of random drops that end here.
    pub probability: f64,
}

impl RestingPose {
    /// The turn that brings `down` to −y: the object then rests on a plane below it.
    pub(crate) fn rotation(&self) -> DMat3 {
        DMat3::from_quat(DQuat::from_rotation_arc(self.down, DVec3::NEG_Y))
    }
}

/// The stable poses of the solid with these vertices and centre of mass, most likely first.
pub(crate) fn resting_poses(positions: impl Iterator<Item = Vec3>, centre_of_mass: DVec3) -> Result<Vec<RestingPose>> {
    let points: Vec<glam_hull::Vec3A> = positions.map(|p| glam_hull::Vec3A::from_array(p.to_array())).collect();
    let hull = quickhull::ConvexTriangleMesh::try_from_points(&points, None).map_err(|e| anyhow::anyhow!("convex hull: {e:?}"))?;
    let vertices: Vec<DVec3> = hull.vertices().iter().map(|v| DVec3::new(v.x as f64, v.y as f64, v.z as f64)).collect();
    let faces = oriented_faces(&vertices, hull.indices());
    if faces.len() < 4 {
        bail!("the mesh has no volume (its convex hull is flat)");
    }
    let next = tipping(&vertices, &faces, centre_of_mass);
    let mut sinks: Vec<(usize, f64)> = Vec::new();
    for f in 0..faces.len() {
        let sink = settle(&next, &vertices, &faces, centre_of_mass, f);
        let omega = solid_angle(faces[f].map(|i| vertices[i as usize] - centre_of_mass));
        match sinks.iter_mut().find(|(s, _)| normal(&vertices, &faces[*s]).dot(normal(&vertices, &faces[sink])) > 1.0 - 1e-9) {
            Some((_, p)) => *p += omega,
            None => sinks.push((sink, omega)),
        }
    }
    let total: f64 = sinks.iter().map(|(_, p)| p).sum();
    let mut poses: Vec<RestingPose> = sinks
        .into_iter()
        .map(|(f, omega)| {
            let down = normal(&vertices, &faces[f]);
            let depth = vertices.iter().map(|v| v.dot(down)).fold(f64::NEG_INFINITY, f64::max);
            RestingPose { down, depth, probability: omega / total }
        })
        .filter(|p| p.probability >= MIN_PROBABILITY)
        .collect();
    poses.sort_by(|a, b| b.probability.total_cmp(&a.probability).then(a.down.to_array().partial_cmp(&b.down.to_array()).unwrap()));
    Ok(poses)
}

fn normal(vertices: &[DVec3], face: &[u32; 3]) -> DVec3 {
    let [a, b, c] = face.map(|i| vertices[i as usize]);
    (b - a).cross(c - a).normalize_or_zero()
}

/// The hull's non-degenerate triangles, wound counter-clockwise seen from outside.
fn oriented_faces(vertices: &[DVec3], indices: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let inner = vertices.iter().copied().sum::<DVec3>() / vertices.len().max(1) as f64;
    indices
        .iter()
        .filter(|f| normal(vertices, f) != DVec3::ZERO)
        .map(|&f| {
            let centroid = f.iter().map(|&i| vertices[i as usize]).sum::<DVec3>() / 3.0;
            if normal(vertices, &f).dot(centroid - inner) < 0.0 {
                [f[0], f[2], f[1]]
            } else {
                f
            }
        })
        .collect()
}

/// For each face, the face it tips onto (itself when stable): across the edge that the centre
/// of mass, projected into the face's plane, lies farthest beyond.
fn tipping(vertices: &[DVec3], faces: &[[u32; 3]], com: DVec3) -> Vec<usize> {
    let mut by_edge: HashMap<(u32, u32), usize> = HashMap::new();
    for (f, face) in faces.iter().enumerate() {
        for k in 0..3 {
            by_edge.insert((face[k], face[(k + 1) % 3]), f);
        }
    }
    faces
        .iter()
        .enumerate()
        .map(|(f, face)| {
            let n = normal(vertices, face);
            let p = com - n * (com - vertices[face[0] as usize]).dot(n);
            let beyond = (0..3)
                .map(|k| {
                    let (a, b) = (vertices[face[k] as usize], vertices[face[(k + 1) % 3] as usize]);
                    // Outward distance of p past the edge a→b (positive: outside).
                    let out = (b - a).cross(n).normalize_or_zero();
                    (k, (p - a).dot(out))
                })
                .max_by(|x, y| x.1.total_cmp(&y.1))
                .unwrap();
            if beyond.1 <= 0.0 {
                return f;
            }
            let k = beyond.0;
            // The neighbour runs the shared edge the other way.
            by_edge.get(&(face[(k + 1) % 3], face[k])).copied().unwrap_or(f)
        })
        .collect()
}

/// Follows the tipping from `start` to a stable face. Tipping lowers the centre of mass, so
/// it ends; a loop (rounding on nearly coplanar faces) ends at its face nearest the centre.
fn settle(next: &[usize], vertices: &[DVec3], faces: &[[u32; 3]], com: DVec3, start: usize) -> usize {
    let height = |f: usize| (vertices[faces[f][0] as usize] - com).dot(normal(vertices, &faces[f]));
    let mut seen = vec![start];
    let mut f = start;
    while next[f] != f {
        f = next[f];
        if seen.contains(&f) {
            return seen.into_iter().min_by(|a, b| height(*a).total_cmp(&height(*b))).unwrap();
        }
        seen.push(f);
    }
    f
}

/// Solid angle of the triangle (a, b, c) seen from the origin (Van Oosterom and Strackee).
fn solid_angle([a, b, c]: [DVec3; 3]) -> f64 {
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let numerator = a.dot(b.cross(c)).abs();
    let denominator = la * lb * lc + a.dot(b) * lc + a.dot(c) * lb + b.dot(c) * la;
    2.0 * numerator.atan2(denominator)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn box_points(half: DVec3) -> Vec<Vec3> {
        (0..8)
            .map(|i| {
                let s = |bit: usize| if i & (1 << bit) == 0 { -1.0 } else { 1.0 };
                DVec3::new(s(0) * half.x, s(1) * half.y, s(2) * half.z).as_vec3()
            })
            .collect()
    }

    #[test]
    fn a_cube_rests_on_each_face_alike() {
        let poses = resting_poses(box_points(DVec3::splat(0.1)).into_iter(), DVec3::ZERO).unwrap();
        assert_eq!(poses.len(), 6);
        for p in &poses {
            assert!((p.probability - 1.0 / 6.0).abs() < 1e-9, "{p:?}");
            assert!((p.depth - 0.1).abs() < 1e-6);
            assert!((p.rotation() * p.down - DVec3::NEG_Y).length() < 1e-12);
        }
    }

    #[test]
    fn a_flat_slab_rests_on_its_big_faces_most_often() {
        let poses = resting_poses(box_points(DVec3::new(0.1, 0.02, 0.15)).into_iter(), DVec3::ZERO).unwrap();
        assert_eq!(poses.len(), 6);
        assert!(poses[0].down.y.abs() > 0.999 && poses[1].down.y.abs() > 0.999, "{poses:?}");
        assert!(poses[0].probability > 0.3 && poses[5].probability < 0.1, "{poses:?}");
        assert!((poses.iter().map(|p| p.probability).sum::<f64>() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_leaning_prism_never_rests_on_the_face_its_centre_overhangs() {
        // A prism over the obtuse triangle (0, 0), (0.1, 0), (0.3, 0.05), 0.1 deep along z: its
        // centre of mass (x = 0.133) lies beyond the face y = 0 (x from 0 to 0.1), which tips.
        let pts: Vec<Vec3> =
            [[0.0, 0.0], [0.1, 0.0], [0.3, 0.05]].iter().flat_map(|[x, y]| [Vec3::new(*x, *y, -0.05), Vec3::new(*x, *y, 0.05)]).collect();
        let com = DVec3::new(0.4 / 3.0, 0.05 / 3.0, 0.0);
        let poses = resting_poses(pts.into_iter(), com).unwrap();
        assert!(poses.iter().all(|p| p.down.y > -0.99), "{poses:?}");
        assert!(poses.iter().any(|p| p.down.z > 0.99) && poses.iter().any(|p| p.down.z < -0.99), "{poses:?}");
        assert!((poses.iter().map(|p| p.probability).sum::<f64>() - 1.0).abs() < 1e-9);
    }
}
