//! Order-2 spherical harmonics (9 coefficients per colour channel) for lighting: projection
//! of an environment, irradiance by Ramamoorthi & Hanrahan's convolution (2001), and the
//! dominant directional light (Sloan, "Stupid Spherical Harmonics Tricks", 2008).
//!
//! Basis: the real SH in the order (l, m) = (0,0) (1,−1) (1,0) (1,1) (2,−2) (2,−1) (2,0) (2,1)
//! (2,2) of a world direction (x, y, z), as ARKit orders its 27 coefficients
//! (`tools/objectron/make_session.py` writes the same basis).

use glam::DVec3;

/// Radiance (or irradiance) SH: 9 RGB coefficients in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Sh9(pub [DVec3; 9]);

/// Cosine-lobe convolution weights per band: π, 2π/3, π/4.
pub(crate) const IRRADIANCE_BAND: [f64; 3] = [std::f64::consts::PI, 2.0 * std::f64::consts::PI / 3.0, std::f64::consts::PI / 4.0];
const BAND: [usize; 9] = [0, 1, 1, 1, 2, 2, 2, 2, 2];

pub(crate) fn basis(d: DVec3) -> [f64; 9] {
    // 1/(2√π), √3/(2√π), √15/(2√π), √5/(4√π), √15/(4√π)
    const C0: f64 = 0.282_094_791_773_878_14;
    const C1: f64 = 0.488_602_511_902_919_9;
    const C2: f64 = 1.092_548_430_592_079_2;
    const C3: f64 = 0.315_391_565_252_520_05;
    const C4: f64 = 0.546_274_215_296_039_6;
    let (x, y, z) = (d.x, d.y, d.z);
    [C0, C1 * y, C1 * z, C1 * x, C2 * x * y, C2 * y * z, C3 * (3.0 * z * z - 1.0), C2 * x * z, C4 * (x * x - y * y)]
}

impl Sh9 {
    pub(crate) const ZERO: Sh9 = Sh9([DVec3::ZERO; 9]);

    /// Uniform radiance `c` from every direction.
    pub(crate) fn constant(c: DVec3) -> Sh9 {
        let mut s = Sh9::ZERO;
        s.0[0] = c * (4.0 * std::f64::consts::PI).sqrt();
        s
    }

    /// From 27 numbers stored as RGB triples per coefficient (the native scene layout).
    pub(crate) fn from_triples(v: &[f64]) -> Sh9 {
        Sh9(std::array::from_fn(|k| DVec3::new(v[3 * k], v[3 * k + 1], v[3 * k + 2])))
    }

    /// A delta light of radiant intensity `c` arriving from direction `toward_light`.
    pub(crate) fn directional(toward_light: DVec3, c: DVec3) -> Sh9 {
        let y = basis(toward_light.normalize());
        Sh9(std::array::from_fn(|k| c * y[k]))
    }

    pub(crate) fn scaled(&self, s: f64) -> Sh9 {
        Sh9(self.0.map(|c| c * s))
    }

    #[cfg(test)]
    pub(crate) fn add(&self, o: &Sh9) -> Sh9 {
        Sh9(std::array::from_fn(|k| self.0[k] + o.0[k]))
    }

    pub(crate) fn eval(&self, d: DVec3) -> DVec3 {
        let y = basis(d);
        (0..9).map(|k| self.0[k] * y[k]).sum()
    }

    /// The irradiance SH of this radiance: `E(n) = Σ A_l L_lm Y_lm(n)`.
    pub(crate) fn irradiance(&self) -> Sh9 {
        Sh9(std::array::from_fn(|k| self.0[k] * IRRADIANCE_BAND[BAND[k]]))
    }

    /// The dominant light: its direction (toward the light) from the linear band weighted by
    /// luminance, and the colour of the delta light that best fits the SH along it (least
    /// squares over bands 1 and 2, which a uniform ambient does not touch). `None` when the
    /// linear band vanishes.
    pub(crate) fn dominant_light(&self) -> Option<(DVec3, DVec3)> {
        let lum = |c: DVec3| c.dot(LUMINANCE);
        let d = DVec3::new(lum(self.0[3]), lum(self.0[1]), lum(self.0[2]));
        if d.length() < 1e-12 {
            return None;
        }
        let d = d.normalize();
        Some((d, self.fit_directional(d)))
    }

    /// Colour of the delta light from `toward_light` that best fits bands 1–2 of this SH (≥ 0).
    pub(crate) fn fit_directional(&self, toward_light: DVec3) -> DVec3 {
        let y = basis(toward_light.normalize());
        let yy: f64 = y[1..].iter().map(|v| v * v).sum();
        ((1..9).map(|k| self.0[k] * y[k]).sum::<DVec3>() / yy).max(DVec3::ZERO)
    }

    /// Splits this radiance into an ambient SH and a delta light from `toward_light`. The
    /// light is the least-squares fit, scaled down where needed so that what remains is still
    /// an ambient: at least half the mean radiance, and in every direction at least a quarter
    /// of the irradiance there was. A broad source (a window, a softbox) is not a delta: all
    /// of its anisotropy in one light would leave the shadows black.
    pub(crate) fn split_directional(&self, toward_light: DVec3) -> (Sh9, DVec3) {
        let c = self.fit_directional(toward_light);
        let lum = |v: DVec3| v.dot(LUMINANCE);
        let dirs = grid_directions();
        let before: Vec<f64> = dirs.iter().map(|d| lum(self.irradiance().eval(*d))).collect();
        let ok = |k: f64| {
            let rest = self.without_directional(toward_light, c * k);
            let e = rest.irradiance();
            lum(rest.0[0]) >= 0.5 * lum(self.0[0]) && dirs.iter().zip(&before).all(|(d, b)| lum(e.eval(*d)) >= 0.25 * b.max(0.0))
        };
        let k = if ok(1.0) {
            1.0
        } else {
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                if ok(mid) {
                    lo = mid
                } else {
                    hi = mid
                }
            }
            lo
        };
        (self.without_directional(toward_light, c * k), c * k)
    }

    /// This SH without a delta light of colour `c` from `toward_light`; the constant term is
    /// kept ≥ 0 so that what remains is still a plausible ambient.
    pub(crate) fn without_directional(&self, toward_light: DVec3, c: DVec3) -> Sh9 {
        let mut out = Sh9(std::array::from_fn(|k| self.0[k] - Sh9::directional(toward_light, c).0[k]));
        out.0[0] = out.0[0].max(DVec3::ZERO);
        out
    }
}

/// The 26 unit directions from the centre of a 3×3×3 grid to its other cells: a coarse
/// even sampling of the sphere, for checking lights in every direction.
pub(crate) fn grid_directions() -> Vec<DVec3> {
    (0..27)
        .map(|i| DVec3::new((i % 3) as f64 - 1.0, ((i / 3) % 3) as f64 - 1.0, (i / 9) as f64 - 1.0))
        .filter(|v| v.length() > 0.5)
        .map(|v| v.normalize())
        .collect()
}

/// Rec. 709 / sRGB luminance weights of linear RGB.
pub(crate) const LUMINANCE: DVec3 = DVec3::new(0.2126, 0.7152, 0.0722);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_is_orthonormal_on_the_sphere() {
        // Fibonacci sphere quadrature.
        let n = 200_000;
        let mut gram = [[0.0f64; 9]; 9];
        for i in 0..n {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = i as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
            let y = basis(DVec3::new(r * phi.cos(), r * phi.sin(), z));
            for (a, row) in gram.iter_mut().enumerate() {
                for (b, g) in row.iter_mut().enumerate() {
                    *g += y[a] * y[b] * 4.0 * std::f64::consts::PI / n as f64;
                }
            }
        }
        for (a, row) in gram.iter().enumerate() {
            for (b, g) in row.iter().enumerate() {
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 1e-3, "⟨Y{a}, Y{b}⟩ = {g}");
            }
        }
    }

    #[test]
    fn irradiance_of_constant_radiance_is_pi_times_it() {
        let c = DVec3::new(0.3, 0.5, 0.7);
        let e = Sh9::constant(c).irradiance();
        for n in [DVec3::X, DVec3::NEG_Y, DVec3::new(0.3, 0.4, -0.5).normalize()] {
            assert!((e.eval(n) - c * std::f64::consts::PI).abs().max_element() < 1e-5);
        }
    }

    #[test]
    fn irradiance_of_a_directional_light_is_close_to_its_clamped_cosine() {
        // Order 2 approximates max(cos, 0) to within ~0.1 of the peak (Ramamoorthi & Hanrahan).
        let d = DVec3::new(0.2, 0.9, -0.3).normalize();
        let e = Sh9::directional(d, DVec3::ONE).irradiance();
        for n in [d, DVec3::Y, DVec3::X, -d] {
            let want = n.dot(d).max(0.0);
            assert!((e.eval(n).x - want).abs() < 0.1, "n {n}: {} vs {want}", e.eval(n).x);
        }
        let (dir, c) = Sh9::directional(d, DVec3::new(2.0, 1.0, 0.5)).dominant_light().unwrap();
        assert!(dir.dot(d) > 1.0 - 1e-9);
        assert!((c - DVec3::new(2.0, 1.0, 0.5)).abs().max_element() < 1e-9);
    }
}
