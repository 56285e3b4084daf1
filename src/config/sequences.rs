//! `[sequences]`: how many sequences each scene gives, and their frames and objects.

use super::check::count_at_least;
use crate::conventions::MAX_OBJECTS_PER_FRAME;
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SequenceConfig {
    /// Sequences generated from each scene (each with its own object placement).
    pub per_scene: usize,
    /// Frames per sequence; 0 = every (strided) frame of the scene.
    pub frames: usize,
    /// Take every `stride`-th frame of the scene.
    pub stride: usize,
    /// Objects per sequence, inclusive range.
    pub objects: [usize; 2],
}

impl Default for SequenceConfig {
    fn default() -> Self {
        SequenceConfig { per_scene: 2, frames: 24, stride: 1, objects: [1, 3] }
    }
}

impl SequenceConfig {
    pub(super) fn validate(&self) -> Result<()> {
        let [lo, hi] = self.objects;
        if lo == 0 || lo > hi || hi > MAX_OBJECTS_PER_FRAME {
            bail!("sequences.objects = [{lo}, {hi}] must satisfy 1 ≤ min ≤ max ≤ {MAX_OBJECTS_PER_FRAME}");
        }
        count_at_least("sequences.per_scene", self.per_scene, 1)?;
        count_at_least("sequences.stride", self.stride, 1)
    }
}
