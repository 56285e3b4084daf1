//! Metrics as Objectron evaluates them: average precision at 3D IoU thresholds with
//! VOC-style monotone precision, 2D keypoint error in normalized image units (as
//! labelled and modulo the box's 180° symmetries), azimuth and elevation errors.

use crate::conventions::{OrientedBox, BOX_VERTEX_SIGNS};
use glam::{DVec2, DVec3};
use serde::Serialize;

/// IoU thresholds 0, 0.05, …, 1 (Objectron's `np.linspace(0, 1, 21)`).
pub fn iou_thresholds() -> Vec<f64> {
    (0..=20).map(|i| i as f64 / 20.0).collect()
}

/// One prediction for AP: its score and the 3D IoU with its ground truth (0 when none).
#[derive(Clone, Copy, Debug)]
pub struct ScoredMatch {
    pub score: f64,
    pub iou: f64,
}

/// VOC-style AP at one threshold: predictions ranked by score, a true positive when
/// `iou ≥ threshold` (Objectron counts the 0 threshold as "any overlap at all": iou > 0),
/// precision made monotone from the right, summed over recall steps.
pub fn average_precision(matches: &[ScoredMatch], num_ground_truth: usize, threshold: f64) -> f64 {
    if num_ground_truth == 0 {
        return 0.0;
    }
    let mut ranked: Vec<ScoredMatch> = matches.to_vec();
    ranked.sort_by(|a, b| b.score.total_cmp(&a.score));
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut recall = vec![0.0];
    let mut precision = vec![0.0];
    for m in &ranked {
        let hit = if threshold <= 0.0 { m.iou > 0.0 } else { m.iou >= threshold };
        if hit {
            tp += 1;
        } else {
            fp += 1;
        }
        recall.push(tp as f64 / num_ground_truth as f64);
        precision.push(tp as f64 / (tp + fp) as f64);
    }
    recall.push(1.0);
    precision.push(0.0);
    for i in (0..precision.len() - 1).rev() {
        precision[i] = precision[i].max(precision[i + 1]);
    }
    (1..recall.len()).map(|i| (recall[i] - recall[i - 1]) * precision[i]).sum()
}

/// AP at every threshold of [`iou_thresholds`].
pub fn ap_curve(matches: &[ScoredMatch], num_ground_truth: usize) -> Vec<(f64, f64)> {
    iou_thresholds().into_iter().map(|t| (t, average_precision(matches, num_ground_truth, t))).collect()
}

/// The 4 proper symmetries of a box (identity and 180° about x, y, z) as keypoint
/// permutations: `perm[i]` is the keypoint that lands on keypoint `i`.
pub fn box_symmetries() -> [[usize; 9]; 4] {
    let flips: [[f64; 3]; 4] = [[1.0, 1.0, 1.0], [1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]];
    flips.map(|f| {
        let mut perm = [0usize; 9];
        for (i, s) in BOX_VERTEX_SIGNS.iter().enumerate() {
            let target = [s[0] * f[0], s[1] * f[1], s[2] * f[2]];
            let j = BOX_VERTEX_SIGNS.iter().position(|t| *t == target).expect("a box vertex");
            perm[i + 1] = j + 1;
        }
        perm
    })
}

/// Mean keypoint distance in normalized image units (u/W, v/H).
pub fn mean_keypoint_error(pred: &[DVec2; 9], truth: &[DVec2; 9], width: u32, height: u32) -> f64 {
    let norm = DVec2::new(width as f64, height as f64);
    pred.iter().zip(truth).map(|(p, t)| ((*p - *t) / norm).length()).sum::<f64>() / 9.0
}

/// [`mean_keypoint_error`] minimized over the box's 180° symmetries.
pub fn mean_keypoint_error_symmetric(pred: &[DVec2; 9], truth: &[DVec2; 9], width: u32, height: u32) -> f64 {
    box_symmetries()
        .iter()
        .map(|perm| {
            let permuted: [DVec2; 9] = std::array::from_fn(|i| truth[perm[i]]);
            mean_keypoint_error(pred, &permuted, width, height)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The viewpoint of the camera seen from the object (camera-frame box): azimuth about
/// the object's up axis (0 = looking at its front, +z) and elevation above its base,
/// in degrees.
pub fn viewpoint(b: &OrientedBox) -> (f64, f64) {
    let to_camera: DVec3 = b.rotation.transpose() * (-b.translation);
    let d = to_camera.normalize_or_zero();
    let azimuth = d.x.atan2(d.z).to_degrees();
    let elevation = d.y.clamp(-1.0, 1.0).asin().to_degrees();
    (azimuth, elevation)
}

/// Absolute azimuth and elevation differences in degrees (azimuth wrapped to [0, 180]).
pub fn viewpoint_error(pred: &OrientedBox, truth: &OrientedBox) -> (f64, f64) {
    let (ap, ep) = viewpoint(pred);
    let (at, et) = viewpoint(truth);
    let mut da = (ap - at).rem_euclid(360.0);
    if da > 180.0 {
        da = 360.0 - da;
    }
    (da, (ep - et).abs())
}

/// Summary of AP over thresholds, as the report shows it.
#[derive(Clone, Debug, Serialize)]
pub struct ApSummary {
    pub ap_at_50: f64,
    pub ap_at_25: f64,
    pub mean_ap: f64,
    pub curve: Vec<(f64, f64)>,
}

pub fn ap_summary(matches: &[ScoredMatch], num_ground_truth: usize) -> ApSummary {
    let curve = ap_curve(matches, num_ground_truth);
    let at = |t: f64| curve.iter().find(|(x, _)| (x - t).abs() < 1e-9).map(|c| c.1).unwrap_or(0.0);
    ApSummary { ap_at_50: at(0.5), ap_at_25: at(0.25), mean_ap: curve.iter().map(|c| c.1).sum::<f64>() / curve.len() as f64, curve }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat3;

    #[test]
    fn perfect_predictions_give_ap_one() {
        let m: Vec<ScoredMatch> = (0..5).map(|i| ScoredMatch { score: i as f64, iou: 0.9 }).collect();
        assert!((average_precision(&m, 5, 0.5) - 1.0).abs() < 1e-12);
        assert_eq!(average_precision(&m, 5, 0.95), 0.0);
    }

    #[test]
    fn ap_is_voc_style_with_monotone_precision() {
        // Ranked: hit, miss, hit; 4 ground truths. Recall steps 0.25 at P=1, 0.25 at P=2/3.
        let m = [ScoredMatch { score: 0.9, iou: 0.8 }, ScoredMatch { score: 0.8, iou: 0.1 }, ScoredMatch { score: 0.7, iou: 0.6 }];
        let ap = average_precision(&m, 4, 0.5);
        assert!((ap - (0.25 * 1.0 + 0.25 * 2.0 / 3.0)).abs() < 1e-12, "{ap}");
        // Missing ground truths cap recall.
        assert!((average_precision(&m[..1], 2, 0.5) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn symmetries_are_the_box_rotations() {
        let syms = box_symmetries();
        assert_eq!(syms[0], [0, 1, 2, 3, 4, 5, 6, 7, 8]);
        for p in syms {
            assert_eq!(p[0], 0);
            let mut sorted = p;
            sorted.sort();
            assert_eq!(sorted, [0, 1, 2, 3, 4, 5, 6, 7, 8]);
        }
        // 180° about y maps (−,−,−) to (+,−,+): keypoint 1 ↔ 6.
        assert_eq!(syms[2][1], 6);
    }

    #[test]
    fn symmetric_error_forgives_a_half_turn() {
        let b = OrientedBox { rotation: DMat3::IDENTITY, translation: DVec3::new(0.0, 0.0, -1.0), scale: DVec3::new(0.1, 0.1, 0.3) };
        let turned = OrientedBox { rotation: DMat3::from_rotation_y(std::f64::consts::PI), ..b };
        let k = crate::conventions::Intrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 240.0 };
        let a = b.keypoints().map(|p| k.project(p).unwrap());
        let t = turned.keypoints().map(|p| k.project(p).unwrap());
        assert!(mean_keypoint_error(&a, &t, 640, 480) > 0.01);
        assert!(mean_keypoint_error_symmetric(&a, &t, 640, 480) < 1e-12);
    }

    #[test]
    fn viewpoint_of_a_box_seen_from_the_front_and_above() {
        // Camera looks down −z at a box whose front (+z) faces the camera.
        let b = OrientedBox { rotation: DMat3::IDENTITY, translation: DVec3::new(0.0, 0.0, -1.0), scale: DVec3::ONE };
        let (az, el) = viewpoint(&b);
        assert!(az.abs() < 1e-9 && el.abs() < 1e-9);
        // Tilt the box forward 30° about x: the camera now sees it from 30° above.
        let tilted = OrientedBox { rotation: DMat3::from_rotation_x(30f64.to_radians()), ..b };
        let (_, el) = viewpoint(&tilted);
        assert!((el - 30.0).abs() < 1e-9, "{el}");
        let (da, de) = viewpoint_error(&tilted, &b);
        assert!(da.abs() < 1e-9 && (de - 30.0).abs() < 1e-9);
    }
}
