//! A light estimate made from a frame's own pixels, for captures that record none (every
//! phone app but Objectron's), and to tell when a recorded one disagrees with what the frame
//! shows.
//!
//! Grey world: a scene's surfaces average to a neutral grey of 18 % reflectance. So the
//! frame's mean linear colour, over pixels neither black nor clipped, is taken to be that grey
//! under the frame's light:
//! - **ambient intensity**: 1000 lm × the mean luminance ÷ the luminance an 18 % grey floor
//!   has under arsynth's neutral lights (1000 lm, 6500 K, `[lighting]`) tinted by the
//!   estimated temperature (as the renderer tints them), times the capture's
//!   median exposure time ÷ the frame's where the capture records it (a frame exposed longer
//!   saw a darker scene). Objects lit by it then look as bright beside the real surfaces as
//!   an 18 % grey would;
//! - **colour temperature**: the Planckian temperature whose colour, as the renderer tints
//!   light by it (`color::kelvin_to_linear_rgb`, 6500 K white), has the chromaticity of the
//!   mean colour (a search over 1700–15000 K, in log-ratio space).
//!
//! A main light direction is not estimated: a frame's statistics do not give it reliably, so
//! the config's `lighting.default_direction` lights such frames.

use super::{lighting_for, plane_light};
use crate::color::{kelvin_to_linear_rgb, srgb_to_linear};
use crate::config::LightingConfig;
use crate::scene::LightEstimate;
use glam::DVec3;

/// Reflectance grey world assumes.
const GREY: f64 = 0.18;
/// Pixels darker than this or with a channel above `CLIPPED` (linear) say little of the light.
const DARK: f32 = 0.005;
const CLIPPED: f32 = 0.97;

/// The mean linear RGB of a frame (sRGB8, every `step`-th pixel each way), over pixels
/// neither black nor clipped.
pub(crate) fn mean_linear(rgb: &[u8], width: u32, height: u32) -> DVec3 {
    let step = ((width.max(height) / 320).max(1)) as usize;
    let (mut sum, mut n) = (DVec3::ZERO, 0usize);
    for y in (0..height as usize).step_by(step) {
        for x in (0..width as usize).step_by(step) {
            let i = (y * width as usize + x) * 3;
            let c = [srgb_to_linear(rgb[i]), srgb_to_linear(rgb[i + 1]), srgb_to_linear(rgb[i + 2])];
            if c.iter().all(|v| *v < CLIPPED) && c.iter().any(|v| *v > DARK) {
                sum += DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64);
                n += 1;
            }
        }
    }
    if n == 0 {
        DVec3::splat(GREY)
    } else {
        sum / n as f64
    }
}

/// Luminance of an 18 % grey floor under the neutral estimate and `cfg`'s lights.
fn neutral_grey_luminance(cfg: &LightingConfig) -> f64 {
    let (ambient, sun) = plane_light(&lighting_for(&LightEstimate::neutral(), cfg, None), DVec3::Y);
    GREY * (ambient + sun) as f64
}

/// The estimate of a frame whose mean linear colour is `mean`, exposed `exposure_ratio`
/// times shorter than the capture's median (1 where unknown).
pub(crate) fn estimate(mean: DVec3, exposure_ratio: f64, cfg: &LightingConfig) -> LightEstimate {
    let luminance = mean.dot(super::sh::LUMINANCE);
    let kelvin = temperature_of(mean);
    // The renderer tints the estimate's light by its temperature, which dims it by the tint's
    // luminance: the intensity is what gives the frame's luminance once tinted.
    let tint = kelvin_to_linear_rgb(kelvin).dot(super::sh::LUMINANCE);
    LightEstimate {
        ambient_intensity: 1000.0 * luminance / (neutral_grey_luminance(cfg) * tint) * exposure_ratio,
        ambient_color_temperature: kelvin,
        spherical_harmonics: None,
        primary_light: None,
    }
}

/// The Planckian temperature (K) whose renderer colour has `rgb`'s chromaticity.
pub(crate) fn temperature_of(rgb: DVec3) -> f64 {
    let ratios = |c: DVec3| {
        let c = c.max(DVec3::splat(1e-6));
        DVec3::new((c.x / c.y).ln(), 0.0, (c.z / c.y).ln())
    };
    let want = ratios(rgb);
    let cost = |k: f64| (ratios(kelvin_to_linear_rgb(k)) - want).length_squared();
    // Golden-section search over log K: the cost is unimodal along the locus.
    let (mut lo, mut hi) = (1700f64.ln(), 15000f64.ln());
    let g = 0.618_033_988_749_895;
    for _ in 0..60 {
        let (a, b) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if cost(a.exp()) < cost(b.exp()) {
            hi = b;
        } else {
            lo = a;
        }
    }
    ((lo + hi) / 2.0).exp()
}

/// Estimates over a capture, smoothed in time: the running median over `window` frames of
/// log intensity and of temperature (one bad frame, a flash, moves nothing).
pub(crate) fn smooth(estimates: &mut [LightEstimate], window: usize) {
    let n = estimates.len();
    let logs: Vec<f64> = estimates.iter().map(|e| e.ambient_intensity.max(1e-6).ln()).collect();
    let temps: Vec<f64> = estimates.iter().map(|e| e.ambient_color_temperature).collect();
    let median = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    for (i, e) in estimates.iter_mut().enumerate() {
        let (a, b) = (i.saturating_sub(window / 2), (i + window / 2 + 1).min(n));
        e.ambient_intensity = median(&logs[a..b]).exp();
        e.ambient_color_temperature = median(&temps[a..b]);
    }
}

/// How many times brighter a white surface facing up would be lit by `recorded` than the
/// frame (mean linear colour `mean`) shows its scene lit; far from 1 means the recorded
/// estimate will render objects too dark or too bright beside the frame.
pub(crate) fn recorded_against_frame(recorded: &LightEstimate, mean: DVec3, cfg: &LightingConfig) -> f64 {
    let (ambient, sun) = plane_light(&lighting_for(recorded, cfg, None), DVec3::Y);
    let recorded_grey = GREY * (ambient + sun) as f64;
    recorded_grey / mean.dot(super::sh::LUMINANCE).max(1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grey_under_a_known_light_gives_that_light_back() {
        let cfg = LightingConfig::default();
        for (lm, k) in [(1000.0, 6500.0), (600.0, 3200.0), (1500.0, 5400.0), (960.0, 8000.0)] {
            let truth =
                LightEstimate { ambient_intensity: lm, ambient_color_temperature: k, spherical_harmonics: None, primary_light: None };
            // The radiance an 18 % grey floor has under it, as the renderer lights it.
            let l = lighting_for(&truth, &cfg, None);
            let ambient: DVec3 = (0..9).map(|i| l.irradiance_sh[i].as_dvec3() * super::super::sh::basis(DVec3::Y)[i]).sum();
            let sun = l.directional.as_dvec3() * (-l.direction.as_dvec3().normalize()).dot(DVec3::Y).max(0.0) / std::f64::consts::PI;
            let mean = (ambient + sun) * GREY;
            let e = estimate(mean, 1.0, &cfg);
            assert!((e.ambient_intensity / lm - 1.0).abs() < 0.01, "{lm} lm → {}", e.ambient_intensity);
            assert!((e.ambient_color_temperature - k).abs() < 50.0, "{k} K → {}", e.ambient_color_temperature);
            assert!((recorded_against_frame(&truth, mean, &cfg) - 1.0).abs() < 0.01);
        }
    }

    #[test]
    fn smoothing_ignores_one_odd_frame() {
        let e = |lm: f64| LightEstimate {
            ambient_intensity: lm,
            ambient_color_temperature: 5000.0,
            spherical_harmonics: None,
            primary_light: None,
        };
        let mut v = vec![e(900.0), e(910.0), e(5000.0), e(905.0), e(900.0)];
        smooth(&mut v, 5);
        assert!(v.iter().all(|x| x.ambient_intensity < 1000.0), "{v:?}");
    }
}
