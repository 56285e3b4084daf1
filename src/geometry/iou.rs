//! Exact 3D IoU of two oriented boxes: clip one box (a convex polyhedron) by the six
//! half-spaces of the other, then take the volume of what is left.
//!
//! Objectron evaluates with the same quantity (its `iou.py` intersects the boxes
//! and takes a convex hull); clipping gives it without a hull.

use crate::conventions::{OrientedBox, BOX_VERTEX_SIGNS};
use glam::DVec3;

/// Distances within this (relative to the boxes' size) count as "on the plane", so
/// touching, coplanar and identical boxes clip cleanly.
const PLANE_EPS: f64 = 1e-9;

/// A convex polyhedron as its faces, each a polygon wound counter-clockwise seen from
/// outside.
#[derive(Clone, Debug)]
struct Polyhedron {
    faces: Vec<Vec<DVec3>>,
}

/// Box faces as vertex indices into [`BOX_VERTEX_SIGNS`], counter-clockwise from outside.
const BOX_FACES: [[usize; 4]; 6] = [
    [0, 1, 3, 2], // −x
    [4, 6, 7, 5], // +x
    [0, 4, 5, 1], // −y
    [2, 3, 7, 6], // +y
    [0, 2, 6, 4], // −z
    [1, 5, 7, 3], // +z
];

impl Polyhedron {
    fn of_box(b: &OrientedBox) -> Self {
        let v = box_vertices(b);
        Self { faces: BOX_FACES.iter().map(|f| f.iter().map(|&i| v[i]).collect()).collect() }
    }

    /// Keeps the part with `normal · x ≤ offset`; `None` when nothing is left.
    fn clip(self, normal: DVec3, offset: f64, eps: f64) -> Option<Self> {
        let dist = |p: DVec3| normal.dot(p) - offset;
        let any_outside = self.faces.iter().flatten().any(|&p| dist(p) > eps);
        if !any_outside {
            return Some(self);
        }
        let mut faces = Vec::with_capacity(self.faces.len() + 1);
        let mut cap: Vec<DVec3> = Vec::new();
        for face in &self.faces {
            let mut out = Vec::with_capacity(face.len() + 1);
            for i in 0..face.len() {
                let (a, b) = (face[i], face[(i + 1) % face.len()]);
                let (da, db) = (dist(a), dist(b));
                let a_in = da <= eps;
                if a_in {
                    out.push(a);
                    if da.abs() <= eps {
                        cap.push(a);
                    }
                }
                let b_in = db <= eps;
                if a_in != b_in && (da.abs() > eps && db.abs() > eps) {
                    let p = a + (b - a) * (da / (da - db));
                    out.push(p);
                    cap.push(p);
                }
            }
            if out.len() >= 3 {
                faces.push(out);
            }
        }
        if faces.is_empty() {
            return None;
        }
        if let Some(cap) = convex_polygon_on_plane(cap, normal, eps) {
            faces.push(cap);
        }
        Some(Self { faces })
    }

    /// Divergence theorem over triangle fans of the (outward-wound) faces.
    fn volume(&self) -> f64 {
        let mut v6 = 0.0;
        for face in &self.faces {
            let o = face[0];
            for w in face[1..].windows(2) {
                v6 += o.dot(w[0].cross(w[1]));
            }
        }
        (v6 / 6.0).max(0.0)
    }
}

/// Orders points lying on a plane into a convex polygon wound counter-clockwise about
/// `normal`; duplicates merged; `None` when fewer than three distinct points remain.
fn convex_polygon_on_plane(mut points: Vec<DVec3>, normal: DVec3, eps: f64) -> Option<Vec<DVec3>> {
    let mut unique: Vec<DVec3> = Vec::with_capacity(points.len());
    for p in points.drain(..) {
        if !unique.iter().any(|q| (*q - p).length_squared() <= (10.0 * eps).powi(2)) {
            unique.push(p);
        }
    }
    if unique.len() < 3 {
        return None;
    }
    let centre = unique.iter().copied().sum::<DVec3>() / unique.len() as f64;
    let u = normal.any_orthonormal_vector();
    let v = normal.cross(u);
    unique.sort_by(|a, b| {
        let (da, db) = (*a - centre, *b - centre);
        let ta = da.dot(v).atan2(da.dot(u));
        let tb = db.dot(v).atan2(db.dot(u));
        ta.total_cmp(&tb)
    });
    Some(unique)
}

/// The 8 box vertices in keypoint order 1..=8.
pub fn box_vertices(b: &OrientedBox) -> [DVec3; 8] {
    let mut out = [DVec3::ZERO; 8];
    for (o, s) in out.iter_mut().zip(BOX_VERTEX_SIGNS.iter()) {
        *o = b.rotation * (DVec3::from_array(*s) * 0.5 * b.scale) + b.translation;
    }
    out
}

/// The six half-spaces `n · x ≤ d` whose intersection is the box.
fn box_half_spaces(b: &OrientedBox) -> [(DVec3, f64); 6] {
    let mut out = [(DVec3::ZERO, 0.0); 6];
    for axis in 0..3 {
        let n = b.rotation.col(axis).normalize();
        let half = 0.5 * b.scale[axis];
        let c = n.dot(b.translation);
        out[2 * axis] = (n, c + half);
        out[2 * axis + 1] = (-n, -c + half);
    }
    out
}

pub fn box_volume(b: &OrientedBox) -> f64 {
    (b.scale.x * b.scale.y * b.scale.z).abs()
}

/// Volume of the intersection of two oriented boxes.
pub fn intersection_volume(a: &OrientedBox, b: &OrientedBox) -> f64 {
    let size = a.scale.max_element().max(b.scale.max_element()).max(f64::MIN_POSITIVE);
    let eps = PLANE_EPS * size.max(a.translation.abs().max_element()).max(b.translation.abs().max_element());
    // Quick reject: bounding spheres apart.
    let reach = 0.5 * (a.scale.length() + b.scale.length());
    if (a.translation - b.translation).length() > reach {
        return 0.0;
    }
    let mut poly = Polyhedron::of_box(a);
    for (n, d) in box_half_spaces(b) {
        match poly.clip(n, d, eps) {
            Some(p) => poly = p,
            None => return 0.0,
        }
    }
    poly.volume().min(box_volume(a)).min(box_volume(b))
}

/// Exact intersection over union of two oriented boxes, in [0, 1].
pub fn iou(a: &OrientedBox, b: &OrientedBox) -> f64 {
    let (va, vb) = (box_volume(a), box_volume(b));
    if va <= 0.0 || vb <= 0.0 {
        return 0.0;
    }
    let inter = intersection_volume(a, b);
    let union = va + vb - inter;
    if union <= 0.0 {
        return 0.0;
    }
    (inter / union).clamp(0.0, 1.0)
}

/// True when `p` lies inside the box (tolerance `eps` in metres).
pub fn contains(b: &OrientedBox, p: DVec3, eps: f64) -> bool {
    box_half_spaces(b).iter().all(|(n, d)| n.dot(p) <= d + eps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat3, DMat4, DQuat};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn unit_cube(t: DVec3, rotation: DMat3) -> OrientedBox {
        OrientedBox { rotation, translation: t, scale: DVec3::ONE }
    }

    fn random_box(rng: &mut ChaCha8Rng, spread: f64) -> OrientedBox {
        super::super::random::random_box(rng, [-spread..spread, -spread..spread, -spread..spread], [0.2..1.5, 0.2..1.5, 0.2..1.5])
    }

    #[test]
    fn identical_boxes_have_iou_one() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..50 {
            let b = random_box(&mut rng, 2.0);
            assert!((iou(&b, &b) - 1.0).abs() < 1e-9, "{}", iou(&b, &b));
        }
    }

    #[test]
    fn disjoint_and_touching_boxes_have_iou_zero() {
        let a = unit_cube(DVec3::ZERO, DMat3::IDENTITY);
        assert_eq!(iou(&a, &unit_cube(DVec3::new(3.0, 0.0, 0.0), DMat3::IDENTITY)), 0.0);
        // Touching along a face, an edge and a corner.
        assert!(iou(&a, &unit_cube(DVec3::new(1.0, 0.0, 0.0), DMat3::IDENTITY)) < 1e-9);
        assert!(iou(&a, &unit_cube(DVec3::new(1.0, 1.0, 0.0), DMat3::IDENTITY)) < 1e-9);
        assert!(iou(&a, &unit_cube(DVec3::new(1.0, 1.0, 1.0), DMat3::IDENTITY)) < 1e-9);
        // Separated but with overlapping bounding spheres.
        let r = DMat3::from_rotation_y(std::f64::consts::FRAC_PI_4);
        assert_eq!(iou(&a, &unit_cube(DVec3::new(1.3, 0.0, 0.0), r)), 0.0);
    }

    #[test]
    fn analytic_cases() {
        let a = unit_cube(DVec3::ZERO, DMat3::IDENTITY);
        // Shifted by half a side: intersection ½, union 1½.
        let b = unit_cube(DVec3::new(0.5, 0.0, 0.0), DMat3::IDENTITY);
        assert!((iou(&a, &b) - 1.0 / 3.0).abs() < 1e-9);
        // Shifted along two axes: ¼ / 1¾.
        let b = unit_cube(DVec3::new(0.5, 0.5, 0.0), DMat3::IDENTITY);
        assert!((iou(&a, &b) - 0.25 / 1.75).abs() < 1e-9);
        // Rotated 45° about y: intersection is the regular-octagon prism, area 2(√2 − 1).
        let b = unit_cube(DVec3::ZERO, DMat3::from_rotation_y(std::f64::consts::FRAC_PI_4));
        let inter = 2.0 * (2f64.sqrt() - 1.0);
        assert!((iou(&a, &b) - inter / (2.0 - inter)).abs() < 1e-9, "{}", iou(&a, &b));
        // Rotated by 90°: identical.
        let b = unit_cube(DVec3::ZERO, DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2));
        assert!((iou(&a, &b) - 1.0).abs() < 1e-9);
        // Nested: a 0.5-cube inside the unit cube, touching one face.
        let small = OrientedBox { rotation: DMat3::IDENTITY, translation: DVec3::new(0.25, 0.0, 0.0), scale: DVec3::splat(0.5) };
        assert!((iou(&a, &small) - 0.125).abs() < 1e-9);
        // Rotated 45° about y and shifted up by half: half the octagon prism.
        let b = unit_cube(DVec3::new(0.0, 0.5, 0.0), DMat3::from_rotation_y(std::f64::consts::FRAC_PI_4));
        let inter = 0.5 * 2.0 * (2f64.sqrt() - 1.0);
        assert!((iou(&a, &b) - inter / (2.0 - inter)).abs() < 1e-9);
    }

    #[test]
    fn symmetric_and_invariant_to_rigid_motion() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..200 {
            let a = random_box(&mut rng, 0.6);
            let b = random_box(&mut rng, 0.6);
            let ab = iou(&a, &b);
            assert!((ab - iou(&b, &a)).abs() < 1e-9, "{ab} vs {}", iou(&b, &a));
            let q = DQuat::from_euler(
                glam::EulerRot::XYZ,
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
                rng.random_range(-3.0..3.0),
            );
            let m = DMat4::from_rotation_translation(q, DVec3::new(rng.random_range(-5.0..5.0), 1.0, -2.0));
            let moved = iou(&a.transformed(&m), &b.transformed(&m));
            assert!((ab - moved).abs() < 1e-9, "{ab} vs {moved}");
        }
    }

    #[test]
    fn agrees_with_monte_carlo_on_random_pairs() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let samples = 20_000;
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            let a = random_box(&mut rng, 0.5);
            let b = random_box(&mut rng, 0.5);
            // Sample uniformly in a: the fraction inside b estimates inter / vol(a).
            let mut inside = 0usize;
            for _ in 0..samples {
                let l = DVec3::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
                let p = a.rotation * (l * a.scale) + a.translation;
                inside += contains(&b, p, 0.0) as usize;
            }
            let inter = inside as f64 / samples as f64 * box_volume(&a);
            let mc = inter / (box_volume(&a) + box_volume(&b) - inter);
            worst = worst.max((mc - iou(&a, &b)).abs());
        }
        assert!(worst < 0.01, "worst |exact − Monte-Carlo| = {worst}");
    }
}
