//! Reference models run with tract, in Rust, at check time:
//!
//! - two-stage (MediaPipe's `object_detection_3d_*.tflite`): a 224×224 crop around one
//!   object in, 9 keypoints in crop pixels and a presence score out;
//! - one-stage (a user's MobilePose as ONNX): the whole frame in, a heatmap and 16
//!   displacement channels out, decoded by [`crate::products::mobilepose::decode`].

pub(crate) mod crop;
mod tflite_f16;

pub(crate) use tflite_f16::fold_float16_dequantize;

use anyhow::{bail, ensure, Context, Result};
use glam::DVec2;
use std::path::Path;
use std::sync::Arc;
use tract_onnx::prelude::*;

type Plan = Arc<TypedRunnableModel>;

/// Input side of the two-stage model.
pub(crate) const CROP_SIZE: usize = 224;

pub(crate) enum ReferenceModel {
    TwoStage(TwoStageModel),
    OneStage(OneStageModel),
}

pub(crate) struct TwoStageModel {
    plan: Plan,
}

/// Layout of a one-stage model's tensors.
pub(crate) struct OneStageModel {
    plan: Plan,
    /// Input height and width, and whether channels come first (NCHW).
    pub input: (usize, usize, bool),
    /// Output indices of the heatmap and the displacement fields.
    heatmap_output: usize,
    offsets_output: usize,
}

/// Keypoints in crop pixels (0 = centre, 1..=8 vertices) and the presence score.
#[derive(Clone, Debug)]
pub(crate) struct CropPrediction {
    pub keypoints: [DVec2; 9],
    pub score: f64,
}

/// Heatmap (rows × cols) and displacements (rows × cols × 16), channels last.
pub(crate) struct OneStageOutput {
    pub rows: usize,
    pub cols: usize,
    pub heatmap: Vec<f32>,
    pub offsets: Vec<f32>,
}

impl ReferenceModel {
    /// Loads by extension: `.tflite` is a two-stage crop model, `.onnx` a one-stage one.
    pub(crate) fn load(path: &Path) -> Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        let bytes = std::fs::read(path).with_context(|| format!("reading model {}", path.display()))?;
        match ext.as_str() {
            "tflite" => TwoStageModel::from_tflite(bytes).map(Self::TwoStage),
            "onnx" => OneStageModel::from_onnx(&bytes).map(Self::OneStage),
            _ => bail!("model {}: expected a .tflite (two-stage crop model) or .onnx (one-stage) file", path.display()),
        }
        .with_context(|| format!("loading model {}", path.display()))
    }

    pub(crate) fn kind(&self) -> &'static str {
        match self {
            Self::TwoStage(_) => "two-stage (crop → 9 keypoints + presence)",
            Self::OneStage(_) => "one-stage (frame → heatmap + displacements)",
        }
    }
}

impl TwoStageModel {
    pub(crate) fn from_tflite(bytes: Vec<u8>) -> Result<Self> {
        let (bytes, _folded) = fold_float16_dequantize(bytes)?;
        let mut model = tract_tflite::tflite().model_for_read(&mut &bytes[..]).context("tract could not read the TFLite model")?;
        fix_float_scale(&mut model);
        let input = model.input_fact(0)?.clone();
        let want: TVec<usize> = tvec![1, CROP_SIZE, CROP_SIZE, 3];
        ensure!(
            input.shape.as_concrete().map(|s| s == want.as_slice()).unwrap_or(false) && input.datum_type == f32::datum_type(),
            "expected input 1×{CROP_SIZE}×{CROP_SIZE}×3 float32, found {input:?}"
        );
        let outputs: Vec<TVec<usize>> = (0..model.outputs.len())
            .map(|i| model.output_fact(i).map(|f| f.shape.as_concrete().map(|s| s.into()).unwrap_or_default()))
            .collect::<TractResult<_>>()?;
        ensure!(
            outputs.len() == 2 && outputs[0].iter().product::<usize>() == 18 && outputs[1].iter().product::<usize>() == 1,
            "expected outputs [1, 18] keypoints and [1, 1] score, found {outputs:?}"
        );
        let plan = model.into_optimized()?.into_runnable()?;
        Ok(Self { plan })
    }

    /// Runs one crop: `rgb` is 224×224×3 in [0, 1], row-major.
    pub(crate) fn infer(&self, rgb: &[f32]) -> Result<CropPrediction> {
        ensure!(rgb.len() == CROP_SIZE * CROP_SIZE * 3, "crop has {} values, expected {}", rgb.len(), CROP_SIZE * CROP_SIZE * 3);
        let input = Tensor::from_shape(&[1, CROP_SIZE, CROP_SIZE, 3], rgb)?;
        let out = self.plan.run(tvec!(input.into()))?;
        let kp: Vec<f32> = out[0].to_plain_array_view::<f32>()?.iter().copied().collect();
        let score = out[1].to_plain_array_view::<f32>()?.iter().copied().next().context("empty score")?;
        Ok(CropPrediction { keypoints: std::array::from_fn(|i| DVec2::new(kp[2 * i] as f64, kp[2 * i + 1] as f64)), score: score as f64 })
    }
}

/// tract maps TFLite's float MEAN to a sum followed by its quantized `Scale` op, which
/// rounds its result to an integer even for floats (tract 0.23). A float multiply is
/// what MEAN means.
fn fix_float_scale(model: &mut TypedModel) {
    for id in 0..model.nodes().len() {
        let node = model.node(id);
        if node.op.name() == "Scale" && node.outputs[0].fact.datum_type.is_float() {
            model.node_mut(id).op = Box::new(tract_onnx::tract_core::ops::math::mul());
        }
    }
}

impl OneStageModel {
    /// An ONNX model with one image input (NHWC or NCHW, 3 channels, RGB in [0, 1]) and
    /// two outputs: a 1-channel heatmap and a 16-channel displacement field at the same
    /// resolution (channels last or first).
    pub(crate) fn from_onnx(bytes: &[u8]) -> Result<Self> {
        let model = tract_onnx::onnx().model_for_read(&mut &bytes[..]).context("tract could not read the ONNX model")?;
        let model = model.into_typed().context("ONNX model has dynamic shapes: give its input a fixed size")?;
        let input = model.input_fact(0)?.shape.as_concrete().map(|s| s.to_vec()).context("input shape must be fixed")?;
        let (h, w, nchw) = match input.as_slice() {
            [1, h, w, 3] => (*h, *w, false),
            [1, 3, h, w] => (*h, *w, true),
            other => bail!("expected an input of 1×H×W×3 or 1×3×H×W, found {other:?}"),
        };
        ensure!(model.outputs.len() == 2, "expected 2 outputs (heatmap, displacements), found {}", model.outputs.len());
        let channels = |i: usize| -> Result<usize> {
            let s = model.output_fact(i)?.shape.as_concrete().map(|s| s.to_vec()).context("output shapes must be fixed")?;
            ensure!(s.len() == 4 && s[0] == 1, "output {i} has shape {s:?}, expected rank 4 with batch 1");
            Ok(if s[3] == 1 || s[3] == 16 { s[3] } else { s[1] })
        };
        let (c0, c1) = (channels(0)?, channels(1)?);
        let (heatmap_output, offsets_output) = match (c0, c1) {
            (1, 16) => (0, 1),
            (16, 1) => (1, 0),
            other => bail!("expected one 1-channel heatmap and one 16-channel displacement output, found channels {other:?}"),
        };
        let plan = model.into_optimized()?.into_runnable()?;
        Ok(Self { plan, input: (h, w, nchw), heatmap_output, offsets_output })
    }

    /// Runs the frame, already resized to the model's input: `rgb` is H×W×3 in [0, 1].
    pub(crate) fn infer(&self, rgb: &[f32]) -> Result<OneStageOutput> {
        let (h, w, nchw) = self.input;
        ensure!(rgb.len() == h * w * 3, "input has {} values, expected {}", rgb.len(), h * w * 3);
        let input = if nchw {
            let mut planar = vec![0f32; rgb.len()];
            for (i, px) in rgb.chunks_exact(3).enumerate() {
                for c in 0..3 {
                    planar[c * h * w + i] = px[c];
                }
            }
            Tensor::from_shape(&[1, 3, h, w], &planar)?
        } else {
            Tensor::from_shape(&[1, h, w, 3], rgb)?
        };
        let out = self.plan.run(tvec!(input.into()))?;
        let channels_last = |t: &TValue, channels: usize| -> Result<(usize, usize, Vec<f32>)> {
            let v = t.to_plain_array_view::<f32>()?;
            let s = v.shape().to_vec();
            if s[3] == channels {
                Ok((s[1], s[2], v.iter().copied().collect()))
            } else {
                let (rows, cols) = (s[2], s[3]);
                let mut data = vec![0f32; rows * cols * channels];
                for ((_, c, y, x), value) in v.into_dimensionality::<tract_ndarray::Ix4>()?.indexed_iter() {
                    data[(y * cols + x) * channels + c] = *value;
                }
                Ok((rows, cols, data))
            }
        };
        let (rows, cols, heatmap) = channels_last(&out[self.heatmap_output], 1)?;
        let (r2, c2, offsets) = channels_last(&out[self.offsets_output], 16)?;
        ensure!((rows, cols) == (r2, c2), "heatmap {rows}×{cols} and displacements {r2}×{c2} differ in size");
        Ok(OneStageOutput { rows, cols, heatmap, offsets })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    fn f(v: &Value) -> f64 {
        v.as_f64().unwrap()
    }

    #[test]
    #[ignore = "needs ../shared"]
    fn reference_model_reproduces_the_official_test_vectors() {
        let shared = crate::testing::shared();
        let model_path = shared.join("models/object_detection_3d_sneakers.tflite");
        let model = TwoStageModel::from_tflite(std::fs::read(&model_path).unwrap()).unwrap();
        let dir = shared.join("models/sneakers-reference");
        let expected: Value = serde_json::from_slice(&std::fs::read(dir.join("expected.json")).unwrap()).unwrap();
        let cases = expected["cases"].as_array().unwrap();
        assert_eq!(cases.len(), 5);
        for case in cases {
            let img = image::open(dir.join(case["input_png"].as_str().unwrap())).unwrap().to_rgb8();
            let input: Vec<f32> = img.pixels().flat_map(|p| p.0.map(|v| v as f32 / 255.0)).collect();
            let p = model.infer(&input).unwrap();
            let want: Vec<f64> = case["keypoints_224px"].as_array().unwrap().iter().map(f).collect();
            for (i, kp) in p.keypoints.iter().enumerate() {
                let d = (kp.x - want[2 * i]).abs().max((kp.y - want[2 * i + 1]).abs());
                assert!(d < 0.01, "{} keypoint {i}: off by {d} px", case["input_png"]);
            }
            let ds = (p.score - f(&case["score"])).abs();
            assert!(ds < 0.001, "{} score off by {ds}", case["input_png"]);
        }
    }
}
