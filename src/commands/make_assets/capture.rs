//! `make-assets --capture FORMAT --out DIR`: a capture as a phone app exports it, rendered by
//! arsynth in a scene whose every fact is known, so that `import-capture` is tested end to
//! end against the truth (`DIR/truth.json`) in each format it reads.
//!
//! Two layouts, both of axis-aligned blocks so that the depth is ray-cast exactly:
//! - **corridor** (the ARKit formats): a floor between two walls, a bin standing on it (the
//!   "real object" the free surface must leave out), walked along with the phone pitched
//!   down, LiDAR depth at 256 × 192 with noise that grows with distance, confidence 2 where
//!   the depth is good, 1 beyond 3 m and on depth edges (flying pixels), 0 beyond 4.5 m;
//! - **table** (`transforms.json`, depth-less): a speckled granite-like table top with a small
//!   box on it, circled from 0.35 m above, seen through lens distortion, its poses taken into
//!   a COLMAP-like world (rotated, scaled, moved) so that up and scale must be found.
//!
//! Every surface is a neutral grey of 18 % mean reflectance, so a grey-world light estimate
//! should give back the known light; the frames' exposure varies as a phone's auto exposure
//! does (the image brightness follows it), and the ARKit formats record it. Poses are
//! written as float32, the JPEGs carry EXIF and XMP GPS tags and the frame JSONs location
//! fields (`truth.json` says which values), so that the import's privacy can be tested.

use super::capture_formats::{self, Synth, SynthFrame, DEPTH_SIZE, DISTORTION, GPS};
use crate::assets::{Material, MeshAsset, Primitive, Texture, Vertex};
use crate::capture::Format;
use crate::color::composite_covered;
use crate::config::{BackendChoice, LightingConfig};
use crate::conventions::{mat4_to_rows, Intrinsics};
use crate::lighting::{lighting_for, Lighting};
use crate::render::{DrawInstance, FrameRequest, GpuContext, Renderer};
use crate::scene::LightEstimate;
use anyhow::{bail, Context, Result};
use glam::{DMat3, DMat4, DQuat, DVec2, DVec3};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::Distribution;
use std::path::{Path, PathBuf};

/// The frame size each app exports at.
fn native_size(format: Format) -> (u32, u32) {
    match format {
        Format::Scannerapp | Format::Stray => (1920, 1440),
        Format::Record3d => (960, 720),
        Format::Arkitscenes => (256, 192),
        Format::Transforms => (800, 800),
    }
}

/// The known light: what the import's estimate must give back.
const LIGHT_LM: f64 = 820.0;
const LIGHT_K: f64 = 4600.0;
/// Mean exposure time, seconds; frames vary about it by up to ±19 %.
const EXPOSURE_S: f64 = 1.0 / 60.0;
/// An axis-aligned block of the scene, with its surface's texture (0 concrete, 1 granite).
#[derive(Clone, Copy, Debug)]
struct Block {
    min: DVec3,
    max: DVec3,
    texture: usize,
}

impl Block {
    /// The ray's entry distance into the block, if it hits it ahead.
    fn hit(&self, o: DVec3, d: DVec3) -> Option<f64> {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            let (lo, hi, oa, da) = (self.min[a], self.max[a], o[a], d[a]);
            if da.abs() < 1e-15 {
                if oa < lo || oa > hi {
                    return None;
                }
                continue;
            }
            let (mut ta, mut tb) = ((lo - oa) / da, (hi - oa) / da);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            (t0, t1) = (t0.max(ta), t1.min(tb));
            if t0 > t1 {
                return None;
            }
        }
        (t0 > 1e-9).then_some(t0)
    }
}

/// A layout: its blocks, the surface objects go on, what stands on it, and the camera path.
struct World {
    name: &'static str,
    blocks: Vec<Block>,
    /// Height of the free surface (the floor, the table top), metres.
    surface_y: f64,
    /// The surface's extent in (x, z): lowest and highest corner.
    surface: [DVec2; 2],
    /// Indices of the blocks standing on the surface (walls, a bin, a box: what the free
    /// surface must leave out).
    standing: Vec<usize>,
    /// (timestamp, world_from_camera in ARKit axes) per capture frame.
    path: Vec<(f64, DMat4)>,
}

fn look_at(eye: DVec3, target: DVec3, roll: f64) -> DMat4 {
    let f = (target - eye).normalize();
    let right = f.cross(DVec3::Y).normalize();
    let up = right.cross(f);
    DMat4::from_translation(eye) * DMat4::from_mat3(DMat3::from_cols(right, up, -f) * DMat3::from_rotation_z(roll))
}

/// A corridor 2.2 m wide, its floor 1.32 m below where the phone started (ARKit's origin),
/// walked 4 m along −z at 10 frames a second with the phone pitched ~40° down.
fn corridor(frames: usize) -> World {
    let floor_y = -1.32;
    let b = |min: [f64; 3], max: [f64; 3]| Block { min: DVec3::from_array(min), max: DVec3::from_array(max), texture: 0 };
    let blocks = vec![
        b([-1.3, floor_y - 0.1, -7.0], [1.3, floor_y, 2.5]),
        b([-1.3, floor_y, -7.0], [-1.1, floor_y + 2.4, 2.5]),
        b([1.1, floor_y, -7.0], [1.3, floor_y + 2.4, 2.5]),
        b([-1.3, floor_y, -7.2], [1.3, floor_y + 2.4, -7.0]),
        // A bin standing on the floor.
        Block { min: DVec3::new(0.25, floor_y, -2.45), max: DVec3::new(0.6, floor_y + 0.55, -2.1), texture: 1 },
    ];
    let path = (0..frames)
        .map(|i| {
            let t = i as f64 / 10.0;
            let s = i as f64 / frames.max(2) as f64;
            let eye = DVec3::new(0.12 * (t * 0.8).sin() - 0.1, floor_y + 1.32 + 0.02 * (t * 2.1).sin(), 0.3 - 4.0 * s);
            let target = DVec3::new(0.25 * (t * 0.5).sin(), floor_y, eye.z - 1.5 + 0.1 * (t * 1.3).cos());
            (t, look_at(eye, target, 0.03 * (t * 1.7).sin()))
        })
        .collect();
    World {
        name: "corridor",
        blocks,
        surface_y: floor_y,
        surface: [DVec2::new(-1.1, -7.0), DVec2::new(1.1, 2.5)],
        standing: vec![1, 2, 3, 4],
        path,
    }
}

/// A 1.2 × 0.8 m table top 0.75 m up with a small box on it, circled 0.35 m above it.
fn table(frames: usize) -> World {
    let top = 0.75;
    let blocks = vec![
        Block { min: DVec3::new(-3.0, -0.1, -3.0), max: DVec3::new(3.0, 0.0, 3.0), texture: 0 },
        Block { min: DVec3::new(-0.6, 0.0, -0.4), max: DVec3::new(0.6, top, 0.4), texture: 1 },
        Block { min: DVec3::new(0.05, top, -0.02), max: DVec3::new(0.15, top + 0.14, 0.1), texture: 0 },
    ];
    let path = (0..frames)
        .map(|i| {
            let a = i as f64 / frames.max(1) as f64 * 5.3;
            let eye = DVec3::new(0.42 * a.cos(), top + 0.35 + 0.02 * (a * 3.0).sin(), 0.3 * a.sin());
            let target = DVec3::new(0.08 * (a * 2.0).cos(), top, 0.05 * a.sin());
            (i as f64 / 30.0, look_at(eye, target, 0.02 * (a * 5.0).cos()))
        })
        .collect();
    World { name: "table", blocks, surface_y: top, surface: [DVec2::new(-0.6, -0.4), DVec2::new(0.6, 0.4)], standing: vec![2], path }
}

/// A neutral grey texture of 18 % mean linear reflectance: `speckled` granite (dark and light
/// grains, corners to match between frames) or smooth concrete.
fn grey_texture(speckled: bool) -> Texture {
    let n = 1024u32;
    let mut rng = ChaCha12Rng::seed_from_u64(if speckled { 71 } else { 72 });
    let noise = rand_distr::Uniform::new(0.0f64, 1.0).expect("range");
    let mut linear: Vec<f64> = (0..n * n).map(|_| noise.sample(&mut rng)).collect();
    if speckled {
        // Grains: blobs of 2–6 texels, dark or light.
        let mut base = vec![0.2f64; (n * n) as usize];
        for _ in 0..60_000 {
            let (x, y) = ((noise.sample(&mut rng) * n as f64) as i64, (noise.sample(&mut rng) * n as f64) as i64);
            let r = 1.0 + noise.sample(&mut rng) * 2.0;
            let v = if noise.sample(&mut rng) < 0.7 { 0.05 } else { 0.55 };
            for dy in -3..=3i64 {
                for dx in -3..=3i64 {
                    if ((dx * dx + dy * dy) as f64) <= r * r {
                        base[(((y + dy).rem_euclid(n as i64)) * n as i64 + (x + dx).rem_euclid(n as i64)) as usize] = v;
                    }
                }
            }
        }
        linear = base.iter().zip(&linear).map(|(b, u)| b * (0.9 + 0.2 * u)).collect();
    } else {
        // Smooth blotches: a box-blurred noise, twice.
        for _ in 0..2 {
            let src = linear.clone();
            for y in 0..n as i64 {
                for x in 0..n as i64 {
                    let mut s = 0.0;
                    for (dx, dy) in [(0, 0), (3, 0), (-3, 0), (0, 3), (0, -3)] {
                        s += src[(((y + dy).rem_euclid(n as i64)) * n as i64 + (x + dx).rem_euclid(n as i64)) as usize];
                    }
                    linear[(y * n as i64 + x) as usize] = s / 5.0;
                }
            }
        }
        linear.iter_mut().for_each(|v| *v = 0.6 + 0.8 * *v);
    }
    let mean = linear.iter().sum::<f64>() / linear.len() as f64;
    let rgba = linear
        .iter()
        .flat_map(|v| {
            let s = crate::color::linear_to_srgb_exact((0.18 * v / mean) as f32);
            [s, s, s, 255]
        })
        .collect();
    Texture::from_pixels(if speckled { "granite (procedural)" } else { "concrete (procedural)" }, n, n, rgba, true)
}

/// The blocks as one mesh: each face a quad, textured 1 m per tile.
fn world_mesh(world: &World) -> MeshAsset {
    let mut primitives = Vec::new();
    for block in &world.blocks {
        let (lo, hi) = (block.min.as_vec3(), block.max.as_vec3());
        let mut vertices = Vec::new();
        let mut indices = Vec::new();
        // Per face: its normal axis and sign; corners counter-clockwise seen from outside.
        for axis in 0..3 {
            for positive in [false, true] {
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let at = if positive { hi[axis] } else { lo[axis] };
                let mut normal = [0.0f32; 3];
                normal[axis] = if positive { 1.0 } else { -1.0 };
                let base = vertices.len() as u32;
                for (a, b) in [(false, false), (true, false), (true, true), (false, true)] {
                    let mut p = [0.0f32; 3];
                    p[axis] = at;
                    p[u] = if a { hi[u] } else { lo[u] };
                    p[v] = if b { hi[v] } else { lo[v] };
                    vertices.push(Vertex { position: p, normal, uv: [p[u], p[v]] });
                }
                if positive {
                    indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
                } else {
                    indices.extend([base, base + 2, base + 1, base, base + 3, base + 2]);
                }
            }
        }
        primitives.push(Primitive { vertices, indices, material: block.texture, variant_materials: vec![], double_sided: true });
    }
    let materials = (0..2)
        .map(|t| {
            let mut m = Material::plain(if t == 0 { "concrete" } else { "granite" }, [1.0; 4], 0.9);
            m.base_color_texture = Some(t);
            m
        })
        .collect();
    let (lo, hi) =
        world.blocks.iter().fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(a, b), k| (a.min(k.min), b.max(k.max)));
    MeshAsset::scenery(
        world.name,
        "scene",
        (primitives, materials, vec![grey_texture(false), grey_texture(true)]),
        hi - lo,
        (lo + hi) / 2.0,
    )
}

/// The COLMAP-like world of the table's poses: capture = SCALE · ROTATION · truth + SHIFT.
pub(crate) const COLMAP_SCALE: f64 = 3.7;
fn colmap_rotation() -> DMat3 {
    DMat3::from_quat(DQuat::from_euler(glam::EulerRot::YXZ, 0.7, -0.45, 1.9))
}
const COLMAP_SHIFT: DVec3 = DVec3::new(1.2, -0.3, 2.5);

/// `make-assets --capture`: renders the layout for `kind` and writes it into `out`, with
/// `out/truth.json`; the path of the capture to import.
pub(crate) fn make(kind: Format, out: &Path, frames: usize, size: Option<(u32, u32)>, backend: BackendChoice) -> Result<PathBuf> {
    if frames < 2 {
        bail!("make-assets --capture needs at least 2 frames");
    }
    let (w, h) = size.unwrap_or(native_size(kind));
    if w < 16 || h < 16 {
        bail!("make-assets --size {w}x{h}: frames must be at least 16×16");
    }
    if out.exists() && std::fs::read_dir(out).with_context(|| format!("listing {}", out.display()))?.next().is_some() {
        bail!("{} exists and is not empty: make-assets --capture writes a new folder", out.display());
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let world = if kind == Format::Transforms { table(frames) } else { corridor(frames) };
    // ~63° across the long side for the ARKit layouts, ~70° for the table's.
    let f = if kind == Format::Transforms { 0.72 } else { 0.8 } * w.max(h) as f64;
    let k = Intrinsics { fx: f, fy: f * 1.0005, cx: w as f64 * 0.5 + 2.3, cy: h as f64 * 0.5 - 1.7 };
    let rendered = render(&world, kind, k, (w, h), backend)?;
    let synth = Synth { frames: rendered, out: out.to_path_buf() };
    let capture = match kind {
        Format::Scannerapp => capture_formats::scanner_app(&synth)?,
        Format::Record3d => capture_formats::record3d(&synth)?,
        Format::Stray => capture_formats::stray(&synth)?,
        Format::Arkitscenes => capture_formats::arkitscenes(&synth)?,
        Format::Transforms => capture_formats::transforms(&synth, &world_to_colmap())?,
    };
    write_truth(&world, &synth, kind, &capture)?;
    Ok(capture)
}

/// The similarity from the truth world into the table capture's COLMAP-like world.
pub(crate) fn world_to_colmap() -> DMat4 {
    DMat4::from_translation(COLMAP_SHIFT) * DMat4::from_mat3(colmap_rotation() * COLMAP_SCALE)
}

/// Which frames have an image: the 3D Scanner App keeps a JPEG for only some (here every
/// other), Record3D misses one in seven; the others all.
fn has_image(kind: Format, i: usize) -> bool {
    match kind {
        Format::Scannerapp => i.is_multiple_of(2),
        Format::Record3d => i % 7 != 3,
        _ => true,
    }
}

fn render(world: &World, kind: Format, k: Intrinsics, (w, h): (u32, u32), backend: BackendChoice) -> Result<Vec<SynthFrame>> {
    let mesh = world_mesh(world);
    let mut renderer = Renderer::new(GpuContext::new(backend)?, w, h, 4, 64, false)?;
    let handle = renderer.add_mesh(&mesh, &mesh.materials_drawn([None])).handle;
    let background = vec![crate::color::linear_to_srgb_exact(0.18); (w * h * 3) as usize];
    let cfg = LightingConfig::default();
    let with_depth = kind != Format::Transforms;
    let bar = crate::progress::bar(true, world.path.len(), "rendering the capture", "frames");
    let mut frames = Vec::with_capacity(world.path.len());
    for (i, (t, pose)) in world.path.iter().enumerate() {
        // Auto exposure: a frame exposed longer is brighter.
        let exposure = EXPOSURE_S * 2f64.powf(0.25 * (i as f64 * 0.37).sin());
        let rgb = if has_image(kind, i) {
            let light = LightEstimate {
                ambient_intensity: LIGHT_LM * exposure / EXPOSURE_S,
                ambient_color_temperature: LIGHT_K,
                spherical_harmonics: None,
                primary_light: None,
            };
            let out = renderer.render(&FrameRequest {
                intrinsics: k,
                world_from_camera: *pose,
                lighting: Lighting { shadows: false, ..lighting_for(&light, &cfg, None) },
                instances: &[DrawInstance {
                    mesh: handle,
                    variant: None,
                    world_from_object: DMat4::IDENTITY,
                    id: 1,
                    material: Default::default(),
                }],
                environment: None,
                shadow_catcher: None,
                lod_max_error_px: 0.0,
                holdouts: &[],
                composite: None,
            })?;
            let mut rgb = vec![0u8; (w * h * 3) as usize];
            composite_covered(&out.color, &out.coverage, w as usize, &background, &mut rgb);
            Some(rgb)
        } else {
            None
        };
        let (depth_mm, confidence) =
            if with_depth { lidar(world, &k.scaled((w, h), DEPTH_SIZE), pose, i as u64) } else { (vec![], vec![]) };
        frames.push(SynthFrame {
            index: i,
            timestamp: *t,
            world_from_camera: *pose,
            k,
            size: (w, h),
            rgb,
            depth_mm: with_depth.then_some(depth_mm),
            confidence: with_depth.then_some(confidence),
            exposure_s: exposure,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(frames)
}

/// The depth a phone's LiDAR gives: ray-cast at `DEPTH_SIZE`, noise of 3 mm + 0.4 % of the
/// depth (seeded by the frame), millimetres; confidence 2, 1 beyond 3 m or on a depth edge
/// (where the sensor mixes near and far: a flying pixel), 0 beyond 4.5 m.
fn lidar(world: &World, k: &Intrinsics, world_from_camera: &DMat4, seed: u64) -> (Vec<u16>, Vec<u8>) {
    let (w, h) = DEPTH_SIZE;
    let origin = world_from_camera.transform_point3(DVec3::ZERO);
    let truth: Vec<f64> = (0..w * h)
        .map(|i| {
            let uv = DVec2::new((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
            let ray = k.unproject(uv, 1.0);
            let dir = world_from_camera.transform_vector3(ray);
            world.blocks.iter().filter_map(|b| b.hit(origin, dir)).fold(f64::INFINITY, f64::min)
        })
        .collect();
    let mut rng = ChaCha12Rng::seed_from_u64(0x11da + seed);
    let normal = rand_distr::StandardNormal;
    let mut depth = Vec::with_capacity(truth.len());
    let mut confidence = Vec::with_capacity(truth.len());
    for (i, &d) in truth.iter().enumerate() {
        let (x, y) = (i as u32 % w, i as u32 / w);
        let edge = [(1i32, 0i32), (-1, 0), (0, 1), (0, -1)].iter().any(|(dx, dy)| {
            let (nx, ny) = (x as i32 + dx, y as i32 + dy);
            nx >= 0 && ny >= 0 && (nx as u32) < w && (ny as u32) < h && (truth[(ny as u32 * w + nx as u32) as usize] - d).abs() > 0.05 * d
        });
        let noise: f64 = normal.sample(&mut rng);
        let measured = if d.is_finite() { d + noise * (0.003 + 0.004 * d) } else { 0.0 };
        depth.push((measured * 1000.0).round().clamp(0.0, 65535.0) as u16);
        confidence.push(if !d.is_finite() || d > 4.5 {
            0
        } else if d > 3.0 || edge {
            1
        } else {
            2
        });
    }
    (depth, confidence)
}

/// `truth.json`: what the capture shows, for the tests to compare an import with.
fn write_truth(world: &World, synth: &Synth, kind: Format, capture: &Path) -> Result<()> {
    let imaged: Vec<&SynthFrame> = synth.frames.iter().filter(|f| f.rgb.is_some()).collect();
    let mut heights: Vec<f64> = imaged.iter().map(|f| f.world_from_camera.w_axis.y - world.surface_y).collect();
    heights.sort_by(f64::total_cmp);
    let capture_from_truth = if kind == Format::Transforms { world_to_colmap() } else { DMat4::IDENTITY };
    let truth = serde_json::json!({
        "layout": world.name,
        "capture": capture.strip_prefix(&synth.out).unwrap_or(capture),
        "surface": {
            "y": world.surface_y,
            "min_xz": world.surface[0].to_array(),
            "max_xz": world.surface[1].to_array(),
        },
        "standing": world.standing.iter().map(|&i| serde_json::json!({ "min": world.blocks[i].min.to_array(), "max": world.blocks[i].max.to_array() })).collect::<Vec<_>>(),
        "light": { "ambient_intensity": LIGHT_LM, "ambient_color_temperature": LIGHT_K },
        "camera_height_m": heights[heights.len() / 2],
        "capture_from_truth": mat4_to_rows(&capture_from_truth),
        "distortion": (kind == Format::Transforms).then_some([DISTORTION.k1, DISTORTION.k2, DISTORTION.p1, DISTORTION.p2]),
        "gps": { "latitude": GPS.0, "longitude": GPS.1, "altitude": GPS.2 },
        "frames": imaged.iter().map(|f| serde_json::json!({
            "index": f.index,
            "timestamp": f.timestamp,
            "size": [f.size.0, f.size.1],
            "intrinsics": f.k.to_matrix(),
            "world_from_camera": mat4_to_rows(&f.world_from_camera),
        })).collect::<Vec<_>>(),
    });
    crate::io::fs::write_atomic(&synth.out.join("truth.json"), &serde_json::to_vec_pretty(&truth)?)
}
