//! `[lighting]`: how frames are lit, with `[lighting.shadows]` and `[lighting.contact_shadow]`.

use super::check::{at_least, within};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LightingConfig {
    /// World direction of the directional light when a frame's estimate has no primary light.
    pub default_direction: [f64; 3],
    /// Ambient radiance at a neutral estimate (1000 lm, 6500 K).
    pub ambient: f64,
    /// Directional irradiance at a neutral estimate.
    pub directional: f64,
    /// Equirectangular HDR environment (EXR): reflections, and the lights of frames whose
    /// estimate has no SH. Wins over a scene's own `environment`.
    pub environment: Option<PathBuf>,
    /// Use an environment map at all (the config's or the scene's).
    pub use_environment: bool,
    /// Turns the environment about +y (degrees).
    pub environment_rotation_deg: f64,
    /// Multiplies the environment after its normalization to the neutral brightness.
    pub environment_exposure: f64,
    /// Light frames from their estimate's spherical harmonics when they have them.
    pub use_estimate_sh: bool,
    /// Multiplies the estimate's SH (their units depend on the AR framework).
    pub estimate_sh_scale: f64,
    pub shadows: ShadowConfig,
    pub contact_shadow: ContactShadowConfig,
}

impl Default for LightingConfig {
    fn default() -> Self {
        LightingConfig {
            default_direction: [0.35, -1.0, 0.25],
            ambient: 0.45,
            directional: 2.6,
            environment: None,
            use_environment: true,
            environment_rotation_deg: 0.0,
            environment_exposure: 1.0,
            use_estimate_sh: true,
            estimate_sh_scale: 1.0,
            shadows: ShadowConfig::default(),
            contact_shadow: ContactShadowConfig::default(),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowConfig {
    /// Shadow map for the directional light: objects shadow each other and the plane.
    pub enabled: bool,
    /// Shadow-map side, texels.
    pub map_size: u32,
    /// 0–1: how much of the directional light a shadow takes away on the plane.
    pub strength: f64,
    /// Spacing of the 2×2 filter taps in texels (soft edges; each tap is itself bilinear).
    pub softness: f64,
}

impl Default for ShadowConfig {
    fn default() -> Self {
        ShadowConfig { enabled: true, map_size: 1024, strength: 0.85, softness: 2.0 }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactShadowConfig {
    /// Ambient occlusion on the plane around each object's footprint.
    pub enabled: bool,
    /// 0–1: ambient light taken away right at the footprint.
    pub strength: f64,
    /// Falloff distance as a share of the footprint's shorter side.
    pub radius: f64,
}

impl Default for ContactShadowConfig {
    fn default() -> Self {
        ContactShadowConfig { enabled: true, strength: 0.6, radius: 0.35 }
    }
}

impl LightingConfig {
    pub(super) fn validate(&self) -> Result<()> {
        at_least("lighting.environment_exposure", self.environment_exposure, 0.0)?;
        at_least("lighting.estimate_sh_scale", self.estimate_sh_scale, 0.0)?;
        if !self.environment_rotation_deg.is_finite() {
            bail!("lighting.environment_rotation_deg must be finite, got {}", self.environment_rotation_deg);
        }
        if !(64..=8192).contains(&self.shadows.map_size) {
            bail!("lighting.shadows.map_size must be 64–8192 texels, got {}", self.shadows.map_size);
        }
        within("lighting.shadows.strength", self.shadows.strength, 0.0, 1.0)?;
        at_least("lighting.shadows.softness", self.shadows.softness, 0.0)?;
        within("lighting.contact_shadow.strength", self.contact_shadow.strength, 0.0, 1.0)?;
        super::check::positive("lighting.contact_shadow.radius", self.contact_shadow.radius)?;
        let d = glam::DVec3::from_array(self.default_direction);
        if !d.is_finite() || d.length() < 1e-9 {
            bail!("lighting.default_direction must be a finite non-zero vector, got {:?}", self.default_direction);
        }
        Ok(())
    }
}
