//! `[output]`: file formats, the training targets, and the exports a merge writes.

use super::check::count_at_least;
use crate::io::codec::{ExrCompression, RgbFormat};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputConfig {
    pub rgb_format: RgbFormat,
    pub jpeg_quality: u8,
    pub exr_compression: ExrCompression,
    /// Frames rendered but not yet written, at most (bounds memory).
    pub max_in_flight: usize,
    /// Training targets written beside each frame: "none" or "mobilepose".
    pub targets: TargetsKind,
    /// Heatmap σ settings of the MobilePose targets.
    pub mobilepose: MobilePoseTargetConfig,
    /// Objectron export after the last frame (annotation `Sequence`s and TFRecords).
    pub objectron: ObjectronExportConfig,
    /// Also a WebDataset export (tar shards of whole samples), when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub webdataset: Option<WebDatasetConfig>,
    /// Also a BOP export (BOP-scenewise layout, models, masks drawn alone), when true.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub bop: bool,
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            rgb_format: RgbFormat::Jpeg,
            jpeg_quality: 92,
            exr_compression: ExrCompression::Rle,
            max_in_flight: 8,
            targets: TargetsKind::None,
            mobilepose: MobilePoseTargetConfig::default(),
            objectron: ObjectronExportConfig::default(),
            webdataset: None,
            bop: false,
        }
    }
}

/// Which training targets each frame gets besides its labels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetsKind {
    None,
    /// `<frame>.heatmap.npy`, `<frame>.offsets.npy`, `<frame>.shape.npy` (see docs/labels.md).
    Mobilepose,
}

/// Heatmap σ of the MobilePose training targets.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MobilePoseTargetConfig {
    /// σ as a fraction of the longer side of the projected box.
    pub sigma_scale: f64,
    /// Smallest σ, in heatmap cells.
    pub sigma_min: f64,
}

impl Default for MobilePoseTargetConfig {
    fn default() -> Self {
        Self { sigma_scale: 0.1, sigma_min: 1.0 }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WebDatasetConfig {
    /// Frames (samples) per tar shard.
    pub shard_frames: usize,
}

impl Default for WebDatasetConfig {
    fn default() -> Self {
        Self { shard_frames: 1000 }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectronExportConfig {
    pub export: bool,
    /// Frames per TFRecord shard (SequenceExample shards hold whole sequences up to as many).
    pub shard_frames: usize,
    /// Also one `tf.train.SequenceExample` per sequence (Objectron's video form).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub sequence_examples: bool,
}

impl Default for ObjectronExportConfig {
    fn default() -> Self {
        Self { export: false, shard_frames: 500, sequence_examples: false }
    }
}

impl OutputConfig {
    pub(super) fn validate(&self) -> Result<()> {
        if !(1..=100).contains(&self.jpeg_quality) {
            bail!("output.jpeg_quality must be 1–100, got {}", self.jpeg_quality);
        }
        if let Some(w) = &self.webdataset {
            count_at_least("output.webdataset.shard_frames", w.shard_frames, 1)?;
        }
        count_at_least("output.objectron.shard_frames", self.objectron.shard_frames, 1)?;
        count_at_least("output.max_in_flight", self.max_in_flight, 1)?;
        let m = &self.mobilepose;
        super::check::positive("output.mobilepose.sigma_scale", m.sigma_scale)?;
        super::check::positive("output.mobilepose.sigma_min", m.sigma_min)
    }
}
