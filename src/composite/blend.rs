//! Rendering a layout's pastes onto its background with one blending mode. Labels never
//! depend on the mode: they come from the binary coverage (alpha ≥ 0.5).
//!
//! Gaussian and box modes blur the premultiplied layer (colour × binary mask, mask) for
//! the alpha and the colour of the soft halo, while the object's own pixels keep their
//! sharp colour (as Cut-Paste-Learn blurs the mask, not the object); motion blur smears
//! the whole layer; Poisson solves ∆f = ∆g over the mask with
//! the background as boundary (Pérez et al. 2003), by SOR sweeps.

use super::config::{Blend, CompositeConfig};
use super::paste::{Coverage, Paste};
use crate::filter::{convolve_separable, gaussian_kernel};
use glam::DVec2;

/// An 8-bit RGB image (sRGB-encoded, as the photos are); blending math is float.
pub(crate) struct Canvas {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<[u8; 3]>,
}

impl Canvas {
    pub(crate) fn as_bytes(&self) -> &[u8] {
        bytemuck::cast_slice(&self.rgb)
    }
    fn mean_std(&self) -> ([f32; 3], [f32; 3]) {
        mean_std(self.rgb.iter().map(|p| p.map(|v| v as f32)))
    }
    fn get(&self, i: usize) -> [f32; 3] {
        self.rgb[i].map(|v| v as f32)
    }
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 255.0) + 0.5) as u8
}

fn mean_std(values: impl Iterator<Item = [f32; 3]> + Clone) -> ([f32; 3], [f32; 3]) {
    let (mut sum, mut sq, mut n) = ([0f64; 3], [0f64; 3], 0f64);
    for v in values {
        for c in 0..3 {
            sum[c] += v[c] as f64;
            sq[c] += (v[c] as f64).powi(2);
        }
        n += 1.0;
    }
    let n = n.max(1.0);
    let mean = sum.map(|s| s / n);
    let std: [f64; 3] = std::array::from_fn(|c| (sq[c] / n - mean[c] * mean[c]).max(0.0).sqrt());
    (mean.map(|v| v as f32), std.map(|v| v as f32))
}

/// A paste's layer over a rectangle: the object's sharp colour where the coverage is,
/// and the premultiplied layer (colour · alpha, alpha) that blurs are applied to.
struct Layer {
    x0: i64,
    y0: i64,
    w: usize,
    h: usize,
    inside: Vec<bool>,
    sharp: Vec<[f32; 3]>,
    premult: Vec<[f32; 4]>,
}

type Transfer = (([f32; 3], [f32; 3]), ([f32; 3], [f32; 3]), f32);

/// The layer over the coverage rectangle grown by `pad`; colours unpremultiplied and
/// optionally moved toward the background's statistics.
fn layer(cov: &Coverage, pad: usize, transfer: Option<Transfer>) -> Layer {
    let (x0, y0) = (cov.rect[0] as i64 - pad as i64, cov.rect[1] as i64 - pad as i64);
    let (cw, ch) = (cov.rect[2] - cov.rect[0], cov.rect[3] - cov.rect[1]);
    let (w, h) = (cw + 2 * pad, ch + 2 * pad);
    let mut inside = vec![false; w * h];
    let mut sharp = vec![[0f32; 3]; w * h];
    let mut premult = vec![[0f32; 4]; w * h];
    for y in 0..ch {
        for x in 0..cw {
            if !cov.inside[y * cw + x] {
                continue;
            }
            let mut c = cov.colour[y * cw + x];
            if let Some(((om, os), (bm, bs), t)) = transfer {
                for k in 0..3 {
                    let gain = 1.0 + t * (bs[k] / os[k].max(1.0) - 1.0);
                    c[k] = (c[k] - om[k]) * gain + om[k] + t * (bm[k] - om[k]);
                }
            }
            let i = (y + pad) * w + x + pad;
            inside[i] = true;
            sharp[i] = c;
            premult[i] = [c[0], c[1], c[2], 1.0];
        }
    }
    Layer { x0, y0, w, h, inside, sharp, premult }
}

/// Smears the premultiplied layer along `angle` over `length` pixels (a line kernel).
fn motion_blur(l: &mut Layer, angle: f64, length: f64) {
    let steps = length.round().max(1.0) as i64;
    let dir = DVec2::new(angle.cos(), angle.sin());
    let offsets: Vec<(i64, i64)> = (0..steps)
        .map(|s| {
            let d = dir * (s as f64 - (steps - 1) as f64 / 2.0);
            (d.x.round() as i64, d.y.round() as i64)
        })
        .collect();
    let wk = 1.0 / steps as f32;
    let mut out = vec![[0f32; 4]; l.premult.len()];
    for y in 0..l.h as i64 {
        for x in 0..l.w as i64 {
            let mut acc = [0f32; 4];
            for &(dx, dy) in &offsets {
                let (sx, sy) = (x + dx, y + dy);
                if sx < 0 || sy < 0 || sx >= l.w as i64 || sy >= l.h as i64 {
                    continue;
                }
                let s = l.premult[sy as usize * l.w + sx as usize];
                for c in 0..4 {
                    acc[c] += wk * s[c];
                }
            }
            out[y as usize * l.w + x as usize] = acc;
        }
    }
    l.premult = out;
    // The whole object moved: nothing stays sharp.
    l.inside.iter_mut().for_each(|v| *v = false);
}

/// Composites the layer: alpha from the (blurred) premultiplied layer; colour sharp
/// where the object is, the blurred layer's own colour in the soft halo around it.
fn over(canvas: &mut Canvas, l: &Layer) {
    for y in 0..l.h {
        let cy = l.y0 + y as i64;
        if cy < 0 || cy >= canvas.height as i64 {
            continue;
        }
        for x in 0..l.w {
            let cx = l.x0 + x as i64;
            if cx < 0 || cx >= canvas.width as i64 {
                continue;
            }
            let i = y * l.w + x;
            let p = l.premult[i];
            let a = p[3].min(1.0);
            if a <= 1e-6 {
                continue;
            }
            let colour = if l.inside[i] { l.sharp[i] } else { [p[0] / p[3], p[1] / p[3], p[2] / p[3]] };
            let dst = &mut canvas.rgb[cy as usize * canvas.width + cx as usize];
            for ch in 0..3 {
                dst[ch] = to_u8(colour[ch] * a + dst[ch] as f32 * (1.0 - a));
            }
        }
    }
}

/// Seamless cloning of the layer's masked pixels into the canvas.
fn poisson(canvas: &mut Canvas, l: &Layer, iterations: usize) {
    let (w, h) = (l.w, l.h);
    let at = |x: usize, y: usize| (l.x0 + x as i64, l.y0 + y as i64);
    let inside = |x: usize, y: usize| l.inside[y * w + x];
    // Unknowns start at the object's colour; the guidance field is its Laplacian.
    let mut f: Vec<[f32; 3]> = l.sharp.clone();
    let omega = 1.8f32;
    for _ in 0..iterations {
        for y in 0..h {
            for x in 0..w {
                if !inside(x, y) {
                    continue;
                }
                let (mut sum, mut n) = ([0f32; 3], 0f32);
                for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    let g = l.sharp[y * w + x];
                    let (value, gq) = if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h && inside(nx as usize, ny as usize) {
                        (f[ny as usize * w + nx as usize], l.sharp[ny as usize * w + nx as usize])
                    } else {
                        // Outside the mask: the boundary value is the background; the guidance uses
                        // the object's own colour continued (zero gradient across the edge).
                        let cx = (l.x0 + nx).clamp(0, canvas.width as i64 - 1) as usize;
                        let cy = (l.y0 + ny).clamp(0, canvas.height as i64 - 1) as usize;
                        (canvas.get(cy * canvas.width + cx), g)
                    };
                    for ch in 0..3 {
                        sum[ch] += value[ch] + (g[ch] - gq[ch]);
                    }
                    n += 1.0;
                }
                let cur = &mut f[y * w + x];
                for ch in 0..3 {
                    cur[ch] += omega * (sum[ch] / n - cur[ch]);
                }
            }
        }
    }
    for y in 0..h {
        for x in 0..w {
            if !inside(x, y) {
                continue;
            }
            let (cx, cy) = at(x, y);
            if cx >= 0 && cy >= 0 && (cx as usize) < canvas.width && (cy as usize) < canvas.height {
                canvas.rgb[cy as usize * canvas.width + cx as usize] = f[y * w + x].map(to_u8);
            }
        }
    }
}

/// Draws every paste, in order, onto the background with `mode`.
pub(crate) fn render(background: &Canvas, pastes: &[(&Paste, &Coverage)], mode: Blend, cfg: &CompositeConfig) -> Canvas {
    let mut canvas = Canvas { width: background.width, height: background.height, rgb: background.rgb.clone() };
    let stats = (cfg.color_transfer > 0.0).then(|| background.mean_std());
    for (paste, cov) in pastes {
        let pad = match mode {
            Blend::Gaussian => (3.0 * cfg.gaussian_sigma).ceil() as usize,
            Blend::Box => cfg.box_radius,
            Blend::Motion => (paste.motion.1 / 2.0).ceil() as usize + 1,
            _ => 0,
        };
        let transfer = stats.map(|bg| {
            let object = mean_std(cov.colour.iter().zip(&cov.inside).filter(|(_, i)| **i).map(|(c, _)| *c));
            (object, bg, cfg.color_transfer as f32)
        });
        let mut l = layer(cov, pad, transfer);
        match mode {
            Blend::None | Blend::All => over(&mut canvas, &l),
            Blend::Gaussian => {
                convolve_separable(&mut l.premult, l.w, l.h, &gaussian_kernel(cfg.gaussian_sigma), None);
                over(&mut canvas, &l);
            }
            Blend::Box => {
                let n = 2 * cfg.box_radius + 1;
                convolve_separable(&mut l.premult, l.w, l.h, &vec![1.0 / n as f32; n], None);
                over(&mut canvas, &l);
            }
            Blend::Motion => {
                motion_blur(&mut l, paste.motion.0, paste.motion.1);
                over(&mut canvas, &l);
            }
            Blend::Poisson => poisson(&mut canvas, &l, cfg.poisson_iterations),
        }
    }
    canvas
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poisson_of_a_flat_object_over_a_ramp_is_the_ramp() {
        // Boundary values that are linear in x and y, a different slope per channel, and a
        // flat object: the harmonic interpolant is the ramp itself, so every pixel the object
        // covers becomes the ramp (the canvas under it starts black: a blend that writes
        // nothing leaves it black).
        let ramp = |x: usize, y: usize| [(40 + 10 * x) as u8, (200 - 8 * y) as u8, (30 + 5 * x + 6 * y) as u8];
        let mut canvas = Canvas { width: 16, height: 16, rgb: (0..256).map(|i| ramp(i % 16, i / 16)).collect() };
        let (x0, y0, side) = (4usize, 5usize, 8usize);
        let mut inside = vec![false; side * side];
        for y in 1..side - 1 {
            for x in 1..side - 1 {
                inside[y * side + x] = true;
                canvas.rgb[(y0 + y) * 16 + x0 + x] = [0, 0, 0];
            }
        }
        let l = Layer {
            x0: x0 as i64,
            y0: y0 as i64,
            w: side,
            h: side,
            inside: inside.clone(),
            sharp: vec![[250.0, 10.0, 128.0]; side * side],
            premult: vec![[0.0; 4]; side * side],
        };
        poisson(&mut canvas, &l, 400);
        for y in 1..side - 1 {
            for x in 1..side - 1 {
                let (got, want) = (canvas.rgb[(y0 + y) * 16 + x0 + x], ramp(x0 + x, y0 + y));
                assert!((0..3).all(|c| got[c].abs_diff(want[c]) <= 1), "({x}, {y}): {got:?}, the ramp is {want:?}");
            }
        }
    }

    #[test]
    fn poisson_of_a_flat_object_takes_the_background() {
        // A constant-colour object has zero gradient: the seamless clone is the boundary value.
        let mut canvas = Canvas { width: 12, height: 12, rgb: vec![[100, 50, 25]; 144] };
        let mut alpha = vec![0.0; 36];
        for y in 1..5 {
            for x in 1..5 {
                alpha[y * 6 + x] = 1.0;
            }
        }
        let inside: Vec<bool> = alpha.iter().map(|a| *a > 0.5).collect();
        let l = Layer { x0: 3, y0: 3, w: 6, h: 6, inside, sharp: vec![[255.0, 255.0, 255.0]; 36], premult: vec![[0.0; 4]; 36] };
        poisson(&mut canvas, &l, 200);
        for p in &canvas.rgb {
            assert!(p[0].abs_diff(100) <= 1 && p[1].abs_diff(50) <= 1 && p[2].abs_diff(25) <= 1, "{p:?}");
        }
    }
}
