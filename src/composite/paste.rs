//! One composite's layout: background crop, pasted cut-outs with their transforms, and the
//! instance masks those imply (alpha ≥ 0.5 at each pixel centre, later pastes on top).

use super::config::CompositeConfig;
use glam::{DMat2, DVec2};
use image::RgbaImage;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// `image = linear · cutout + offset`, in continuous pixel coordinates (pixel centres at
/// i + 0.5) of the cut-out and of the output image.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Affine {
    /// Row-major 2×2.
    pub linear: [[f64; 2]; 2],
    pub offset: [f64; 2],
}

impl Affine {
    fn mat(&self) -> DMat2 {
        DMat2::from_cols_array_2d(&self.linear).transpose()
    }
    pub(crate) fn apply(&self, p: DVec2) -> DVec2 {
        self.mat() * p + DVec2::from_array(self.offset)
    }
    /// The cut-out point that lands on image point `q`.
    #[cfg(test)]
    pub(crate) fn invert(&self, q: DVec2) -> DVec2 {
        self.mat().inverse() * (q - DVec2::from_array(self.offset))
    }
}

/// A pasted cut-out: which, how, and (for labelled objects) what it became.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Paste {
    /// Position in the paste order (0 first, at the bottom): later pastes cover earlier ones.
    pub order: usize,
    /// Index into the cut-out (or distractor) list.
    pub source: usize,
    pub distractor: bool,
    pub scale: f64,
    pub rotation_deg: f64,
    pub flipped: bool,
    pub image_from_cutout: Affine,
    /// Motion-blur direction (radians) and length (pixels), used by the motion mode.
    pub motion: (f64, f64),
}

/// Pixel rectangle [x0, y0, x1, y1) clipped to the image.
pub(crate) type Rect = [usize; 4];

/// Where a paste covers the image (alpha ≥ 0.5) when drawn alone.
#[derive(Clone, Debug)]
pub(crate) struct Coverage {
    pub rect: Rect,
    /// Row-major over `rect`.
    pub inside: Vec<bool>,
    /// The cut-out's colour (unpremultiplied, 0–255) at covered pixels, 0 elsewhere.
    pub colour: Vec<[f32; 3]>,
    pub pixels: usize,
    /// Some of the transformed cut-out rectangle lies outside the image.
    pub truncated: bool,
}

/// Background choice and crop: output pixel (x, y) samples background point
/// `origin + (x + 0.5, y + 0.5) · step`.
#[derive(Clone, Copy, Debug, Serialize)]
pub(crate) struct BackgroundCrop {
    pub source: usize,
    pub origin: [f64; 2],
    pub step: f64,
}

/// The four bilinear taps at cut-out point `p` (pixel centres at i + 0.5): byte offsets
/// of the RGBA pixels (`None` outside the cut-out) and their weights.
#[inline]
fn taps(img: &RgbaImage, p: DVec2) -> Option<([Option<usize>; 4], [f32; 4])> {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (fx, fy) = (p.x - 0.5, p.y - 0.5);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (ax, ay) = ((fx - x0) as f32, (fy - y0) as f32);
    let (x0, y0) = (x0 as i64, y0 as i64);
    if x0 < -1 || y0 < -1 || x0 >= w || y0 >= h {
        return None;
    }
    let at = |x: i64, y: i64| (x >= 0 && y >= 0 && x < w && y < h).then(|| ((y * w + x) * 4) as usize);
    Some((
        [at(x0, y0), at(x0 + 1, y0), at(x0, y0 + 1), at(x0 + 1, y0 + 1)],
        [(1.0 - ax) * (1.0 - ay), ax * (1.0 - ay), (1.0 - ax) * ay, ax * ay],
    ))
}

/// Bilinear sample at cut-out point `p`: alpha in [0, 1] and, where it is at least
/// `min_alpha`, the premultiplied colour (0–255); transparent outside the cut-out.
pub(crate) fn sample(img: &RgbaImage, p: DVec2, min_alpha: f32) -> ([f32; 3], f32) {
    let Some((idx, wts)) = taps(img, p) else { return ([0.0; 3], 0.0) };
    let raw = img.as_raw();
    let alpha: [f32; 4] = std::array::from_fn(|k| idx[k].map_or(0.0, |i| raw[i + 3] as f32 / 255.0));
    let a: f32 = (0..4).map(|k| alpha[k] * wts[k]).sum();
    if a < min_alpha {
        return ([0.0; 3], a);
    }
    let mut c = [0f32; 3];
    for k in 0..4 {
        if let Some(i) = idx[k] {
            let wa = wts[k] * alpha[k];
            for (ch, v) in c.iter_mut().enumerate() {
                *v += raw[i + ch] as f32 * wa;
            }
        }
    }
    (c, a)
}

/// Image-space bounds of the transformed cut-out rectangle (unclipped).
pub(crate) fn transformed_bounds(t: &Affine, w: u32, h: u32) -> [f64; 4] {
    let corners = [DVec2::ZERO, DVec2::new(w as f64, 0.0), DVec2::new(0.0, h as f64), DVec2::new(w as f64, h as f64)].map(|c| t.apply(c));
    let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for c in corners {
        (x0, y0, x1, y1) = (x0.min(c.x), y0.min(c.y), x1.max(c.x), y1.max(c.y));
    }
    [x0, y0, x1, y1]
}

/// Pixels whose centre the cut-out covers with alpha ≥ 0.5.
pub(crate) fn coverage(cutout: &RgbaImage, t: &Affine, width: u32, height: u32) -> Coverage {
    let [bx0, by0, bx1, by1] = transformed_bounds(t, cutout.width(), cutout.height());
    let truncated = bx0 < 0.0 || by0 < 0.0 || bx1 > width as f64 || by1 > height as f64;
    let clip = |v: f64, max: u32| v.clamp(0.0, max as f64) as usize;
    let rect = [clip(bx0.floor(), width), clip(by0.floor(), height), clip(bx1.ceil(), width), clip(by1.ceil(), height)];
    let (rw, rh) = (rect[2] - rect[0], rect[3] - rect[1]);
    let mut inside = vec![false; rw * rh];
    let mut colour = vec![[0f32; 3]; rw * rh];
    let mut pixels = 0;
    // The inverse map once; a row of pixel centres is a straight line in the cut-out.
    let inv = t.mat().inverse();
    let offset = DVec2::from_array(t.offset);
    for y in 0..rh {
        let row_start = inv * (DVec2::new(rect[0] as f64 + 0.5, (rect[1] + y) as f64 + 0.5) - offset);
        for x in 0..rw {
            let (c, a) = sample(cutout, row_start + inv.x_axis * x as f64, 0.5);
            if a >= 0.5 {
                inside[y * rw + x] = true;
                colour[y * rw + x] = c.map(|v| v / a);
                pixels += 1;
            }
        }
    }
    Coverage { rect, inside, colour, pixels, truncated }
}

/// Samples a paste of a `w`×`h` cut-out: scale jitter, rotation, flip and a position whose
/// box lies outside the image by at most `max_truncation` of its area.
pub(crate) fn sample_paste(rng: &mut impl Rng, cfg: &CompositeConfig, source: usize, distractor: bool, w: u32, h: u32) -> Paste {
    let (iw, ih) = (cfg.width as f64, cfg.height as f64);
    let jitter = rng.random_range(cfg.scale[0]..=cfg.scale[1]);
    let scale = jitter * cfg.nominal_size * iw.min(ih) / (w.max(h) as f64);
    let rotation_deg = if cfg.max_rotation_deg > 0.0 { rng.random_range(-cfg.max_rotation_deg..=cfg.max_rotation_deg) } else { 0.0 };
    let flipped = rng.random_bool(cfg.flip_probability);
    let r = DMat2::from_angle(rotation_deg.to_radians());
    let f = DMat2::from_cols(DVec2::new(if flipped { -1.0 } else { 1.0 }, 0.0), DVec2::Y);
    let linear = r * f * scale;
    let centre = DVec2::new(w as f64, h as f64) * 0.5;
    let at = |t: DVec2| Affine { linear: linear.transpose().to_cols_array_2d(), offset: (t - linear * centre).to_array() };
    let outside_share = |a: &Affine| {
        let [x0, y0, x1, y1] = transformed_bounds(a, w, h);
        let area = (x1 - x0) * (y1 - y0);
        let ix = (x1.min(iw) - x0.max(0.0)).max(0.0);
        let iy = (y1.min(ih) - y0.max(0.0)).max(0.0);
        1.0 - ix * iy / area
    };
    let mut chosen = at(DVec2::new(iw, ih) * 0.5);
    for _ in 0..32 {
        let t = DVec2::new(rng.random_range(0.0..iw), rng.random_range(0.0..ih));
        let a = at(t);
        if outside_share(&a) <= cfg.max_truncation {
            chosen = a;
            break;
        }
    }
    let motion = (rng.random_range(0.0..std::f64::consts::PI), rng.random_range(cfg.motion_length[0]..=cfg.motion_length[1]));
    Paste { order: 0, source, distractor, scale, rotation_deg, flipped, image_from_cutout: chosen, motion }
}

/// The instance mask of pastes drawn in order (later on top): the index of the top
/// labelled paste + 1 per pixel, 0 for background and distractors.
pub(crate) fn instance_mask(coverages: &[&Coverage], labelled: &[Option<u16>], width: u32, height: u32) -> Vec<u16> {
    let mut mask = vec![0u16; (width * height) as usize];
    for (c, id) in coverages.iter().zip(labelled) {
        let rw = c.rect[2] - c.rect[0];
        for (i, &inside) in c.inside.iter().enumerate() {
            if inside {
                let (x, y) = (c.rect[0] + i % rw, c.rect[1] + i / rw);
                mask[y * width as usize + x] = id.unwrap_or(0);
            }
        }
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn affine_round_trips_and_coverage_of_an_unrotated_paste() {
        let img = RgbaImage::from_pixel(10, 6, image::Rgba([0, 0, 0, 255]));
        // Scale 2, no rotation, cut-out corner at (4, 3).
        let t = Affine { linear: [[2.0, 0.0], [0.0, 2.0]], offset: [4.0, 3.0] };
        let p = DVec2::new(3.3, 1.7);
        assert!((t.invert(t.apply(p)) - p).length() < 1e-12);
        let c = coverage(&img, &t, 64, 64);
        // The 20×12 image-space rectangle from (4,3); pixel centres inside where bilinear alpha ≥ 0.5.
        assert_eq!(c.rect, [4, 3, 24, 15]);
        assert!(!c.truncated);
        assert_eq!(c.pixels, 20 * 12);
    }

    #[test]
    fn later_pastes_cover_earlier_ones() {
        let cov = |rect: Rect, n: usize| Coverage { rect, inside: vec![true; n], colour: vec![[0.0; 3]; n], pixels: n, truncated: false };
        let (a, b, d) = (cov([0, 0, 2, 1], 2), cov([1, 0, 3, 1], 2), cov([2, 0, 3, 1], 1));
        let m = instance_mask(&[&a, &b, &d], &[Some(1), Some(2), None], 4, 1);
        assert_eq!(m, vec![1, 2, 0, 0]);
    }
}
