//! `[placement]`: where and how objects are put on the scene's planes.

use super::check::{at_least, count_at_least, range, within};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SizeSource {
    /// Metric size as the mesh (after its canonical scale) says.
    Mesh,
    /// Length drawn per instance from the category prior (shoes 0.22–0.32 m).
    Prior,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlacementConfig {
    /// Each object must be in view (box centre inside the image, and `camera_distance_m` from the camera) in at least this share of its sequence's frames.
    pub min_visible_fraction: f64,
    /// Distance from the camera to an object's box centre, metres, [min, max], for a frame to count as showing it (and for the frame a placement is aimed from): keeps objects where the camera path sees them, not metres down a walked corridor.
    pub camera_distance_m: [f64; 2],
    /// Gap kept between object footprints and to the plane's boundary, metres.
    pub margin_m: f64,
    /// Tries per object before giving up on it.
    pub max_attempts: usize,
    pub size: SizeSource,
    /// Placement targets are cast through this central share of the image.
    pub target_region: f64,
    /// How objects lie on their plane: shares of upright and resting poses.
    pub poses: PoseShares,
}

impl Default for PlacementConfig {
    fn default() -> Self {
        PlacementConfig {
            min_visible_fraction: 0.5,
            camera_distance_m: [0.2, 3.0],
            margin_m: 0.01,
            max_attempts: 300,
            size: SizeSource::Mesh,
            target_region: 0.9,
            poses: PoseShares::default(),
        }
    }
}

/// Relative shares of the two ways an object is put on its plane (e.g. 0.8 and 0.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseShares {
    /// Standing on its sole (the canonical −y down) with a random yaw.
    pub upright: f64,
    /// Lying as a dropped object comes to rest: a stable face of its convex hull, drawn by its
    /// quasi-static probability, then a random yaw (on its side, upside down, leaning).
    pub resting: f64,
}

impl Default for PoseShares {
    fn default() -> Self {
        PoseShares { upright: 1.0, resting: 0.0 }
    }
}

impl PlacementConfig {
    pub(super) fn validate(&self) -> Result<()> {
        within("placement.min_visible_fraction", self.min_visible_fraction, 0.0, 1.0)?;
        range("placement.camera_distance_m", self.camera_distance_m, 0.0, 1000.0)?;
        if !(self.target_region > 0.0 && self.target_region <= 1.0) {
            bail!("placement.target_region must lie in (0, 1], got {}", self.target_region);
        }
        at_least("placement.margin_m", self.margin_m, 0.0)?;
        count_at_least("placement.max_attempts", self.max_attempts, 1)?;
        let PoseShares { upright, resting } = self.poses;
        if !(upright.is_finite() && resting.is_finite() && upright >= 0.0 && resting >= 0.0 && upright + resting > 0.0) {
            bail!("placement.poses = {{ upright = {upright}, resting = {resting} }}: shares must be ≥ 0 and not both 0");
        }
        Ok(())
    }
}
