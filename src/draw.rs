//! Drawing on RGB images for the pictures users look at (preview sheets, check thumbnails,
//! `inspect` views): lines, digits, text in an 8×8 bitmap font, the instance palette, a depth
//! colour map and its legend.

use image::{Rgb, RgbImage};

/// 3×5 glyphs for the digits 0–9, rows top to bottom, 3 bits per row.
const DIGITS: [[u8; 5]; 10] = [
    [7, 5, 5, 5, 7],
    [2, 6, 2, 2, 7],
    [7, 1, 7, 4, 7],
    [7, 1, 7, 1, 7],
    [5, 5, 7, 1, 1],
    [7, 4, 7, 1, 7],
    [7, 4, 7, 5, 7],
    [7, 1, 1, 1, 1],
    [7, 5, 7, 5, 7],
    [7, 5, 7, 1, 7],
];

/// One pixel, ignored outside the image.
pub(crate) fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// A line from a to b (pixel coordinates, continuous), `thickness` pixels wide.
pub(crate) fn draw_line(img: &mut RgbImage, a: [f64; 2], b: [f64; 2], c: [u8; 3], thickness: i64) {
    let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    if !len.is_finite() || len > 1e5 {
        return;
    }
    let steps = (len.ceil() as usize).max(1) * 2;
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let x = a[0] + (b[0] - a[0]) * t;
        let y = a[1] + (b[1] - a[1]) * t;
        for dy in 0..thickness {
            for dx in 0..thickness {
                put(img, x.floor() as i64 + dx - thickness / 2, y.floor() as i64 + dy - thickness / 2, c);
            }
        }
    }
}

/// A decimal number in 3×5 glyphs, `scale` pixels per glyph cell, top-left at (x, y).
pub(crate) fn draw_number(img: &mut RgbImage, n: usize, x: i64, y: i64, c: [u8; 3], scale: i64) {
    let digits: Vec<usize> = n.to_string().bytes().map(|b| (b - b'0') as usize).collect();
    for (k, d) in digits.iter().enumerate() {
        for (row, bits) in DIGITS[*d].iter().enumerate() {
            for col in 0..3 {
                if bits >> (2 - col) & 1 == 1 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            put(img, x + (k as i64 * 4 + col) * scale + sx, y + row as i64 * scale + sy, c);
                        }
                    }
                }
            }
        }
    }
}

/// `text` (ASCII; others are drawn as `?`) in the 8×8 font, `scale` pixels a font pixel,
/// top-left at (x, y).
pub(crate) fn draw_text(img: &mut RgbImage, text: &str, x: i64, y: i64, c: [u8; 3], scale: i64) {
    for (k, ch) in text.chars().enumerate() {
        let glyph = font8x8::legacy::BASIC_LEGACY[if ch.is_ascii() { ch as usize } else { b'?' as usize }];
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 1 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            put(img, x + (k as i64 * 8 + col) * scale + sx, y + row as i64 * scale + sy, c);
                        }
                    }
                }
            }
        }
    }
}

/// How wide `text` is drawn by [`draw_text`] at `scale`.
pub(crate) fn text_width(text: &str, scale: i64) -> i64 {
    text.chars().count() as i64 * 8 * scale
}

/// A legend of the [`turbo`] depth colours from `near` to `far` metres: a colour bar with the
/// two ends written beside it, its top-left at (x, y), on a dark backing.
pub(crate) fn depth_legend(img: &mut RgbImage, near: f32, far: f32, x: i64, y: i64) {
    let (lo, hi) = (format!("{near:.2} m"), format!("{far:.2} m"));
    let (bar_w, bar_h) = (160, 10);
    let width = text_width(&lo, 1) + bar_w + text_width(&hi, 1) + 24;
    for dy in 0..bar_h + 8 {
        for dx in 0..width {
            put(img, x + dx, y + dy, [16, 16, 16]);
        }
    }
    draw_text(img, &lo, x + 4, y + 5, [230, 230, 230], 1);
    let bar_x = x + 8 + text_width(&lo, 1) + 4;
    for dx in 0..bar_w {
        let c = turbo(dx as f32 / (bar_w - 1) as f32);
        for dy in 0..bar_h {
            put(img, bar_x + dx, y + 4 + dy, c);
        }
    }
    draw_text(img, &hi, bar_x + bar_w + 4, y + 5, [230, 230, 230], 1);
}

/// A strip `height` pixels tall holding `titles`, one centred over each `column`-wide column.
pub(crate) fn title_strip(titles: &[&str], column: u32, height: u32) -> RgbImage {
    let mut strip = RgbImage::from_pixel(column * titles.len() as u32, height, Rgb([32, 32, 36]));
    let scale = if height >= 32 { 2 } else { 1 };
    for (i, t) in titles.iter().enumerate() {
        let x = i as i64 * column as i64 + (column as i64 - text_width(t, scale)).max(0) / 2;
        draw_text(&mut strip, t, x, (height as i64 - 8 * scale) / 2, [235, 235, 235], scale);
    }
    strip
}

/// The colour of instance `id` (1-based) in previews.
pub(crate) fn id_color(id: u16) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 8] =
        [[230, 25, 75], [60, 180, 75], [255, 225, 25], [0, 130, 200], [245, 130, 48], [145, 30, 180], [70, 240, 240], [240, 50, 230]];
    PALETTE[(id as usize - 1) % PALETTE.len()]
}

pub(crate) fn turbo(t: f32) -> [u8; 3] {
    // A compact approximation of the Turbo colour map.
    let t = t.clamp(0.0, 1.0);
    let r = 0.1357 + t * (4.5974 - t * (42.3277 - t * (130.5887 - t * (150.5666 - t * 58.1375))));
    let g = 0.0914 + t * (2.1856 + t * (4.8052 - t * (14.0195 - t * (4.2109 + t * 2.7747))));
    let b = 0.1067 + t * (12.5925 - t * (60.1097 - t * (109.0745 - t * (88.5066 - t * 26.8183))));
    [r, g, b].map(|v| (v.clamp(0.0, 1.0) * 255.0) as u8)
}
