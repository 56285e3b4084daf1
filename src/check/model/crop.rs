//! The crop MediaPipe's two-stage Objectron feeds its model: a square on the long side of
//! the object's 2D box, enlarged 1.5×, resampled bilinearly to 224×224 with the border
//! replicated, RGB in [0, 1].

use super::CROP_SIZE;
use glam::DVec2;
use image::RgbImage;

/// MediaPipe's enlargement of the 2D box.
pub(crate) const CROP_ENLARGE: f64 = 1.5;

/// Where a crop lies in its image: crop pixel `p` is image point `origin + p·side/224`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CropWindow {
    pub origin: DVec2,
    pub side: f64,
}

impl CropWindow {
    /// The square around a box `[u0, v0, u1, v1]` (pixel edges).
    pub(crate) fn around(bbox: [f64; 4]) -> Self {
        let centre = DVec2::new(0.5 * (bbox[0] + bbox[2]), 0.5 * (bbox[1] + bbox[3]));
        let side = (bbox[2] - bbox[0]).max(bbox[3] - bbox[1]).max(1.0) * CROP_ENLARGE;
        Self { origin: centre - DVec2::splat(0.5 * side), side }
    }

    pub(crate) fn to_image(self, crop_point: DVec2) -> DVec2 {
        self.origin + crop_point * (self.side / CROP_SIZE as f64)
    }

    pub(crate) fn to_crop(self, image_point: DVec2) -> DVec2 {
        (image_point - self.origin) * (CROP_SIZE as f64 / self.side)
    }
}

/// Bilinear sample at image point (x, y) (pixel centres at i + 0.5), border replicated.
fn sample(img: &RgbImage, x: f64, y: f64) -> [f32; 3] {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (fx, fy) = (x - 0.5, y - 0.5);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (ax, ay) = ((fx - x0) as f32, (fy - y0) as f32);
    let px = |xi: i64, yi: i64| img.get_pixel(xi.clamp(0, w - 1) as u32, yi.clamp(0, h - 1) as u32).0;
    let (x0, y0) = (x0 as i64, y0 as i64);
    let (p00, p10, p01, p11) = (px(x0, y0), px(x0 + 1, y0), px(x0, y0 + 1), px(x0 + 1, y0 + 1));
    let mut out = [0f32; 3];
    for c in 0..3 {
        let top = p00[c] as f32 * (1.0 - ax) + p10[c] as f32 * ax;
        let bottom = p01[c] as f32 * (1.0 - ax) + p11[c] as f32 * ax;
        out[c] = (top * (1.0 - ay) + bottom * ay) / 255.0;
    }
    out
}

/// The 224×224×3 model input for `window` of `img`.
pub(crate) fn crop(img: &RgbImage, window: &CropWindow) -> Vec<f32> {
    let mut out = Vec::with_capacity(CROP_SIZE * CROP_SIZE * 3);
    for j in 0..CROP_SIZE {
        for i in 0..CROP_SIZE {
            let p = window.to_image(DVec2::new(i as f64 + 0.5, j as f64 + 0.5));
            out.extend_from_slice(&sample(img, p.x, p.y));
        }
    }
    out
}

/// The same resampling to any size (one-stage models take the whole frame).
pub(crate) fn resize(img: &RgbImage, width: usize, height: usize) -> Vec<f32> {
    let (sx, sy) = (img.width() as f64 / width as f64, img.height() as f64 / height as f64);
    let mut out = Vec::with_capacity(width * height * 3);
    for j in 0..height {
        for i in 0..width {
            out.extend_from_slice(&sample(img, (i as f64 + 0.5) * sx, (j as f64 + 0.5) * sy));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_is_the_enlarged_square_on_the_long_side() {
        let w = CropWindow::around([100.0, 50.0, 200.0, 90.0]);
        assert_eq!(w.side, 150.0);
        assert_eq!(w.origin, DVec2::new(75.0, -5.0));
        let p = DVec2::new(37.0, 201.5);
        assert!((w.to_image(w.to_crop(p)) - p).length() < 1e-12);
    }

    #[test]
    fn crop_of_a_pixel_aligned_window_copies_pixels_and_replicates_the_border() {
        let mut img = RgbImage::new(448, 448);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(x % 256) as u8, (y % 256) as u8, 7]);
        }
        // A 224-pixel window: one image pixel per crop pixel, centres aligned.
        let w = CropWindow { origin: DVec2::new(10.0, 20.0), side: 224.0 };
        let c = crop(&img, &w);
        let at = |i: usize, j: usize| &c[(j * CROP_SIZE + i) * 3..][..3];
        assert_eq!(at(0, 0), [10.0 / 255.0, 20.0 / 255.0, 7.0 / 255.0]);
        assert_eq!(at(5, 9), [15.0 / 255.0, 29.0 / 255.0, 7.0 / 255.0]);
        // Outside the image: the border pixel (zero padding would give black).
        let w = CropWindow { origin: DVec2::new(-100.0, 0.0), side: 224.0 };
        let c = crop(&img, &w);
        let at = |i: usize, j: usize| &c[(j * CROP_SIZE + i) * 3..][..3];
        assert_eq!(at(0, 9), [0.0, 9.0 / 255.0, 7.0 / 255.0], "left of the image: column 0's pixel");
        let w = CropWindow { origin: DVec2::new(300.0, -50.0), side: 224.0 };
        let c = crop(&img, &w);
        let at = |i: usize, j: usize| &c[(j * CROP_SIZE + i) * 3..][..3];
        assert_eq!(at(3, 0), [47.0 / 255.0, 0.0, 7.0 / 255.0], "above the image: row 0's pixel");
        assert_eq!(at(200, 60), [(447 % 256) as f32 / 255.0, 10.0 / 255.0, 7.0 / 255.0], "right of the image: column 447's");
    }
}
