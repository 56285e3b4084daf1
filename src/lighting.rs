//! From a frame's AR light estimate to the renderer's lights (linear RGB).
//! Ambient intensity scales everything (1000 lm = neutral); the colour temperature
//! tints it (6500 K = neutral); the primary light, when the estimate has one, sets the
//! directional light, else the config's default direction is used.

use crate::color::kelvin_to_linear_rgb;
use crate::config::LightingConfig;
use crate::render::Lighting;
use crate::scene::LightEstimate;
use glam::DVec3;

pub fn lighting_for(estimate: &LightEstimate, cfg: &LightingConfig) -> Lighting {
    let scale = estimate.ambient_intensity / 1000.0;
    let tint = kelvin_to_linear_rgb(estimate.ambient_color_temperature);
    let (direction, directional) = match &estimate.primary_light {
        Some(p) => (DVec3::from_array(p.direction), cfg.directional * p.intensity / 1000.0),
        None => (DVec3::from_array(cfg.default_direction), cfg.directional * scale),
    };
    Lighting {
        direction: direction.normalize().as_vec3(),
        directional: (tint * directional).as_vec3(),
        ambient: (tint * cfg.ambient * scale).as_vec3(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neutral_estimate_gives_config_strengths() {
        let cfg = LightingConfig::default();
        let l = lighting_for(&LightEstimate::neutral(), &cfg);
        assert!((l.ambient.x as f64 - cfg.ambient).abs() < 1e-6);
        assert!((l.ambient.x - l.ambient.z).abs() < 1e-6);
        let dim = lighting_for(&LightEstimate { ambient_intensity: 500.0, ..LightEstimate::neutral() }, &cfg);
        assert!((dim.ambient.y * 2.0 - l.ambient.y).abs() < 1e-6);
    }
}
