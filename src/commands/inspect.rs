//! `arsynth inspect MESH…`: what arsynth makes of each mesh before a long run (its canonical
//! frame with the source of each choice, metric size, triangles, closedness, resting poses,
//! warnings) and a picture to confirm it by eye: front, side and top views in the canonical
//! frame, drawn on the CPU (no GPU needed), with the axes and the 3D box.

use crate::assets::{load_mesh, MeshAsset};
use crate::config::{Config, MeshOverrides};
use crate::draw::draw_line;
use anyhow::{bail, Context, Result};
use glam::{DVec3, Vec3};
use image::{Rgb, RgbImage};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// `arsynth inspect`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct InspectOptions {
    /// Mesh files (.obj, .gltf, .glb); their sidecars apply.
    pub meshes: Vec<PathBuf>,
    /// Also every mesh a config names (folders and globs expanded), with its settings.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Folder for the pictures (MESH_ID.inspect.png).
    #[arg(long, default_value = "inspect")]
    pub out: PathBuf,
}

/// Side of one view in the picture, pixels, and the height of the views' titles above them.
const VIEW: u32 = 360;
const TITLE_HEIGHT: u32 = 20;

pub fn command(opts: &InspectOptions) -> Result<String> {
    let mut entries: Vec<(PathBuf, MeshOverrides)> = opts.meshes.iter().map(|p| (p.clone(), MeshOverrides::default())).collect();
    if let Some(path) = &opts.config {
        let config = Config::load(path)?;
        entries.extend(config.mesh_files()?.into_iter().map(|m| (m.path, m.overrides)));
    }
    if entries.is_empty() {
        bail!("nothing to inspect: name mesh files, or a config with --config");
    }
    crate::io::fs::ensure_writable_dir(&opts.out)?;
    let mut failed = 0;
    let mut ids = std::collections::HashSet::new();
    for (path, overrides) in &entries {
        let named = load_mesh(path, overrides).map(|mut mesh| {
            // Two meshes with one id (`*/scene.gltf`) get distinct pictures, as in a run.
            let base = mesh.id.clone();
            let mut n = 1;
            while !ids.insert(mesh.id.clone()) {
                n += 1;
                mesh.id = format!("{base}-{n}");
            }
            mesh
        });
        match named.and_then(|mesh| report(&mesh, &opts.out)) {
            Ok(text) => println!("{text}"),
            Err(e) => {
                failed += 1;
                println!("{}\n  error: {e:#}\n", path.display());
            }
        }
    }
    if failed > 0 {
        bail!("{failed} of {} meshes could not be used (see above)", entries.len());
    }
    Ok(format!("inspected {}; pictures in {}", crate::words::plural(entries.len(), "mesh"), opts.out.display()))
}

/// The mesh's summary, after writing its picture into `out`.
fn report(mesh: &MeshAsset, out: &Path) -> Result<String> {
    let picture = out.join(format!("{}.inspect.png", mesh.id));
    crate::io::fs::write_atomic(&picture, &png_bytes(&views(mesh))?)?;
    let f = &mesh.frame;
    let s = mesh.box_size;
    let mut text = format!("{} (id {}, category {})\n", mesh.path.display(), mesh.id, mesh.category);
    let _ = writeln!(text, "  up     {}  from {}", f.up.name(), f.up_from);
    let _ = writeln!(text, "  front  {}  from {}", f.front.name(), f.front_from);
    let _ = writeln!(text, "  scale  {} ({})", f.scale, f.scale_from);
    let _ = writeln!(
        text,
        "  size   {:.3} × {:.3} × {:.3} m (width x, height y, length z); {} triangles; {}",
        s.x,
        s.y,
        s.z,
        mesh.triangle_count(),
        mesh.winding
    );
    let poses: Vec<String> = mesh.resting.iter().take(6).map(|p| format!("{} {:.0} %", pose_name(p.down), p.probability * 100.0)).collect();
    let _ = writeln!(text, "  rests  {} ways: {}", mesh.resting.len(), poses.join(", "));
    let levels: Vec<String> = mesh.detail.iter().map(|l| format!("{} ({:.2} mm)", l.triangles(), l.error * 1e3)).collect();
    let _ = writeln!(text, "  detail {} simplified copies, triangles (measured error): {}", levels.len(), levels.join(", "));
    for w in &mesh.warnings {
        let _ = writeln!(text, "  warning: {w}");
    }
    let _ = write!(text, "  picture {}", picture.display());
    Ok(text)
}

/// A resting pose named by the canonical side it lies on.
fn pose_name(down: DVec3) -> String {
    // +x = up × front points to the wearer's left.
    let names = [
        ("sole", -DVec3::Y),
        ("top", DVec3::Y),
        ("left (+x) side", DVec3::X),
        ("right (−x) side", -DVec3::X),
        ("toe", DVec3::Z),
        ("heel", -DVec3::Z),
    ];
    let (name, axis) = names.iter().max_by(|a, b| a.1.dot(down).total_cmp(&b.1.dot(down))).unwrap();
    let tilt = axis.dot(down).clamp(-1.0, 1.0).acos().to_degrees();
    if tilt < 3.0 {
        format!("on its {name}")
    } else {
        format!("on its {name} (leaning {tilt:.0}°)")
    }
}

fn png_bytes(img: &RgbImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).context("encoding the picture")?;
    Ok(bytes)
}

/// One orthographic view: screen right and up as canonical directions.
struct View {
    right: Vec3,
    up: Vec3,
}

impl View {
    fn toward_viewer(&self) -> Vec3 {
        self.right.cross(self.up)
    }
}

/// Front (from the toe), side (from −x, toe to the right) and top (toe up) at one scale.
fn views(mesh: &MeshAsset) -> RgbImage {
    let views = [View { right: Vec3::X, up: Vec3::Y }, View { right: Vec3::Z, up: Vec3::Y }, View { right: -Vec3::X, up: Vec3::Z }];
    let scale = 0.8 * VIEW as f32 / mesh.box_size.max_element() as f32;
    let mut sheet = RgbImage::from_pixel(VIEW * 3, VIEW + TITLE_HEIGHT, Rgb([24, 24, 28]));
    let titles = ["front (from the toe)", "side (toe to the right)", "top (toe up)"];
    image::imageops::replace(&mut sheet, &crate::draw::title_strip(&titles, VIEW, TITLE_HEIGHT), 0, 0);
    for (k, view) in views.iter().enumerate() {
        let panel = draw_view(mesh, view, scale);
        image::imageops::replace(&mut sheet, &panel, (k as u32 * VIEW) as i64, TITLE_HEIGHT as i64);
    }
    let key = "axes: x red, y green (up), z blue (toe); yellow: the 3D box";
    crate::draw::draw_text(&mut sheet, key, 8, (VIEW + TITLE_HEIGHT) as i64 - 14, [200, 200, 200], 1);
    sheet
}

fn draw_view(mesh: &MeshAsset, view: &View, scale: f32) -> RgbImage {
    let mut img = RgbImage::from_pixel(VIEW, VIEW, Rgb([24, 24, 28]));
    let centre = VIEW as f32 / 2.0;
    let to_screen = |p: Vec3| [(centre + p.dot(view.right) * scale) as f64, (centre - p.dot(view.up) * scale) as f64];
    shade_triangles(&mut img, mesh, view, &to_screen);
    // The plane the mesh stands on, in the views that see it edge-on.
    if view.up == Vec3::Y {
        let floor = -mesh.box_size.y as f32 / 2.0;
        let y = to_screen(Vec3::new(0.0, floor, 0.0))[1];
        draw_line(&mut img, [0.0, y], [VIEW as f64, y], [90, 90, 90], 1);
    }
    let h = (mesh.box_size / 2.0).as_vec3();
    let corner =
        |i: usize| Vec3::new(if i & 1 == 0 { -h.x } else { h.x }, if i & 2 == 0 { -h.y } else { h.y }, if i & 4 == 0 { -h.z } else { h.z });
    for (a, b) in (0..8).flat_map(|a| [1, 2, 4].into_iter().map(move |bit| (a, a | bit))).filter(|(a, b)| a != b) {
        draw_line(&mut img, to_screen(corner(a)), to_screen(corner(b)), [250, 220, 60], 1);
    }
    // Axes from the box centre: x red, y green, z blue (toward the toe).
    for (axis, colour) in [(Vec3::X, [235, 60, 60]), (Vec3::Y, [60, 210, 90]), (Vec3::Z, [70, 130, 255])] {
        let tip = axis * (h.max_element() * 0.7);
        draw_line(&mut img, to_screen(Vec3::ZERO), to_screen(tip), colour, 3);
    }
    img
}

/// Flat-shaded triangles with a depth buffer: brighter where a face looks at the viewer.
fn shade_triangles(img: &mut RgbImage, mesh: &MeshAsset, view: &View, to_screen: &dyn Fn(Vec3) -> [f64; 2]) {
    let toward = view.toward_viewer();
    let mut depth = vec![f32::NEG_INFINITY; (VIEW * VIEW) as usize];
    for p in &mesh.primitives {
        for t in p.indices.chunks_exact(3) {
            let v = [0, 1, 2].map(|k| Vec3::from_array(p.vertices[t[k] as usize].position));
            let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize_or_zero();
            let light = 0.25 + 0.7 * n.dot(toward).abs();
            let grey = (light * 235.0) as u8;
            let s = v.map(to_screen);
            let z = v.map(|q| q.dot(toward));
            fill(img, &mut depth, s, z, [grey, grey, (grey as f32 * 0.95) as u8]);
        }
    }
}

/// Fills one screen triangle where it is nearer than what is drawn.
fn fill(img: &mut RgbImage, depth: &mut [f32], s: [[f64; 2]; 3], z: [f32; 3], colour: [u8; 3]) {
    let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[2][0] - s[0][0]) * (s[1][1] - s[0][1]);
    if area.abs() < 1e-12 {
        return;
    }
    let (x0, x1) = (s.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min), s.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max));
    let (y0, y1) = (s.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min), s.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max));
    let clamp = |v: f64| v.clamp(0.0, VIEW as f64 - 1.0) as u32;
    for y in clamp(y0.floor())..=clamp(y1.ceil()) {
        for x in clamp(x0.floor())..=clamp(x1.ceil()) {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let edge = |a: [f64; 2], b: [f64; 2]| ((b[0] - a[0]) * (py - a[1]) - (px - a[0]) * (b[1] - a[1])) / area;
            let w = [edge(s[1], s[2]), edge(s[2], s[0]), edge(s[0], s[1])];
            if w.iter().any(|&c| c < 0.0) {
                continue;
            }
            let d = (w[0] as f32) * z[0] + (w[1] as f32) * z[1] + (w[2] as f32) * z[2];
            let k = (y * VIEW + x) as usize;
            if d > depth[k] {
                depth[k] = d;
                img.put_pixel(x, y, Rgb(colour));
            }
        }
    }
}
