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
    /// Each object must be in view in at least this share of its sequence's frames: its box centre inside the image, in front of the camera, and the frame within every range below (distance, elevation, azimuth, on-screen height).
    pub min_visible_fraction: f64,
    /// Distance from the camera to an object's box centre, metres, [min, max], for a frame to count as showing it (and for the frame a placement is aimed from): keeps objects where the camera path sees them, not metres down a walked corridor.
    pub camera_distance_m: [f64; 2],
    /// The camera's elevation above each object's horizon (its canonical xz plane), degrees, [min, max], for a frame to count as showing it: 90 is straight above.
    pub elevation_deg: [f64; 2],
    /// The camera's azimuth around each object, degrees from its toe (+z) toward its +x side, [from, to], for a frame to count as showing it; may run past 360 (e.g. [300, 420] is the 120° around the toe).
    pub azimuth_deg: [f64; 2],
    /// Height of an object's projected box as a share of the image height, [min, max], for a frame to count as showing it.
    pub screen_height: [f64; 2],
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

/// `screen_height` that holds for every frame (the default): the widest range allowed.
pub(crate) const ANY_SCREEN_HEIGHT: [f64; 2] = [0.0, 100.0];

impl Default for PlacementConfig {
    fn default() -> Self {
        PlacementConfig {
            min_visible_fraction: 0.5,
            camera_distance_m: [0.2, 3.0],
            elevation_deg: [-90.0, 90.0],
            azimuth_deg: [0.0, 360.0],
            screen_height: ANY_SCREEN_HEIGHT,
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
    /// Whether a camera at `azimuth` degrees (any turn) lies within `azimuth_deg`.
    pub(crate) fn azimuth_within(&self, azimuth: f64) -> bool {
        let [from, to] = self.azimuth_deg;
        (azimuth - from).rem_euclid(360.0) <= to - from
    }

    pub(super) fn validate(&self) -> Result<()> {
        within("placement.min_visible_fraction", self.min_visible_fraction, 0.0, 1.0)?;
        range("placement.camera_distance_m", self.camera_distance_m, 0.0, 1000.0)?;
        range("placement.elevation_deg", self.elevation_deg, -90.0, 90.0)?;
        range("placement.screen_height", self.screen_height, ANY_SCREEN_HEIGHT[0], ANY_SCREEN_HEIGHT[1])?;
        let [from, to] = self.azimuth_deg;
        if !(from.is_finite() && to.is_finite() && (-360.0..=360.0).contains(&from) && from < to && to - from <= 360.0) {
            bail!("placement.azimuth_deg = {:?} must be [from, to] with from in [-360, 360] and 0 < to - from ≤ 360", self.azimuth_deg);
        }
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
