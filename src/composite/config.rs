//! The Synthetic-2D config (TOML). Every field has a default; README.md documents each.

use crate::io::codec::RgbFormat;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Blend {
    /// Binary alpha (threshold 0.5): hard edges.
    None,
    /// Gaussian-blurred binary alpha.
    Gaussian,
    /// Box-blurred binary alpha.
    Box,
    /// Object and alpha smeared along a random direction.
    Motion,
    /// Seamless cloning: the object's gradients, the background's values at the border.
    Poisson,
    /// Every mode above, each on the same layout.
    All,
}

impl Blend {
    pub const EACH: [Blend; 5] = [Blend::None, Blend::Gaussian, Blend::Box, Blend::Motion, Blend::Poisson];
    pub fn name(self) -> &'static str {
        match self {
            Blend::None => "none",
            Blend::Gaussian => "gaussian",
            Blend::Box => "box",
            Blend::Motion => "motion",
            Blend::Poisson => "poisson",
            Blend::All => "all",
        }
    }
    /// The modes a layout is rendered with.
    pub fn modes(self) -> Vec<Blend> {
        if self == Blend::All {
            Self::EACH.to_vec()
        } else {
            vec![self]
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct FilterConfig {
    /// Cut-outs with a side below this (pixels) are rejected.
    pub min_size: u32,
    /// Share of pixels that must be object (alpha ≥ 0.5).
    pub min_object_fraction: f64,
    /// At or above this share of opaque pixels there is no real transparency.
    pub max_opaque_fraction: f64,
    /// Share of the image border the object may cover.
    pub max_border_fraction: f64,
    /// The largest connected part must hold at least this share of the object.
    pub min_main_component: f64,
    /// Share of visible pixels that may be partly transparent.
    pub max_partial_fraction: f64,
    /// Backgrounds larger than this (million pixels) are rejected unread (decompression bombs).
    pub max_background_megapixels: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            min_size: 16,
            min_object_fraction: 0.01,
            max_opaque_fraction: 0.995,
            max_border_fraction: 0.5,
            min_main_component: 0.6,
            max_partial_fraction: 0.5,
            max_background_megapixels: 100.0,
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub(crate) struct CompositeConfig {
    pub seed: u64,
    pub count: usize,
    pub width: u32,
    pub height: u32,
    /// Objects per image, inclusive range.
    pub objects: [usize; 2],
    /// Distractors (cut-outs from `--distractors`) per image, inclusive range.
    pub distractors: [usize; 2],
    /// Longer side of a cut-out at scale 1, as a share of the image's shorter side.
    pub nominal_size: f64,
    /// Scale jitter range (large-scale jitter).
    pub scale: [f64; 2],
    /// Rotation drawn uniformly in ±this, degrees.
    pub max_rotation_deg: f64,
    /// Probability of a horizontal flip.
    pub flip_probability: f64,
    /// Share of an object's box that may lie outside the image.
    pub max_truncation: f64,
    /// Objects left with less than this share of their pixels visible are dropped.
    pub min_visibility: f64,
    pub blend: Blend,
    /// σ of the Gaussian-blurred alpha, pixels.
    pub gaussian_sigma: f64,
    /// Radius of the box-blurred alpha, pixels.
    pub box_radius: usize,
    /// Motion-blur length range, pixels.
    pub motion_length: [f64; 2],
    /// Gauss–Seidel (SOR) sweeps of the Poisson solve.
    pub poisson_iterations: usize,
    /// 0 = object colours as cut; 1 = object mean and spread moved fully to the background's.
    pub color_transfer: f64,
    /// Folder name → category (cut-outs take their folder's name otherwise).
    pub categories: BTreeMap<String, String>,
    /// Category of cut-outs directly in the cut-out root.
    pub default_category: String,
    pub rgb_format: RgbFormat,
    pub jpeg_quality: u8,
    pub filter: FilterConfig,
    /// Composites per work unit: the grain of shards, journals and resuming.
    pub unit_composites: usize,
}

impl Default for CompositeConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            count: 100,
            width: 640,
            height: 480,
            objects: [1, 3],
            distractors: [0, 2],
            nominal_size: 0.4,
            scale: [0.1, 2.0],
            max_rotation_deg: 30.0,
            flip_probability: 0.5,
            max_truncation: 0.3,
            min_visibility: 0.25,
            blend: Blend::Gaussian,
            gaussian_sigma: 1.5,
            box_radius: 2,
            motion_length: [3.0, 9.0],
            poisson_iterations: 300,
            color_transfer: 0.0,
            categories: BTreeMap::new(),
            default_category: "shoe".into(),
            rgb_format: RgbFormat::Jpeg,
            jpeg_quality: 92,
            filter: FilterConfig::default(),
            unit_composites: 64,
        }
    }
}

impl CompositeConfig {
    pub(crate) fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading config {}", path.display()))?;
        let c: Self = toml::from_str(&text).with_context(|| format!("parsing config {}", path.display()))?;
        c.validate().with_context(|| format!("config {}", path.display()))?;
        Ok(c)
    }

    pub(crate) fn validate(&self) -> Result<()> {
        let range = |name: &str, r: [f64; 2], lo: f64| -> Result<()> {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] >= lo && r[0] <= r[1]) {
                bail!("{name} = {r:?} must be an increasing range from {lo}");
            }
            Ok(())
        };
        if self.width == 0 || self.height == 0 || self.width > 16384 || self.height > 16384 {
            bail!("width × height = {}×{} must be between 1 and 16384", self.width, self.height);
        }
        if self.objects[0] > self.objects[1] || self.objects[1] == 0 || self.objects[1] > 255 {
            bail!("objects = {:?} must be an increasing range with at most 255 objects", self.objects);
        }
        if self.distractors[0] > self.distractors[1] {
            bail!("distractors = {:?} must be an increasing range", self.distractors);
        }
        range("scale", self.scale, 1e-3)?;
        range("motion_length", self.motion_length, 0.0)?;
        for (name, v) in [
            ("nominal_size", self.nominal_size),
            ("max_truncation", self.max_truncation),
            ("min_visibility", self.min_visibility),
            ("flip_probability", self.flip_probability),
            ("color_transfer", self.color_transfer),
        ] {
            if !(0.0..=1.0).contains(&v) {
                bail!("{name} = {v} must be within [0, 1]");
            }
        }
        if !(self.gaussian_sigma.is_finite() && self.gaussian_sigma > 0.0 && self.max_rotation_deg.is_finite()) {
            bail!("gaussian_sigma must be positive and max_rotation_deg finite");
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            bail!("jpeg_quality = {} must be within 1–100", self.jpeg_quality);
        }
        if self.unit_composites == 0 {
            bail!("unit_composites must be at least 1");
        }
        if self.count == 0 {
            bail!("count must be at least 1 (--count or the config's `count`): a dataset of no composites is no dataset");
        }
        if !(self.filter.max_background_megapixels.is_finite() && self.filter.max_background_megapixels > 0.0) {
            bail!("filter.max_background_megapixels must be positive");
        }
        Ok(())
    }
}
