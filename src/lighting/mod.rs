//! From a frame's light estimate (or an environment map) to the renderer's lights, in linear
//! RGB: diffuse irradiance as order-2 SH, one directional light (cast shadows), and the
//! environment for reflections.
//!
//! Sources, in order:
//! 1. the estimate's SH (ARKit/ARCore, world frame): the dominant light is taken out of it
//!    (along the estimate's primary direction when it has one) and becomes the directional
//!    light, the rest is the ambient;
//! 2. an environment map (the scene's or the config's): projected to SH, dominant light
//!    extracted the same way, normalized so that a neutral estimate (1000 lm) gives the
//!    configured brightness, scaled by the estimate's ambient intensity;
//! 3. neither: a uniform ambient and a directional light from the config, tinted by the
//!    estimate's colour temperature and scaled by its intensity (1000 lm = neutral).

pub(crate) mod environment;
pub(crate) mod from_frames;
pub(crate) mod sh;

use crate::color::kelvin_to_linear_rgb;
use crate::config::LightingConfig;
use crate::scene::LightEstimate;
use environment::Environment;
use glam::{DVec3, Vec3};
use sh::{Sh9, LUMINANCE};
use std::f64::consts::PI;

/// Lighting for one frame, already in linear RGB (made by [`to_render`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Lighting {
    /// World direction the directional light travels in.
    pub direction: glam::Vec3,
    /// Its irradiance on a surface facing it.
    pub directional: glam::Vec3,
    /// Ambient irradiance SH divided by π (diffuse = albedo × Σ cₖ Yₖ(n)).
    pub irradiance_sh: [glam::Vec3; 9],
    /// Radiance scale of the frame's environment map (0: reflect the SH instead).
    pub environment_scale: f32,
    /// Render the shadow map (objects shadow each other and the planes).
    pub shadows: bool,
    /// 0–1: share of the directional light a shadow removes.
    pub shadow_strength: f32,
    /// Spacing of the shadow filter taps, texels.
    pub shadow_softness: f32,
    /// Environment map rotation about +y, radians.
    pub environment_rotation: f32,
}

/// The lights of one frame, world frame, linear RGB.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FrameLights {
    /// Ambient radiance (the directional light taken out).
    pub ambient: Sh9,
    /// World direction the directional light travels in (from the light toward the scene).
    pub direction: DVec3,
    /// Irradiance of the directional light on a surface facing it.
    pub directional: DVec3,
    /// Stored environment radiance → this frame's radiance (0: no environment).
    pub environment_scale: f64,
    /// The colour-temperature tint the lights carry (source 3 only), which a camera's white
    /// balance partly removes; `None` for SH and environment light, already in camera colours.
    pub temperature_tint: Option<DVec3>,
}

/// An environment map with its SH and the factor that normalizes it, computed once per job.
pub(crate) struct PreparedEnvironment {
    pub env: Environment,
    pub sh: Sh9,
    /// Makes white surfaces facing up and sideways as bright, on average, as under the
    /// config's neutral lights.
    pub normalization: f64,
    /// Where its light comes from: toward the dominant light, world frame.
    pub dominant: Option<DVec3>,
}

impl PreparedEnvironment {
    pub(crate) fn new(env: Environment, cfg: &LightingConfig) -> Self {
        let sh = env.sh();
        // Mean brightness of white surfaces facing up and sideways (what a camera sees of an
        // object on a floor), over the upper directions of a 3×3×3 grid.
        let dirs: Vec<DVec3> = sh::grid_directions().into_iter().filter(|v| v.y >= 0.0).collect();
        let mean = |f: &dyn Fn(DVec3) -> f64| dirs.iter().map(|d| f(*d)).sum::<f64>() / dirs.len() as f64;
        let irradiance = sh.irradiance();
        let env_mean = mean(&|d| irradiance.eval(d).dot(LUMINANCE) / PI);
        let default_toward = -DVec3::from_array(cfg.default_direction).normalize();
        let reference = mean(&|d| cfg.ambient + cfg.directional * d.dot(default_toward).max(0.0) / PI);
        let normalization = if env_mean > 1e-12 { reference / env_mean } else { 1.0 };
        let dominant = sh.dominant_light().map(|(d, _)| d);
        PreparedEnvironment { env, sh, normalization, dominant }
    }
}

/// The lights for a frame with light estimate `estimate` (see the module doc for the order
/// of sources).
pub(crate) fn frame_lights(estimate: &LightEstimate, cfg: &LightingConfig, env: Option<&PreparedEnvironment>) -> FrameLights {
    let scale = estimate.ambient_intensity / 1000.0;
    let estimate_toward = estimate.primary_light.as_ref().map(|p| -DVec3::from_array(p.direction).normalize());
    let env_scale = env.map_or(0.0, |e| e.normalization * scale * cfg.environment_exposure);
    // Takes the dominant light out of an SH radiance: along `toward` when given.
    let split = |radiance: Sh9, toward: Option<DVec3>| -> FrameLights {
        let toward =
            toward.or_else(|| radiance.dominant_light().map(|(d, _)| d)).unwrap_or(-DVec3::from_array(cfg.default_direction).normalize());
        let (ambient, sun) = radiance.split_directional(toward);
        FrameLights { ambient, direction: -toward, directional: sun, environment_scale: env_scale, temperature_tint: None }
    };
    match (&estimate.spherical_harmonics, env) {
        (Some(sh), _) if cfg.use_estimate_sh => split(Sh9::from_triples(sh).scaled(cfg.estimate_sh_scale), estimate_toward),
        (_, Some(e)) => split(e.sh.scaled(env_scale), e.dominant),
        _ => {
            let tint = kelvin_to_linear_rgb(estimate.ambient_color_temperature);
            let (direction, directional) = match &estimate.primary_light {
                Some(p) => (DVec3::from_array(p.direction), cfg.directional * p.intensity / 1000.0),
                None => (DVec3::from_array(cfg.default_direction), cfg.directional * scale),
            };
            FrameLights {
                ambient: Sh9::constant(tint * cfg.ambient * scale),
                direction: direction.normalize(),
                directional: tint * directional,
                environment_scale: env_scale,
                temperature_tint: Some(tint),
            }
        }
    }
}

/// The renderer's form of a frame's lights.
pub(crate) fn lighting_for(estimate: &LightEstimate, cfg: &LightingConfig, env: Option<&PreparedEnvironment>) -> Lighting {
    to_render(&frame_lights(estimate, cfg, env), cfg)
}

/// Irradiance SH pre-divided by π (diffuse = albedo × Σ cₖ Yₖ(n)), shadow settings.
pub(crate) fn to_render(l: &FrameLights, cfg: &LightingConfig) -> Lighting {
    let e = l.ambient.irradiance().scaled(1.0 / PI);
    Lighting {
        direction: l.direction.normalize().as_vec3(),
        directional: l.directional.as_vec3(),
        irradiance_sh: e.0.map(|c| c.as_vec3()),
        environment_scale: l.environment_scale as f32,
        shadows: cfg.shadows.enabled,
        shadow_strength: cfg.shadows.strength as f32,
        shadow_softness: cfg.shadows.softness as f32,
        environment_rotation: cfg.environment_rotation_deg.to_radians() as f32,
    }
}

/// What the shadow catcher takes away on a plane with unit normal `normal`: the luminance of
/// the ambient irradiance there, and of the directional light's irradiance ÷ π (the shaders'
/// `ambient_irradiance` and sun terms, computed once per frame on the CPU).
pub(crate) fn plane_light(l: &Lighting, normal: DVec3) -> (f32, f32) {
    let n = normal.as_vec3();
    let y = sh::basis(n.as_dvec3());
    let ambient = (0..9).map(|k| l.irradiance_sh[k] * y[k] as f32).sum::<Vec3>().max(Vec3::ZERO);
    let luminance = LUMINANCE.as_vec3();
    let light_dir = l.direction.normalize_or(Vec3::NEG_Y);
    let sun = l.directional.dot(luminance) * n.dot(-light_dir).max(0.0) / std::f32::consts::PI;
    (ambient.dot(luminance), sun)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ambient_up(l: &FrameLights) -> DVec3 {
        l.ambient.irradiance().eval(DVec3::Y) / PI
    }

    #[test]
    fn neutral_estimate_gives_config_strengths() {
        let cfg = LightingConfig::default();
        let l = frame_lights(&LightEstimate::neutral(), &cfg, None);
        let a = ambient_up(&l);
        assert!((a.x - cfg.ambient).abs() < 1e-6 && (a.x - a.z).abs() < 1e-6, "{a}");
        assert!((l.directional.x - cfg.directional).abs() < 1e-9);
        let dim = frame_lights(&LightEstimate { ambient_intensity: 500.0, ..LightEstimate::neutral() }, &cfg, None);
        assert!((ambient_up(&dim).y * 2.0 - a.y).abs() < 1e-6);
        let warm = frame_lights(&LightEstimate { ambient_color_temperature: 2700.0, ..LightEstimate::neutral() }, &cfg, None);
        assert!(warm.directional.x > warm.directional.z && ambient_up(&warm).x > ambient_up(&warm).z);
    }

    #[test]
    fn estimate_sh_splits_into_sun_and_ambient() {
        let cfg = LightingConfig::default();
        let toward = DVec3::new(0.3, 0.9, 0.1).normalize();
        let sun = DVec3::new(2.0, 1.8, 1.5);
        let amb = DVec3::new(0.2, 0.25, 0.3);
        let radiance = Sh9::directional(toward, sun).add(&Sh9::constant(amb));
        let triples: Vec<f64> = radiance.0.iter().flat_map(|c| c.to_array()).collect();
        let est = LightEstimate { spherical_harmonics: Some(triples), ..LightEstimate::neutral() };
        let l = frame_lights(&est, &cfg, None);
        assert!((l.direction + toward).length() < 1e-9, "the light travels away from where it comes from");
        assert!((l.directional - sun).abs().max_element() < 1e-9, "{}", l.directional);
        assert!((ambient_up(&l) - amb).abs().max_element() < 1e-9, "{}", ambient_up(&l));
    }

    #[test]
    fn an_environment_is_normalized_to_the_neutral_brightness() {
        let cfg = LightingConfig::default();
        // Two skies of very different absolute brightness light the scene alike.
        let dim = PreparedEnvironment::new(Environment::from_fn(64, 32, |d| DVec3::splat(0.4) * (1.0 + d.y)), &cfg);
        let bright = PreparedEnvironment::new(Environment::from_fn(64, 32, |d| DVec3::splat(400.0) * (1.0 + d.y)), &cfg);
        let a = frame_lights(&LightEstimate::neutral(), &cfg, Some(&dim));
        let b = frame_lights(&LightEstimate::neutral(), &cfg, Some(&bright));
        // (The maps are stored as f32: equal to float precision.)
        assert!((a.directional - b.directional).abs().max_element() < 1e-5, "{} vs {}", a.directional, b.directional);
        assert!((ambient_up(&a) - ambient_up(&b)).abs().max_element() < 1e-5);
        assert!((dim.normalization / bright.normalization / 1000.0 - 1.0).abs() < 1e-5);
        assert!(a.direction.y < -0.9, "a sky brighter above lights from above: {}", a.direction);
        // Half the lumens, half the light.
        let half = frame_lights(&LightEstimate { ambient_intensity: 500.0, ..LightEstimate::neutral() }, &cfg, Some(&dim));
        assert!((ambient_up(&half) * 2.0 - ambient_up(&a)).abs().max_element() < 1e-9);
    }
}
