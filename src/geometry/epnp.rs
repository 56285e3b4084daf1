//! EPnP for the 9 box keypoints as MobilePose and MediaPipe solve it, and the box fit
//! from the 8 recovered vertices (DESIGN.md).
//!
//! The four control points are the box centre and the centres of its +x, +y and +z
//! faces; every vertex is the fixed affine combination
//! `v = (1 − sx − sy − sz)·c0 + sx·c1 + sy·c2 + sz·c3`. The 8 projected vertices give
//! 16 linear equations in the 12 camera-frame control-point coordinates, solved as the
//! eigenvector of `MᵀM` with the smallest eigenvalue. The result is exact up to one
//! scale (and its sign, fixed so the box is in front of the camera).

use crate::conventions::{Intrinsics, OrientedBox, BOX_VERTEX_SIGNS};
use glam::{DMat3, DVec2, DVec3};
use nalgebra::{Matrix3, SMatrix, SymmetricEigen};

/// Barycentric weights of vertex `i` (0-based, keypoint `i + 1`) on the control points.
fn control_weights(i: usize) -> [f64; 4] {
    let [sx, sy, sz] = BOX_VERTEX_SIGNS[i];
    [1.0 - sx - sy - sz, sx, sy, sz]
}

/// Camera-frame box vertices (keypoints 1..=8, unknown common scale) from their pixel
/// projections. `None` when the system is degenerate (non-finite input).
pub fn solve_vertices(keypoints_2d: &[DVec2; 8], k: &Intrinsics) -> Option<[DVec3; 8]> {
    if !keypoints_2d.iter().all(|p| p.is_finite()) || !k.is_valid() {
        return None;
    }
    // Normalized image coordinates keep M well conditioned: x = (u − cx)/fx, y = (v − cy)/fy.
    // u = cx + fx·X/(−Z)  ⇔  X + x·Z = 0 ;  v = cy − fy·Y/(−Z)  ⇔  Y − y·Z = 0.
    let mut m = SMatrix::<f64, 16, 12>::zeros();
    for (i, p) in keypoints_2d.iter().enumerate() {
        let x = (p.x - k.cx) / k.fx;
        let y = (p.y - k.cy) / k.fy;
        for (j, a) in control_weights(i).iter().enumerate() {
            m[(2 * i, 3 * j)] = *a;
            m[(2 * i, 3 * j + 2)] = a * x;
            m[(2 * i + 1, 3 * j + 1)] = *a;
            m[(2 * i + 1, 3 * j + 2)] = -a * y;
        }
    }
    let mtm = m.transpose() * m;
    let eig = SymmetricEigen::new(mtm);
    let (smallest, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let c = eig.eigenvectors.column(smallest);
    let mut controls = [DVec3::ZERO; 4];
    for (j, cp) in controls.iter_mut().enumerate() {
        *cp = DVec3::new(c[3 * j], c[3 * j + 1], c[3 * j + 2]);
    }
    // In front of the camera: the centre has z < 0.
    if controls[0].z > 0.0 {
        for cp in &mut controls {
            *cp = -*cp;
        }
    }
    let mut vertices = [DVec3::ZERO; 8];
    for (i, v) in vertices.iter_mut().enumerate() {
        let a = control_weights(i);
        *v = controls.iter().zip(a).map(|(cp, w)| *cp * w).sum();
    }
    vertices.iter().all(|v| v.is_finite()).then_some(vertices)
}

/// Least-squares box through 8 vertices in keypoint order: centre = their mean,
/// `R·diag(scale)/2 = Σ sᵢ (vᵢ − centre) sᵢᵀ / 8`, split by a polar decomposition
/// (SVD) into the nearest rotation and the three sizes.
pub fn fit_box(vertices: &[DVec3; 8]) -> Option<OrientedBox> {
    let centre = vertices.iter().copied().sum::<DVec3>() / 8.0;
    let mut a = Matrix3::<f64>::zeros();
    for (v, s) in vertices.iter().zip(BOX_VERTEX_SIGNS.iter()) {
        let d = *v - centre;
        for r in 0..3 {
            for c in 0..3 {
                a[(r, c)] += d[r] * s[c] / 8.0;
            }
        }
    }
    // a = R · diag(scale) / 2. Polar decomposition: R = U·Vᵀ (det +1).
    let svd = a.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let half = r.transpose() * a;
    let scale = DVec3::new(2.0 * half[(0, 0)], 2.0 * half[(1, 1)], 2.0 * half[(2, 2)]);
    let rotation = DMat3::from_cols(
        DVec3::new(r[(0, 0)], r[(1, 0)], r[(2, 0)]),
        DVec3::new(r[(0, 1)], r[(1, 1)], r[(2, 1)]),
        DVec3::new(r[(0, 2)], r[(1, 2)], r[(2, 2)]),
    );
    let b = OrientedBox { rotation, translation: centre, scale };
    (b.translation.is_finite() && b.scale.is_finite() && scale.min_element() > 0.0).then_some(b)
}

/// EPnP from the 9 keypoints (the centre is not used: the vertices determine it) and the
/// box fit: rotation, translation and sizes up to one common scale.
pub fn solve_box(keypoints_2d: &[DVec2; 9], k: &Intrinsics) -> Option<OrientedBox> {
    let vertices: [DVec2; 8] = keypoints_2d[1..].try_into().ok()?;
    fit_box(&solve_vertices(&vertices, k)?)
}

/// The box scaled about the camera centre by `s` (EPnP's unknown scale).
pub fn scaled(b: &OrientedBox, s: f64) -> OrientedBox {
    OrientedBox { rotation: b.rotation, translation: b.translation * s, scale: b.scale * s }
}

/// Metric scale from ground truth: the depth of the true centre over the estimate's.
pub fn scale_from_oracle(estimate: &OrientedBox, true_centre: DVec3) -> Option<f64> {
    let s = true_centre.z / estimate.translation.z;
    (s.is_finite() && s > 0.0).then_some(s)
}

/// Metric scale from the AR plane the object stands on (camera frame, as labels store
/// it): the scale that puts the centre of the box's bottom face (−y) on the plane, as
/// MobilePose evaluates.
pub fn scale_from_plane(estimate: &OrientedBox, plane_center: DVec3, plane_normal: DVec3) -> Option<f64> {
    let bottom = estimate.translation - estimate.rotation.col(1) * (0.5 * estimate.scale.y);
    let denom = plane_normal.dot(bottom);
    if denom.abs() < 1e-12 {
        return None;
    }
    let s = plane_normal.dot(plane_center) / denom;
    (s.is_finite() && s > 0.0).then_some(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::iou::iou;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const K: Intrinsics = Intrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0 };

    /// A random box in front of the camera and inside the image.
    fn random_box(rng: &mut ChaCha8Rng) -> OrientedBox {
        super::super::random::random_box(rng, [-0.2..0.2, -0.2..0.2, -1.5..-0.6], [0.08..0.15, 0.08..0.15, 0.2..0.35])
    }

    fn project(b: &OrientedBox) -> [DVec2; 9] {
        b.keypoints().map(|p| K.project(p).unwrap())
    }

    fn relative_error(a: &OrientedBox, b: &OrientedBox) -> f64 {
        let ka = a.keypoints();
        let kb = b.keypoints();
        let err = ka.iter().zip(&kb).map(|(p, q)| (*p - *q).length()).fold(0.0, f64::max);
        err / b.scale.length()
    }

    #[test]
    fn recovers_random_boxes_from_noiseless_projections() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..500 {
            let truth = random_box(&mut rng);
            let est = solve_box(&project(&truth), &K).expect("solvable");
            let s = scale_from_oracle(&est, truth.translation).unwrap();
            let est = scaled(&est, s);
            let e = relative_error(&est, &truth);
            assert!(e < 1e-6, "relative error {e}");
            assert!((est.rotation - truth.rotation).to_cols_array().iter().all(|d| d.abs() < 1e-6));
        }
    }

    #[test]
    fn plane_scale_recovers_a_box_standing_on_its_plane() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for _ in 0..100 {
            let truth = random_box(&mut rng);
            let normal = truth.rotation.col(1);
            let bottom = truth.translation - normal * 0.5 * truth.scale.y;
            let plane_center = bottom + truth.rotation.col(0) * 0.3; // any point of the plane
            let est = solve_box(&project(&truth), &K).unwrap();
            let s = scale_from_plane(&est, plane_center, normal).unwrap();
            assert!(relative_error(&scaled(&est, s), &truth) < 1e-6);
        }
    }

    #[test]
    fn degrades_smoothly_with_pixel_noise() {
        // Mean 3D IoU (oracle scale) against Gaussian pixel noise σ: must fall steadily,
        // not collapse. The curve is printed for the closing note.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let sigmas: [f64; 6] = [0.0, 0.5, 1.0, 2.0, 4.0, 8.0];
        let mut curve = vec![];
        for &sigma in &sigmas {
            let noise = Normal::new(0.0, sigma.max(1e-12)).unwrap();
            let (mut sum_iou, mut sum_err, n) = (0.0, 0.0, 300);
            for _ in 0..n {
                let truth = random_box(&mut rng);
                let mut kp = project(&truth);
                for p in &mut kp {
                    *p += DVec2::new(noise.sample(&mut rng), noise.sample(&mut rng));
                }
                // A noisy system may have no valid box (a flipped axis): IoU 0.
                let est = solve_box(&kp, &K).and_then(|e| Some(scaled(&e, scale_from_oracle(&e, truth.translation)?)));
                match est {
                    Some(est) => {
                        sum_iou += iou(&est, &truth);
                        sum_err += relative_error(&est, &truth);
                    }
                    None => sum_err += 1.0,
                }
            }
            curve.push((sigma, sum_iou / n as f64, sum_err / n as f64));
        }
        for (s, i, e) in &curve {
            println!("EPnP noise σ = {s:>4} px: mean 3D IoU {i:.4}, mean relative vertex error {e:.4}");
        }
        assert!(curve[0].1 > 0.999999);
        for w in curve.windows(2) {
            assert!(w[1].1 <= w[0].1 + 0.01, "IoU should not rise with noise: {curve:?}");
        }
        assert!(curve[2].1 > 0.75, "1 px noise should keep IoU high: {curve:?}");
        assert!(curve[5].1 > 0.2, "8 px noise should degrade, not collapse: {curve:?}");
    }

    #[test]
    fn fit_box_inverts_keypoints() {
        let mut rng = ChaCha8Rng::seed_from_u64(10);
        let b = random_box(&mut rng);
        let kp = b.keypoints();
        let v: [DVec3; 8] = kp[1..].try_into().unwrap();
        let f = fit_box(&v).unwrap();
        assert!(relative_error(&f, &b) < 1e-12);
    }
}
