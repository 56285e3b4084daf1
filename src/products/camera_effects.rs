//! Camera realism applied: what the phone's camera does to the rendered objects so that they sit in
//! the recorded frame like filmed ones. Exposure and white balance, motion blur from the
//! camera's own motion over the exposure time, defocus, sensor noise at the frame's own level,
//! and JPEG at the frame's own quality. Only RGB changes: masks, NOCS, depth and labels are
//! the renderer's, exact. Background pixels no object touches keep their bytes.

use crate::color::{covered_neighbour, encode_fast, srgb_to_linear};
use crate::plan::camera::CameraDraw;

pub(crate) use crate::render::FrameEffects;

impl FrameEffects {
    /// The effects the plan drew for a frame, with the noise at `frame_noise_sigma` (the
    /// background's own level, 8-bit σ) times the drawn multiple, keyed by `noise_key`.
    pub(crate) fn of(drawn: &CameraDraw, frame_noise_sigma: f32, noise_key: u32) -> FrameEffects {
        FrameEffects {
            gain: drawn.gain,
            motion_px: drawn.motion_px,
            defocus_sigma: drawn.defocus_sigma,
            noise_sigma: frame_noise_sigma * drawn.noise,
            noise_key,
        }
    }
}

/// Noise level of an RGB8 frame, σ in 8-bit units (Immerkær 1996: the mean absolute
/// response of a Laplacian difference mask, which cancels smooth image structure).
pub(crate) fn noise_sigma(rgb: &[u8], width: usize, height: usize) -> f32 {
    if width < 3 || height < 3 {
        return 0.0;
    }
    // The mask is linear: it runs on each channel in integers, and the luma weights after.
    let laplacian = |x: usize, y: usize, c: usize| -> i32 {
        let at = |dx: usize, dy: usize| rgb[((y + dy - 1) * width + x + dx - 1) * 3 + c] as i32;
        at(0, 0) - 2 * at(1, 0) + at(2, 0) - 2 * at(0, 1) + 4 * at(1, 1) - 2 * at(2, 1) + at(0, 2) - 2 * at(1, 2) + at(2, 2)
    };
    let mut sum = 0.0;
    let mut count = 0usize;
    // Every fourth row and second column: plenty of samples at an eighth of the time.
    for y in (1..height - 1).step_by(4) {
        for x in (1..width - 1).step_by(2) {
            let v = 0.299 * laplacian(x, y, 0) as f64 + 0.587 * laplacian(x, y, 1) as f64 + 0.114 * laplacian(x, y, 2) as f64;
            sum += v.abs();
            count += 1;
        }
    }
    ((std::f64::consts::FRAC_PI_2).sqrt() * sum / (6.0 * count as f64)) as f32
}

/// The IJG quality (1–100) a JPEG's luminance quantization table corresponds to; `None`
/// for other files. Uses the ratio of table sums, so the zigzag order does not matter.
pub(crate) fn jpeg_quality(bytes: &[u8]) -> Option<u8> {
    // Sum of the JPEG standard (Annex K) luminance table.
    const STD_LUMINANCE_SUM: f64 = 3688.0;
    if bytes.len() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8 {
        return None;
    }
    let mut at = 2;
    while at + 4 <= bytes.len() {
        if bytes[at] != 0xFF {
            return None;
        }
        let marker = bytes[at + 1];
        if marker == 0xD9 || marker == 0xDA {
            return None;
        }
        let len = u16::from_be_bytes([bytes[at + 2], bytes[at + 3]]) as usize;
        if marker == 0xDB {
            let seg = bytes.get(at + 4..at + 2 + len)?;
            let (pq, tq) = (seg.first()? >> 4, seg.first()? & 15);
            if tq == 0 {
                let sum: f64 = if pq == 0 {
                    seg.get(1..65)?.iter().map(|&v| v as f64).sum()
                } else {
                    seg.get(1..129)?.chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]]) as f64).sum()
                };
                let scale = 100.0 * sum / STD_LUMINANCE_SUM;
                let q = if scale <= 100.0 { (200.0 - scale) / 2.0 } else { 5000.0 / scale };
                return Some(q.round().clamp(1.0, 100.0) as u8);
            }
        }
        at += 2 + len;
    }
    None
}

/// Composites the rendered objects over `background` (RGB8, already darkened by the shadow
/// catcher) with the frame's effects. `color`/`coverage` as [`crate::color::composite_covered`].
/// The GPU's compositing (`render::passes::composite`) follows these steps.
pub(crate) fn composite(color: &[u8], coverage: &[u8], width: usize, background: Vec<u8>, fx: &FrameEffects) -> Vec<u8> {
    let height = coverage.len() / width.max(1);
    // In place: each pixel reads its own background before it is written.
    let mut out = background;
    // The objects' rectangle, grown by the blur's reach.
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
    for (i, &a) in coverage.iter().enumerate() {
        if a > 0 {
            let (x, y) = (i % width, i / width);
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
        }
    }
    if x0 == usize::MAX {
        return out;
    }
    let m = fx.motion_px;
    let reach = fx.reach() as usize;
    let (x0, y0, x1, y1) = (x0.saturating_sub(reach), y0.saturating_sub(reach), (x1 + reach).min(width), (y1 + reach).min(height));
    let (lw, lh) = (x1 - x0, y1 - y0);
    // Premultiplied linear RGBA of the objects, gain applied; edge pixels whose centre missed
    // take their colour from a covered neighbour (as composite_covered does).
    let mut layer = vec![[0f32; 4]; lw * lh];
    for y in y0..y1 {
        for x in x0..x1 {
            let i = y * width + x;
            let a = coverage[i];
            if a == 0 {
                continue;
            }
            let src = if color[i * 4 + 3] == 255 { Some(i) } else { covered_neighbour(color, width, height, x, y) };
            if let Some(j) = src {
                let alpha = a as f32 / 255.0;
                let l = &mut layer[(y - y0) * lw + (x - x0)];
                for c in 0..3 {
                    l[c] = srgb_to_linear(color[j * 4 + c]) * fx.gain[c] * alpha;
                }
                l[3] = alpha;
            }
        }
    }
    // Blurs only reach pixels with some coverage within `reach`: skip the others (most of
    // the rectangle when objects are far apart).
    let active = near_coverage(&layer, lw, lh, reach);
    if m[0].abs() + m[1].abs() >= 0.5 {
        layer = motion_blur(&layer, lw, lh, m, &active);
    }
    if fx.defocus_sigma >= 0.05 {
        crate::filter::convolve_separable(&mut layer, lw, lh, &crate::filter::gaussian_kernel(fx.defocus_sigma as f64), Some(&active));
    }
    let mut noise = crate::rng::NoiseDraws::new(fx.noise_key);
    for y in y0..y1 {
        for x in x0..x1 {
            let l = layer[(y - y0) * lw + (x - x0)];
            if l[3] <= 1.0 / 512.0 {
                continue;
            }
            let i = (y * width + x) * 3;
            let a = l[3].min(1.0);
            for c in 0..3 {
                let lin = l[c] + (1.0 - a) * srgb_to_linear(out[i + c]);
                let mut v = encode_fast(lin) as f32;
                if fx.noise_sigma > 0.0 {
                    v += a * fx.noise_sigma * noise.at((i + c) as u32);
                }
                out[i + c] = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    out
}

/// Per pixel: is any covered pixel within `reach` (Chebyshev distance)? From a summed-area table.
fn near_coverage(layer: &[[f32; 4]], w: usize, h: usize, reach: usize) -> Vec<bool> {
    let mut sat = vec![0u32; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0u32;
        for x in 0..w {
            row += u32::from(layer[y * w + x][3] > 0.0);
            sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
        }
    }
    let mut out = vec![false; w * h];
    for y in 0..h {
        let (ya, yb) = (y.saturating_sub(reach), (y + reach + 1).min(h));
        for x in 0..w {
            let (xa, xb) = (x.saturating_sub(reach), (x + reach + 1).min(w));
            let n = sat[yb * (w + 1) + xb] + sat[ya * (w + 1) + xa] - sat[ya * (w + 1) + xb] - sat[yb * (w + 1) + xa];
            out[y * w + x] = n > 0;
        }
    }
    out
}

/// Box filter along the motion line: the mean of bilinear taps from −m/2 to +m/2.
fn motion_blur(layer: &[[f32; 4]], w: usize, h: usize, m: [f32; 2], active: &[bool]) -> Vec<[f32; 4]> {
    let len = (m[0] * m[0] + m[1] * m[1]).sqrt();
    let taps = (len.ceil() as usize + 1).max(2);
    let sample = |x: f32, y: f32| -> [f32; 4] {
        let (fx, fy) = (x.floor(), y.floor());
        let (tx, ty) = (x - fx, y - fy);
        let mut acc = [0f32; 4];
        for (dx, dy, wgt) in [(0, 0, (1.0 - tx) * (1.0 - ty)), (1, 0, tx * (1.0 - ty)), (0, 1, (1.0 - tx) * ty), (1, 1, tx * ty)] {
            let (sx, sy) = (fx as isize + dx, fy as isize + dy);
            if sx >= 0 && sy >= 0 && (sx as usize) < w && (sy as usize) < h {
                let p = layer[sy as usize * w + sx as usize];
                for c in 0..4 {
                    acc[c] += p[c] * wgt;
                }
            }
        }
        acc
    };
    let mut out = vec![[0f32; 4]; w * h];
    for y in 0..h {
        for x in 0..w {
            if !active[y * w + x] {
                continue;
            }
            let mut acc = [0f32; 4];
            for t in 0..taps {
                let s = t as f32 / (taps - 1) as f32 - 0.5;
                let p = sample(x as f32 + s * m[0], y as f32 + s * m[1]);
                for c in 0..4 {
                    acc[c] += p[c];
                }
            }
            out[y * w + x] = acc.map(|v| v / taps as f32);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn jpeg_quality_is_read_back_from_the_quantization_table() {
        let img: Vec<u8> = (0..64 * 64 * 3).map(|i| (i * 7 % 251) as u8).collect();
        for q in [50u8, 75, 90, 95] {
            let bytes = crate::io::codec::encode_rgb(&img, 64, 64, crate::io::codec::RgbFormat::Jpeg, q).unwrap();
            let got = jpeg_quality(&bytes).unwrap();
            eprintln!("libjpeg-turbo quality {q}: read back {got}");
            assert!((got as i32 - q as i32).abs() <= 2, "quality {q} read back as {got}");
            let mut other = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut other, q).encode(&img, 64, 64, image::ExtendedColorType::Rgb8).unwrap();
            let got = jpeg_quality(&other).unwrap();
            assert!((got as i32 - q as i32).abs() <= 2, "image's encoder: quality {q} read back as {got}");
        }
        assert_eq!(jpeg_quality(b"\x89PNG\r\n"), None);
    }

    #[test]
    fn noise_estimate_finds_added_noise_on_a_smooth_frame() {
        let (w, h) = (320, 240);
        let mut rng = rand_chacha::ChaCha12Rng::seed_from_u64(1);
        for sigma in [0.0f32, 2.0, 5.0] {
            let n = Normal::new(0.0f32, sigma.max(1e-6)).unwrap();
            let rgb: Vec<u8> = (0..w * h)
                .flat_map(|i| {
                    let base = 60.0 + 100.0 * (i % w) as f32 / w as f32 + 40.0 * (i / w) as f32 / h as f32;
                    let v = (base + if sigma > 0.0 { n.sample(&mut rng) } else { 0.0 }).round().clamp(0.0, 255.0) as u8;
                    [v, v, v]
                })
                .collect();
            let est = noise_sigma(&rgb, w, h);
            // Rounding to 8 bits adds uniform noise of σ = 1/√12.
            let want = (sigma * sigma + 1.0 / 12.0).sqrt();
            assert!((est - want).abs() < 0.1 + 0.1 * sigma, "σ {sigma}: estimated {est}, expected {want}");
        }
    }

    #[test]
    fn effects_leave_untouched_background_bytes_alone() {
        let (w, h) = (40, 30);
        let bg: Vec<u8> = (0..w * h * 3).map(|i| (i * 13 % 256) as u8).collect();
        let mut color = vec![0u8; w * h * 4];
        let mut coverage = vec![0u8; w * h];
        for y in 12..18 {
            for x in 15..25 {
                let i = y * w + x;
                color[i * 4..i * 4 + 4].copy_from_slice(&[200, 100, 50, 255]);
                coverage[i] = 255;
            }
        }
        let fx = FrameEffects { gain: [1.2, 1.0, 0.9], motion_px: [4.0, 1.0], defocus_sigma: 1.0, noise_sigma: 2.0, noise_key: 3 };
        let out = composite(&color, &coverage, w, bg.clone(), &fx);
        // Far from the object (beyond the blur's reach) every byte is the frame's.
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) * 3;
                if !(8..22).contains(&y) || !(9..31).contains(&x) {
                    assert_eq!(&out[i..i + 3], &bg[i..i + 3], "({x}, {y})");
                }
            }
        }
        // With no effects the object pixels are exactly the plain composite.
        let mut plain = vec![0u8; w * h * 3];
        crate::color::composite_covered(&color, &coverage, w, &bg, &mut plain);
        let same = composite(&color, &coverage, w, bg.clone(), &FrameEffects::NONE);
        let diff = plain.iter().zip(&same).map(|(a, b)| (*a as i32 - *b as i32).abs()).max().unwrap();
        assert!(diff <= 1, "no-effect composite differs by {diff}");
    }
}
