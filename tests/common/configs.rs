//! The configs and inputs the tests share: a config over the bundled scene and shoe, the
//! crowded placement, the Synthetic-2D inputs the project makes itself.

use super::cli::{root, write};
use std::path::{Path, PathBuf};

/// A config over the bundled scene and shoe, `extra` TOML first (top-level keys, tables).
pub fn config_text(extra: &str) -> String {
    let r = root();
    let mut text = format!(
        r#"
        {extra}

        [[scenes]]
        path = "{}"
        "#,
        r.join("scenes/procedural-floor").display()
    );
    if !extra.contains("[[meshes]]") {
        text += &format!(
            r#"

            [[meshes]]
            path = "{}"
            "#,
            r.join("meshes/procedural-shoe/shoe.obj").display()
        );
    }
    text
}

/// Placement that crowds shoes on the floor (no margin, aimed near the image centre): the
/// bundled camera sees the floor from above, so apart they rarely hide each other. With a long
/// `sequences.stride` the camera's motion also takes some past the image edge.
pub const CROWDED: &str = r#"
    [placement]
    margin_m = 0.0
    target_region = 0.6
    min_visible_fraction = 0.5
    "#;

/// Synthetic-2D inputs the project makes itself: two categories of cut-outs, a distractor,
/// two backgrounds (cut-outs, distractors, backgrounds folders).
pub fn composite_inputs(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let cut = dir.join("cutouts");
    write_cutout(&cut.join("sneakers/a.png"), 160, 90, [30, 60, 200]);
    write_cutout(&cut.join("sneakers/b.png"), 120, 110, [200, 60, 30]);
    write_cutout(&cut.join("boots/c.png"), 90, 140, [90, 160, 40]);
    let dis = dir.join("distractors");
    write_cutout(&dis.join("mug.png"), 80, 80, [230, 230, 230]);
    let bg = dir.join("backgrounds");
    write_background(&bg.join("one.png"), 800, 600);
    write_background(&bg.join("nested/two.png"), 500, 700);
    (cut, dis, bg)
}

/// A soft-edged elliptical cut-out with a striped texture, as PNG with alpha.
pub fn write_cutout(path: &Path, w: u32, h: u32, tint: [u8; 3]) {
    let img = image::RgbaImage::from_fn(w, h, |x, y| {
        let (dx, dy) = ((x as f64 + 0.5) / w as f64 - 0.5, (y as f64 + 0.5) / h as f64 - 0.5);
        let r = (dx * dx / 0.16 + dy * dy / 0.12).sqrt();
        let a = ((1.0 - r) * 12.0).clamp(0.0, 1.0);
        let stripe = if (x / 6 + y / 9) % 2 == 0 { 40 } else { 0 };
        image::Rgba([tint[0].saturating_add(stripe), tint[1], tint[2].saturating_sub(stripe), (a * 255.0).round() as u8])
    });
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    img.save(path).unwrap();
}

/// A smooth synthetic background photo.
pub fn write_background(path: &Path, w: u32, h: u32) {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x % 256) as u8, (y % 256) as u8, ((x + y) % 200) as u8]));
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    img.save(path).unwrap();
}
