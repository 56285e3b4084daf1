//! Agreement of the labels with a reference model: MediaPipe's two-stage pipeline (crop,
//! infer, map back, EPnP) or a one-stage MobilePose (heatmap peaks, displacements, EPnP).

use super::consistency::camera_box;
use super::model::crop::{self, CropWindow};
use super::model::ReferenceModel;
use crate::conventions::{Intrinsics, OrientedBox};
use crate::geometry::{epnp, iou, metrics};
use crate::products::labels::{FrameLabels, ObjectLabel};
use crate::products::mobilepose::{self, DecoderConfig};
use anyhow::Result;
use glam::{DVec2, DVec3};
use image::RgbImage;
use serde::Serialize;

/// What the model says about one labelled object.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Prediction {
    pub score: f64,
    /// Predicted keypoints in image pixels.
    pub keypoints_2d: Vec<[f64; 2]>,
    /// 3D IoU with the label after EPnP, metric scale from the true centre depth.
    pub iou_oracle: f64,
    /// The same with the scale from the labelled supporting plane.
    pub iou_plane: Option<f64>,
    /// Mean keypoint error in normalized image units, as labelled and modulo the box's
    /// 180° symmetries.
    pub error_2d: f64,
    pub error_2d_symmetric: f64,
    pub azimuth_error: Option<f64>,
    pub elevation_error: Option<f64>,
    /// The crop the two-stage model saw (image pixels), for thumbnails.
    pub crop: Option<[f64; 3]>,
}

pub(crate) struct Options {
    /// Objects with fewer visible pixels are not evaluated.
    pub min_pixels: u32,
    pub decoder: DecoderConfig,
}

/// Scores the EPnP box of `keypoints` against the labelled box.
fn evaluate(keypoints: [DVec2; 9], score: f64, o: &ObjectLabel, labels: &FrameLabels, crop: Option<[f64; 3]>) -> Prediction {
    let k = Intrinsics::from_matrix(&labels.camera.intrinsics);
    let (w, h) = (labels.image.width, labels.image.height);
    let truth = camera_box(o);
    let truth_kp: [DVec2; 9] = std::array::from_fn(|i| DVec2::from_array(o.keypoints_2d[i]));
    let estimate = epnp::solve_box(&keypoints, &k);
    let with_scale = |s: Option<f64>, e: &OrientedBox| s.map(|s| epnp::scaled(e, s));
    let oracle = estimate.as_ref().and_then(|e| with_scale(epnp::scale_from_oracle(e, truth.translation), e));
    // The plane fixes the scale only for objects whose box bottom stands on it.
    let plane = estimate.as_ref().filter(|_| !o.resting).and_then(|e| {
        let p = labels.plane.as_ref()?;
        with_scale(epnp::scale_from_plane(e, DVec3::from_array(p.center), DVec3::from_array(p.normal)), e)
    });
    let view = oracle.as_ref().map(|e| metrics::viewpoint_error(e, &truth));
    Prediction {
        score,
        keypoints_2d: keypoints.iter().map(|p| p.to_array()).collect(),
        iou_oracle: oracle.as_ref().map_or(0.0, |e| iou::iou(e, &truth)),
        iou_plane: plane.as_ref().map(|e| iou::iou(e, &truth)),
        error_2d: metrics::mean_keypoint_error(&keypoints, &truth_kp, w, h),
        error_2d_symmetric: metrics::mean_keypoint_error_symmetric(&keypoints, &truth_kp, w, h),
        azimuth_error: view.map(|v| v.0),
        elevation_error: view.map(|v| v.1),
        crop,
    }
}

/// Predictions for every evaluated object of a frame, in label order (`None`: not
/// evaluated or, for a one-stage model, not detected), plus unmatched detections'
/// scores (false positives for AP).
pub(crate) fn predict_frame(
    model: &ReferenceModel,
    labels: &FrameLabels,
    rgb: &RgbImage,
    opts: &Options,
) -> Result<(Vec<Option<Prediction>>, Vec<f64>)> {
    match model {
        ReferenceModel::TwoStage(m) => {
            let mut out = Vec::with_capacity(labels.objects.len());
            for o in &labels.objects {
                if o.pixels < opts.min_pixels {
                    out.push(None);
                    continue;
                }
                let window = CropWindow::around(o.bbox_mask);
                let p = m.infer(&crop::crop(rgb, &window))?;
                let kp = p.keypoints.map(|c| window.to_image(c));
                out.push(Some(evaluate(kp, p.score, o, labels, Some([window.origin.x, window.origin.y, window.side]))));
            }
            Ok((out, vec![]))
        }
        ReferenceModel::OneStage(m) => {
            let (ih, iw, _) = m.input;
            let res = m.infer(&crop::resize(rgb, iw, ih))?;
            let k = Intrinsics::from_matrix(&labels.camera.intrinsics);
            let heads = mobilepose::Heads { heatmap: &res.heatmap, offsets: &res.offsets, rows: res.rows, cols: res.cols };
            let detections = mobilepose::decode(&heads, labels.image.width, labels.image.height, &k, &opts.decoder);
            // Greedy matching: each label takes the nearest unused detection centre within
            // half its projected box.
            let mut used = vec![false; detections.len()];
            let mut out = Vec::with_capacity(labels.objects.len());
            for o in &labels.objects {
                if o.pixels < opts.min_pixels {
                    out.push(None);
                    continue;
                }
                let centre = DVec2::from_array(o.keypoints_2d[0]);
                let [u0, v0, u1, v1] = o.bbox_projected;
                let reach = 0.5 * (u1 - u0).max(v1 - v0);
                let best = detections
                    .iter()
                    .enumerate()
                    .filter(|(i, d)| !used[*i] && (d.keypoints_2d[0] - centre).length() <= reach)
                    .min_by(|a, b| (a.1.keypoints_2d[0] - centre).length().total_cmp(&(b.1.keypoints_2d[0] - centre).length()));
                out.push(best.map(|(i, d)| {
                    used[i] = true;
                    evaluate(d.keypoints_2d, d.score, o, labels, None)
                }));
            }
            let unmatched = detections.iter().zip(&used).filter(|(_, u)| !**u).map(|(d, _)| d.score).collect();
            Ok((out, unmatched))
        }
    }
}
