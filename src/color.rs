//! Colour: sRGB transfer functions, coverage-weighted compositing over a frame, colour temperature.

use glam::DVec3;
use std::sync::OnceLock;

/// The index of a neighbour of (x, y) whose centre an object covers (colour alpha 255):
/// where an edge pixel whose own centre missed takes its colour from.
pub(crate) fn covered_neighbour(color: &[u8], width: usize, height: usize, x: usize, y: usize) -> Option<usize> {
    const NEIGHBOURS: [(isize, isize); 8] = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)];
    NEIGHBOURS.iter().find_map(|(dx, dy)| {
        let (nx, ny) = (x as isize + dx, y as isize + dy);
        let inside = nx >= 0 && ny >= 0 && (nx as usize) < width && (ny as usize) < height;
        let j = ny as usize * width + nx as usize;
        (inside && color[j * 4 + 3] == 255).then_some(j)
    })
}

/// Darkens an RGB8 frame by a per-pixel factor (255 = untouched, bytes kept exactly), in linear light.
pub(crate) fn darken(rgb: &mut [u8], shade: &[u8]) {
    let to_lin = lut_to_linear();
    for (px, &s) in rgb.chunks_exact_mut(3).zip(shade) {
        if s < 255 {
            let f = s as f32 / 255.0;
            for c in px.iter_mut() {
                *c = encode_fast(to_lin[*c as usize] * f);
            }
        }
    }
}

pub(crate) fn srgb_to_linear(v: u8) -> f32 {
    lut_to_linear()[v as usize]
}

fn srgb_decode(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn srgb_encode(l: f32) -> f32 {
    if l <= 0.003_130_8 {
        l * 12.92
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}

pub(crate) fn linear_to_srgb(l: f32) -> u8 {
    (srgb_encode(l.clamp(0.0, 1.0)) * 255.0 + 0.5) as u8
}

/// `linear_to_srgb(l)`, exactly, without `powf`: the number of its steps at or below `l`,
/// found by binary search (for mip chains, where millions of pixels are encoded per texture).
pub(crate) fn linear_to_srgb_exact(l: f32) -> u8 {
    let steps = srgb_steps();
    steps.partition_point(|&t| t <= l) as u8
}

/// `steps[v - 1]` = the least linear value that `linear_to_srgb` takes to v or more (v ≥ 1),
/// by bisection over the bit patterns of non-negative floats (which order as integers).
fn srgb_steps() -> &'static [f32; 255] {
    static STEPS: OnceLock<[f32; 255]> = OnceLock::new();
    STEPS.get_or_init(|| {
        std::array::from_fn(|i| {
            let v = i as u8 + 1;
            let (mut lo, mut hi) = (0u32, 1.0f32.to_bits());
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if linear_to_srgb(f32::from_bits(mid)) >= v {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            f32::from_bits(lo)
        })
    })
}

/// sRGB byte → linear light, all 256 values.
pub(crate) fn lut_to_linear() -> &'static [f32; 256] {
    static LUT: OnceLock<[f32; 256]> = OnceLock::new();
    LUT.get_or_init(|| std::array::from_fn(|i| srgb_decode(i as f32 / 255.0)))
}

const ENCODE_STEPS: usize = 4096;

fn lut_to_srgb() -> &'static [u8; ENCODE_STEPS + 1] {
    static LUT: OnceLock<[u8; ENCODE_STEPS + 1]> = OnceLock::new();
    LUT.get_or_init(|| {
        std::array::from_fn(|i| {
            // Index by sqrt(linear) so that dark values keep their precision.
            let s = i as f32 / ENCODE_STEPS as f32;
            linear_to_srgb(s * s)
        })
    })
}

/// [`encode_fast`]'s table, for the GPU's compositing (which looks values up the same way).
pub(crate) fn encode_fast_table() -> &'static [u8; ENCODE_STEPS + 1] {
    lut_to_srgb()
}

pub(crate) fn encode_fast(l: f32) -> u8 {
    let s = l.clamp(0.0, 1.0).sqrt();
    lut_to_srgb()[(s * ENCODE_STEPS as f32 + 0.5) as usize]
}

/// Composites rendered objects over an RGB8 frame, in linear light. `color` holds the shaded
/// colour (sRGB RGBA) where a pixel centre is covered (alpha 255); `coverage` is the share of
/// each pixel the objects cover (MSAA samples). An edge pixel whose centre is not covered takes
/// its colour from a covered neighbour. Pixels with zero coverage keep the frame's bytes exactly.
pub(crate) fn composite_covered(color: &[u8], coverage: &[u8], width: usize, background_rgb: &[u8], out_rgb: &mut [u8]) {
    let to_lin = lut_to_linear();
    let height = coverage.len() / width.max(1);
    for (i, &a) in coverage.iter().enumerate() {
        let bg = &background_rgb[i * 3..i * 3 + 3];
        let dst = &mut out_rgb[i * 3..i * 3 + 3];
        if a == 0 {
            dst.copy_from_slice(bg);
            continue;
        }
        let source = if color[i * 4 + 3] == 255 { Some(i) } else { covered_neighbour(color, width, height, i % width, i / width) };
        let Some(j) = source else {
            dst.copy_from_slice(bg);
            continue;
        };
        let src = &color[j * 4..j * 4 + 3];
        if a == 255 {
            dst.copy_from_slice(src);
        } else {
            let alpha = a as f32 / 255.0;
            for c in 0..3 {
                dst[c] = encode_fast(alpha * to_lin[src[c] as usize] + (1.0 - alpha) * to_lin[bg[c] as usize]);
            }
        }
    }
}

/// Linear-sRGB colour of a black body at `kelvin`, normalised so that 6500 K is (1, 1, 1).
/// Planckian locus chromaticity by Kim et al.'s cubic fits (1667–25000 K).
pub(crate) fn kelvin_to_linear_rgb(kelvin: f64) -> DVec3 {
    let raw = |k: f64| {
        let (x, y) = planckian_xy(k.clamp(1667.0, 25000.0));
        let xyz = DVec3::new(x / y, 1.0, (1.0 - x - y) / y);
        // XYZ → linear sRGB (D65).
        DVec3::new(
            3.2404542 * xyz.x - 1.5371385 * xyz.y - 0.4985314 * xyz.z,
            -0.9692660 * xyz.x + 1.8760108 * xyz.y + 0.0415560 * xyz.z,
            0.0556434 * xyz.x - 0.2040259 * xyz.y + 1.0572252 * xyz.z,
        )
        .max(DVec3::ZERO)
    };
    let c = raw(kelvin) / raw(6500.0);
    c / c.max_element().max(1e-9)
}

fn planckian_xy(t: f64) -> (f64, f64) {
    let x = if t <= 4000.0 {
        -0.2661239e9 / t.powi(3) - 0.2343589e6 / t.powi(2) + 0.8776956e3 / t + 0.179910
    } else {
        -3.0258469e9 / t.powi(3) + 2.1070379e6 / t.powi(2) + 0.2226347e3 / t + 0.240390
    };
    let y = if t <= 2222.0 {
        -1.1063814 * x.powi(3) - 1.34811020 * x.powi(2) + 2.18555832 * x - 0.20219683
    } else if t <= 4000.0 {
        -0.9549476 * x.powi(3) - 1.37418593 * x.powi(2) + 2.09137015 * x - 0.16748867
    } else {
        3.0817580 * x.powi(3) - 5.87338670 * x.powi(2) + 3.75112997 * x - 0.37001483
    };
    (x, y)
}

#[cfg(test)]
mod tests {
    /// Encodes every `step`-th float in [0, 1.1] both ways, and a few outside it (every one of
    /// [0, 1.1] with step 1, which the `exhaustive` variant does; CI runs it).
    fn exact_matches_powf(step: usize) {
        let (lo, hi) = (0.0f32.to_bits(), 1.1f32.to_bits());
        for bits in (lo..=hi).step_by(step) {
            let l = f32::from_bits(bits);
            assert_eq!(super::linear_to_srgb_exact(l), super::linear_to_srgb(l), "at {l:e}");
        }
        for l in [-0.1f32, -0.0, f32::NAN, f32::INFINITY, 2.0] {
            assert_eq!(super::linear_to_srgb_exact(l), super::linear_to_srgb(l), "at {l}");
        }
    }

    #[test]
    fn exact_encode_matches_powf() {
        exact_matches_powf(997);
    }

    /// About a minute in release: `cargo test --release -- --ignored exhaustive`.
    #[test]
    #[ignore]
    fn exact_encode_matches_powf_exhaustive() {
        exact_matches_powf(1);
    }

    use super::*;

    #[test]
    fn srgb_round_trip_is_exact() {
        for v in 0..=255u8 {
            assert_eq!(linear_to_srgb(srgb_to_linear(v)), v);
            assert_eq!(encode_fast(srgb_to_linear(v)), v, "fast encode of {v}");
        }
    }

    #[test]
    fn composite_keeps_background_where_uncovered() {
        // Three pixels in a row: uncovered, covered, half-covered edge without a centre hit.
        let color = [0, 0, 0, 0, 200, 10, 10, 255, 0, 0, 0, 0];
        let coverage = [0, 255, 128];
        let bg = [1, 2, 3, 4, 5, 6, 250, 250, 250];
        let mut out = [0u8; 9];
        composite_covered(&color, &coverage, 3, &bg, &mut out);
        assert_eq!(&out[0..3], &[1, 2, 3]);
        assert_eq!(&out[3..6], &[200, 10, 10]);
        // The edge pixel blends its neighbour's colour with the frame.
        assert!(out[6] > 200 && out[6] < 250 && out[7] < 200 && out[7] > 100, "{:?}", &out[6..9]);
    }

    #[test]
    fn color_temperature_matches_the_published_planckian_locus() {
        // CIE 1931 chromaticities of the Planckian radiator (Wyszecki & Stiles; the usual
        // published table): 2700 K, 5000 K, 6500 K.
        let published = [(2700.0, 0.4599, 0.4106), (5000.0, 0.3451, 0.3516), (6500.0, 0.3135, 0.3236)];
        // xy → linear sRGB with the IEC 61966-2-1 matrix, written here independently.
        let rgb = |x: f64, y: f64| {
            let (cx, cy, cz) = (x / y, 1.0, (1.0 - x - y) / y);
            DVec3::new(
                3.2406 * cx - 1.5372 * cy - 0.4986 * cz,
                -0.9689 * cx + 1.8758 * cy + 0.0415 * cz,
                0.0557 * cx - 0.2040 * cy + 1.0570 * cz,
            )
        };
        let white = rgb(published[2].1, published[2].2);
        for (k, x, y) in published {
            let want = rgb(x, y) / white;
            let want = want / want.max_element();
            let got = kelvin_to_linear_rgb(k);
            let err = ((got - want) / want).abs().max_element();
            assert!(err < 0.01, "{k} K: {got} vs published {want} ({:.2} %)", err * 100.0);
        }
    }

    #[test]
    fn color_temperature_is_neutral_at_6500_and_warm_below() {
        let n = kelvin_to_linear_rgb(6500.0);
        assert!((n - DVec3::ONE).abs().max_element() < 1e-9);
        let warm = kelvin_to_linear_rgb(2700.0);
        assert!(warm.x > warm.y && warm.y > warm.z);
        let cold = kelvin_to_linear_rgb(10000.0);
        assert!(cold.z > cold.x);
    }
}
