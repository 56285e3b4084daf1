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
    /// Distance from the camera to an object's box centre, metres, [min, max], for a frame to count as showing it (and for the frame a placement is aimed from): keeps objects where the camera path sees them, not metres down a walked corridor. Left out, each sequence takes [`NEAR_MIN_M`, the median over its frames of the nearest plane point the frame shows + `NEAR_BAND_M`], the band doubled up to `FARTHEST_M` where nothing fits (`plan::placement::distance_ranges`): shoes as close as the path can show them, as real footage has them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera_distance_m: Option<[f64; 2]>,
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
    /// A left and a right shoe side by side: a mesh and its mirror image.
    #[serde(skip_serializing_if = "PairConfig::is_off")]
    pub pairs: PairConfig,
    /// Objects stood close, one behind another as a camera sees them, so that they hide each other.
    #[serde(skip_serializing_if = "ClusterConfig::is_off")]
    pub clusters: ClusterConfig,
}

/// `[placement.pairs]`. A pair is two of a sequence's `sequences.objects`: the drawn mesh and
/// its mirror image (`assets::mirror`), the same size and variant, standing side by side.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PairConfig {
    /// Chance that an object is placed with its mirror image as a pair (while two of the
    /// sequence's objects are left to place); 0: no pairs (the default).
    pub share: f64,
    /// Gap between the two shoes' inner sides, metres, [min, max].
    pub gap_m: [f64; 2],
    /// Each shoe's toe turned outward from the pair's heading, degrees, [min, max].
    pub toe_out_deg: [f64; 2],
    /// At most this far one shoe stands ahead of the other along the heading, metres.
    pub stagger_m: f64,
    /// Share of pairs with one shoe lying on a resting pose other than its sole (kicked off).
    pub lying: f64,
}

impl Default for PairConfig {
    fn default() -> Self {
        PairConfig { share: 0.0, gap_m: [0.02, 0.08], toe_out_deg: [0.0, 15.0], stagger_m: 0.05, lying: 0.0 }
    }
}

impl PairConfig {
    pub(crate) fn is_off(&self) -> bool {
        self.share == 0.0
    }
}

/// `[placement.clusters]`. In a clustered sequence every object after the first stands
/// against one placed before it: behind it, as the sequence's camera sees it on average, or
/// beside it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterConfig {
    /// Share of sequences whose objects are placed as one cluster; 0: none (the default).
    pub share: f64,
    /// Target share of a cluster's later objects put behind another on the line of sight from
    /// the camera's mean direction (the rest stand beside one): the share partly hidden there.
    pub occluded: f64,
    /// How far a hidden object is set off sideways from that line, as a share of the width of
    /// the object in front: 0 is straight behind it, 1 past its edge.
    pub offset: [f64; 2],
    /// Gap between an object's footprint and the one it stands against, metres, [min, max].
    pub gap_m: [f64; 2],
}

impl Default for ClusterConfig {
    fn default() -> Self {
        ClusterConfig { share: 0.0, occluded: 0.7, offset: [0.0, 0.7], gap_m: [0.0, 0.04] }
    }
}

impl ClusterConfig {
    pub(crate) fn is_off(&self) -> bool {
        self.share == 0.0
    }
}

/// The nearest an object's centre comes to the camera where `camera_distance_m` is left out.
pub(crate) const NEAR_MIN_M: f64 = 0.3;
/// How far past the nearest point a sequence's frames show objects may stand where
/// `camera_distance_m` is left out: on the bundled scene the reference model, trained on real
/// shoe footage, finds the boxes with 1.7 times the AP it has on 0.2–3 m (2.2 times at plane
/// scale; README, *The frames it makes*).
pub(crate) const NEAR_BAND_M: f64 = 0.3;

/// The farthest the ranges tried where `camera_distance_m` is left out reach (the old default's).
pub(crate) const FARTHEST_M: f64 = 3.0;

/// `screen_height` that holds for every frame (the default): the widest range allowed.
pub(crate) const ANY_SCREEN_HEIGHT: [f64; 2] = [0.0, 100.0];

impl Default for PlacementConfig {
    fn default() -> Self {
        PlacementConfig {
            min_visible_fraction: 0.5,
            camera_distance_m: None,
            elevation_deg: [-90.0, 90.0],
            azimuth_deg: [0.0, 360.0],
            screen_height: ANY_SCREEN_HEIGHT,
            margin_m: 0.01,
            max_attempts: 300,
            size: SizeSource::Mesh,
            target_region: 0.9,
            poses: PoseShares::default(),
            pairs: PairConfig::default(),
            clusters: ClusterConfig::default(),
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
    /// `camera_distance_m`, once a sequence has resolved it (`plan::placement::distance_ranges`).
    pub(crate) fn distance(&self) -> [f64; 2] {
        self.camera_distance_m.expect("the sequence's distance range is resolved before placement")
    }

    /// Whether a camera at `azimuth` degrees (any turn) lies within `azimuth_deg`.
    pub(crate) fn azimuth_within(&self, azimuth: f64) -> bool {
        let [from, to] = self.azimuth_deg;
        (azimuth - from).rem_euclid(360.0) <= to - from
    }

    pub(super) fn validate(&self) -> Result<()> {
        within("placement.min_visible_fraction", self.min_visible_fraction, 0.0, 1.0)?;
        if let Some(d) = self.camera_distance_m {
            range("placement.camera_distance_m", d, 0.0, 1000.0)?;
        }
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
        let p = &self.pairs;
        within("placement.pairs.share", p.share, 0.0, 1.0)?;
        range("placement.pairs.gap_m", p.gap_m, 0.0, 1.0)?;
        range("placement.pairs.toe_out_deg", p.toe_out_deg, -45.0, 45.0)?;
        within("placement.pairs.stagger_m", p.stagger_m, 0.0, 1.0)?;
        within("placement.pairs.lying", p.lying, 0.0, 1.0)?;
        let c = &self.clusters;
        within("placement.clusters.share", c.share, 0.0, 1.0)?;
        within("placement.clusters.occluded", c.occluded, 0.0, 1.0)?;
        range("placement.clusters.offset", c.offset, 0.0, 2.0)?;
        range("placement.clusters.gap_m", c.gap_m, 0.0, 1.0)?;
        Ok(())
    }
}
