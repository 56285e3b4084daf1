//! `[materials]`: bounded random material changes, per object (constant through its sequence).

use super::check::{range, within};
use anyhow::Result;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialConfig {
    /// Per-channel base-colour factor in [1 − t, 1 + t].
    pub tint: f64,
    /// Roughness multiplier range.
    pub roughness_scale: [f64; 2],
    /// Specular (F0) multiplier range.
    pub specular_scale: [f64; 2],
}

impl Default for MaterialConfig {
    fn default() -> Self {
        MaterialConfig { tint: 0.08, roughness_scale: [0.85, 1.15], specular_scale: [0.8, 1.2] }
    }
}

impl MaterialConfig {
    /// No variation at all.
    pub fn none() -> MaterialConfig {
        MaterialConfig { tint: 0.0, roughness_scale: [1.0, 1.0], specular_scale: [1.0, 1.0] }
    }

    pub(super) fn validate(&self) -> Result<()> {
        within("materials.tint", self.tint, 0.0, 0.5)?;
        range("materials.roughness_scale", self.roughness_scale, 0.0, 4.0)?;
        range("materials.specular_scale", self.specular_scale, 0.0, 4.0)
    }
}
