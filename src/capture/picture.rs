//! `NAME.import.png`: a few of the imported frames with the found planes drawn over them (the
//! free boundary green, the holes where real objects stand red) and the up direction (a
//! yellow arrow from each plane's centre), to see at a glance that the floor is where it is.

use super::planes::FoundPlane;
use crate::conventions::{mat4_from_rows, Intrinsics};
use crate::draw::{draw_line, title_strip};
use crate::scene::SceneFile;
use anyhow::{Context, Result};
use glam::{DVec2, DVec3};
use image::RgbImage;
use std::path::Path;

/// Frames on the picture, and the width each is drawn at.
const FRAMES: usize = 4;
const TILE_W: u32 = 480;
const TITLE_H: u32 = 20;

pub(crate) fn write(path: &Path, scene_dir: &Path, scene: &SceneFile, planes: &[FoundPlane]) -> Result<()> {
    let n = scene.frames.len();
    let picks: Vec<usize> = (0..FRAMES.min(n)).map(|i| if FRAMES.min(n) == 1 { 0 } else { i * (n - 1) / (FRAMES.min(n) - 1) }).collect();
    let mut tiles = Vec::new();
    for &i in &picks {
        let f = &scene.frames[i];
        let img = image::open(scene_dir.join(&f.image)).with_context(|| format!("reading {}", f.image))?.to_rgb8();
        let (w, h) = img.dimensions();
        let th = (TILE_W as f64 * h as f64 / w as f64).round() as u32;
        let mut tile = image::imageops::resize(&img, TILE_W, th.max(1), image::imageops::FilterType::Triangle);
        let k = Intrinsics::from_matrix(&f.intrinsics).scaled((w, h), (TILE_W, th.max(1)));
        let camera_from_world = mat4_from_rows(&f.world_from_camera).inverse();
        for p in planes {
            draw_plane(&mut tile, &k, &camera_from_world, p);
        }
        tiles.push(tile);
    }
    let th = tiles.iter().map(|t| t.height()).max().unwrap_or(1);
    let titles: Vec<String> = picks.iter().map(|i| format!("frame {i}: planes (green), holes (red), up (yellow)")).collect();
    let titles: Vec<&str> = titles.iter().map(String::as_str).collect();
    let mut sheet = RgbImage::new(TILE_W * tiles.len() as u32, th + TITLE_H);
    image::imageops::replace(&mut sheet, &title_strip(&titles, TILE_W, TITLE_H), 0, 0);
    for (i, t) in tiles.iter().enumerate() {
        image::imageops::replace(&mut sheet, t, (i as u32 * TILE_W) as i64, TITLE_H as i64);
    }
    let mut png = Vec::new();
    sheet.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).context("encoding the picture")?;
    crate::io::fs::write_atomic(path, &png)
}

/// A polygon on the plane (world x, z at `height`) drawn where it is in front of the camera.
fn draw_polygon(img: &mut RgbImage, k: &Intrinsics, camera_from_world: &glam::DMat4, height: f64, poly: &[DVec2], colour: [u8; 3]) {
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        // Edges in short pieces: a long one may reach behind the camera.
        for s in 0..16 {
            let (t0, t1) = (s as f64 / 16.0, (s + 1) as f64 / 16.0);
            let p = |t: f64| camera_from_world.transform_point3(DVec3::new(a.x + (b.x - a.x) * t, height, a.y + (b.y - a.y) * t));
            if let (Some(u), Some(v)) = (k.project(p(t0)), k.project(p(t1))) {
                draw_line(img, u.to_array(), v.to_array(), colour, 2);
            }
        }
    }
}

fn draw_plane(img: &mut RgbImage, k: &Intrinsics, camera_from_world: &glam::DMat4, p: &FoundPlane) {
    draw_polygon(img, k, camera_from_world, p.height, &p.boundary, [40, 230, 80]);
    for h in &p.holes {
        draw_polygon(img, k, camera_from_world, p.height, h, [240, 50, 50]);
    }
    let centre = p.boundary.iter().sum::<DVec2>() / p.boundary.len() as f64;
    let base = DVec3::new(centre.x, p.height, centre.y);
    let (a, b) = (camera_from_world.transform_point3(base), camera_from_world.transform_point3(base + DVec3::Y * 0.3));
    if let (Some(u), Some(v)) = (k.project(a), k.project(b)) {
        draw_line(img, u.to_array(), v.to_array(), [255, 220, 0], 3);
    }
}
