//! Equirectangular HDR environments (EXR): the source of specular reflections, and of the
//! diffuse SH and dominant light when a frame has no estimate of its own.
//!
//! Mapping (world frame, +y up): pixel column u ∈ [0, 1) is the azimuth φ = 2π·u − π plus the
//! configured rotation, row v ∈ [0, 1) the polar angle θ = π·v from +y; the direction is
//! (sin θ sin φ, cos θ, −sin θ cos φ), so the image centre looks along −z.

use super::sh::{basis, Sh9};
use anyhow::{bail, Context, Result};
use glam::DVec3;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug)]
pub(crate) struct Environment {
    pub path: PathBuf,
    pub width: usize,
    pub height: usize,
    /// Linear RGB radiance, row-major, top row first; negative input values clamped to 0.
    pub rgb: Vec<[f32; 3]>,
    /// Azimuth rotation in radians (added to φ).
    pub rotation: f64,
    /// Input samples that were negative (clamped to 0) or had a negative channel.
    pub clamped: usize,
}

impl Environment {
    pub(crate) fn load(path: &Path, rotation_deg: f64) -> Result<Environment> {
        let (width, height, mut rgb) = crate::io::codec::read_exr_rgb(path)
            .with_context(|| format!("reading environment {} (an equirectangular RGB EXR)", path.display()))?;
        if width < 4 || height < 2 {
            bail!("environment {} is {width}×{height}; too small", path.display());
        }
        if width != 2 * height {
            log::warn!("environment {} is {width}×{height}, not 2:1 as equirectangular maps are", path.display());
        }
        let mut clamped = 0;
        for (i, p) in rgb.iter_mut().enumerate() {
            if p.iter().any(|v| !v.is_finite()) {
                bail!("environment {}: pixel ({}, {}) is not finite ({p:?})", path.display(), i % width, i / width);
            }
            if p.iter().any(|v| *v < 0.0) {
                clamped += 1;
                *p = p.map(|v| v.max(0.0));
            }
        }
        Ok(Environment { path: path.to_path_buf(), width, height, rgb, rotation: rotation_deg.to_radians(), clamped })
    }

    #[cfg(test)]
    pub(crate) fn from_fn(width: usize, height: usize, f: impl Fn(DVec3) -> DVec3) -> Environment {
        let mut e = Environment { path: PathBuf::from("<generated>"), width, height, rgb: vec![], rotation: 0.0, clamped: 0 };
        e.rgb =
            (0..width * height).map(|i| f(e.direction((i % width) as f64 + 0.5, (i / width) as f64 + 0.5)).as_vec3().to_array()).collect();
        e
    }

    /// World direction at pixel coordinates (x, y) (pixel centres at +0.5).
    pub(crate) fn direction(&self, x: f64, y: f64) -> DVec3 {
        let phi = 2.0 * std::f64::consts::PI * x / self.width as f64 - std::f64::consts::PI + self.rotation;
        let theta = std::f64::consts::PI * y / self.height as f64;
        DVec3::new(theta.sin() * phi.sin(), theta.cos(), -theta.sin() * phi.cos())
    }

    /// SH projection of the radiance, each pixel weighted by its exact solid angle
    /// (2π/W · (cos θ₀ − cos θ₁)), which sum to 4π.
    pub(crate) fn sh(&self) -> Sh9 {
        let (w, h) = (self.width, self.height);
        let mut acc = [DVec3::ZERO; 9];
        for y in 0..h {
            let t0 = std::f64::consts::PI * y as f64 / h as f64;
            let t1 = std::f64::consts::PI * (y + 1) as f64 / h as f64;
            let weight = 2.0 * std::f64::consts::PI / w as f64 * (t0.cos() - t1.cos());
            for x in 0..w {
                let c = self.rgb[y * w + x];
                let l = DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) * weight;
                let b = basis(self.direction(x as f64 + 0.5, y as f64 + 0.5));
                for k in 0..9 {
                    acc[k] += l * b[k];
                }
            }
        }
        Sh9(acc)
    }

    /// Mip chain of RGBA half floats (each level a 2×2 box filter of the one above), for
    /// rough reflections: level 0 first.
    pub(crate) fn mip_chain(&self, scale: f32) -> Vec<(u32, u32, Vec<half::f16>)> {
        let mut levels = Vec::new();
        let (mut w, mut h) = (self.width, self.height);
        let mut cur: Vec<[f32; 3]> = self.rgb.iter().map(|c| c.map(|v| v * scale)).collect();
        loop {
            levels.push((w as u32, h as u32, cur.iter().flat_map(|c| [c[0], c[1], c[2], 1.0]).map(half::f16::from_f32).collect()));
            if w == 1 && h == 1 {
                break;
            }
            let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
            let at = |x: usize, y: usize| cur[y.min(h - 1) * w + x.min(w - 1)];
            let next: Vec<[f32; 3]> = (0..nw * nh)
                .map(|i| {
                    let (x, y) = (2 * (i % nw), 2 * (i / nw));
                    let s = [at(x, y), at(x + 1, y), at(x, y + 1), at(x + 1, y + 1)];
                    std::array::from_fn(|c| (s[0][c] + s[1][c] + s[2][c] + s[3][c]) * 0.25)
                })
                .collect();
            cur = next;
            (w, h) = (nw, nh);
        }
        levels
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sh_of_a_constant_environment_is_exactly_that_ambient() {
        let c = DVec3::new(0.2, 0.5, 1.3);
        let env = Environment::from_fn(128, 64, |_| c);
        let sh = env.sh();
        let exact = Sh9::constant(c);
        assert!((sh.0[0] - exact.0[0]).abs().max_element() < 1e-6 * exact.0[0].max_element(), "{} vs {}", sh.0[0], exact.0[0]);
        for k in 1..9 {
            assert!(sh.0[k].abs().max_element() < 1e-3, "coefficient {k}: {}", sh.0[k]);
        }
        // So the irradiance is π·c whatever the normal, and no light dominates.
        let e = sh.irradiance();
        for n in [DVec3::Y, DVec3::NEG_Y, DVec3::X, DVec3::new(1.0, 1.0, -1.0).normalize()] {
            assert!((e.eval(n) / std::f64::consts::PI - c).abs().max_element() < 2e-3, "n {n}: {}", e.eval(n));
        }
    }

    #[test]
    fn a_directional_environment_gives_its_direction_back() {
        for (toward, rotation) in
            [(DVec3::new(0.3, 0.8, -0.5), 0.0), (DVec3::new(-0.7, 0.4, 0.6), 40.0), (DVec3::new(0.1, -0.2, 0.97), -90.0)]
        {
            let toward = toward.normalize();
            // A small bright disc (5° radius) over a dim uniform ambient.
            let mut env = Environment::from_fn(512, 256, |_| DVec3::ZERO);
            env.rotation = f64::to_radians(rotation);
            for i in 0..env.rgb.len() {
                let d = env.direction((i % 512) as f64 + 0.5, (i / 512) as f64 + 0.5);
                let v = if d.dot(toward) > 5f64.to_radians().cos() { 200.0 } else { 0.2 };
                env.rgb[i] = [v, v * 0.9, v * 0.8];
            }
            let (dir, colour) = env.sh().dominant_light().unwrap();
            let angle = dir.dot(toward).clamp(-1.0, 1.0).acos().to_degrees();
            assert!(angle < 1.0, "dominant light {dir} is {angle:.2}° from {toward}");
            assert!(colour.x > colour.y && colour.y > colour.z, "its colour is the disc's: {colour}");
        }
    }

    #[test]
    #[ignore = "needs ../shared"]
    fn the_shared_hdris_load_with_their_negative_values_clamped() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/assets/hdri");
        let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}; this test needs ../shared", dir.display()));
        let mut n = 0;
        for e in entries {
            let path = e.unwrap().path();
            if path.extension().is_some_and(|x| x == "exr") {
                let env = Environment::load(&path, 0.0).unwrap();
                assert_eq!((env.width, env.height), (512, 256));
                assert!(env.rgb.iter().flatten().all(|v| *v >= 0.0));
                let (dir, c) = env.sh().dominant_light().expect("indoor HDRIs have a brightest side");
                assert!(dir.is_normalized() && c.max_element() > 0.0);
                let cfg = crate::config::LightingConfig::default();
                let p = crate::lighting::PreparedEnvironment::new(env.clone(), &cfg);
                let l = crate::lighting::frame_lights(&crate::scene::LightEstimate::neutral(), &cfg, Some(&p));
                let up = l.ambient.irradiance().eval(DVec3::Y) / std::f64::consts::PI;
                eprintln!(
                    "{}: {} negative pixels clamped; toward dominant light {:.2}; sun irradiance {:.2}, ambient up {:.2}, normalization {:.3}",
                    path.file_name().unwrap().to_string_lossy(), env.clamped, dir, l.directional, up, p.normalization
                );
                n += 1;
            }
        }
        assert_eq!(n, 5);
    }
}
