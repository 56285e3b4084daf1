//! The bundled defaults, made by arsynth itself (`arsynth make-assets`): a procedural shoe
//! and a procedural AR session: a textured wooden floor rendered by arsynth's own renderer
//! along a handheld-like camera path, or along a real ARKit trajectory when one is given.
//! With `--capture FORMAT`, a phone app's export of a known scene instead (`capture`), to
//! test `import-capture` against the truth.

mod capture;
mod capture_formats;

use crate::assets::{procedural_shoe, Material, MeshAsset, Primitive, Texture, Vertex};
use crate::color::composite_covered;
use crate::config::{BackendChoice, LightingConfig};
use crate::conventions::{mat4_to_rows, Intrinsics};
use crate::io::fs::write_atomic;
use crate::lighting::lighting_for;
use crate::lighting::Lighting;
use crate::render::{DrawInstance, FrameRequest, GpuContext, Renderer};
use crate::scene::{Alignment, DirectionalLight, FrameRecord, LightEstimate, PlaneRecord, SceneFile, SCENE_FILE, SCENE_FORMAT};
use anyhow::{bail, Context, Result};
use glam::{DMat3, DMat4, DVec3};
use std::path::{Path, PathBuf};

pub(crate) const DEFAULT_SCENE_DIR: &str = "scenes/procedural-floor";
pub(crate) const DEFAULT_MESH_DIR: &str = "meshes/procedural-shoe";

/// Where the camera path comes from.
pub(crate) enum CameraPath<'a> {
    /// A smooth handheld-like orbit with tremor, looking down at the floor.
    Handheld { frames: usize },
    /// A real ARKit trajectory file (`timestamp r11 r12 r13 tx r21 ... tz`, nanoseconds).
    Arkit { file: &'a Path, start: usize, step: usize, frames: usize },
    /// Once around a spot on the floor, `height` above it and `radius` away, looking at it:
    /// the path of an object-centric capture.
    Orbit { frames: usize, height: f64, radius: f64 },
}

pub(crate) struct SceneSpec<'a> {
    pub name: String,
    pub path: CameraPath<'a>,
    pub width: u32,
    pub height: u32,
    pub backend: BackendChoice,
}

/// Height of the floor below the session origin (ARKit's origin is where the phone started).
const FLOOR_Y: f64 = -1.3;

pub(crate) fn make_shoe(dir: &Path) -> Result<usize> {
    procedural_shoe::write(dir)
}

fn hash(x: i64, y: i64, seed: u64) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ seed;
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (xi, yi) = (x.floor(), y.floor());
    let (fx, fy) = (x - xi, y - yi);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (xi, yi) = (xi as i64, yi as i64);
    let a = hash(xi, yi, seed) + (hash(xi + 1, yi, seed) - hash(xi, yi, seed)) * s(fx);
    let b = hash(xi, yi + 1, seed) + (hash(xi + 1, yi + 1, seed) - hash(xi, yi + 1, seed)) * s(fx);
    a + (b - a) * s(fy)
}

/// Oak planks, 1024² texels for 2 × 2 m: 8 planks across with staggered seams and grain.
pub(crate) fn floor_texture() -> Texture {
    let n = 1024u32;
    let mut rgba = Vec::with_capacity((n * n * 4) as usize);
    for y in 0..n {
        for x in 0..n {
            let u = x as f64 / n as f64 * 8.0; // plank coordinate across
            let plank = u.floor();
            let along = y as f64 / n as f64 * 2.0 + hash(plank as i64, 0, 7) * 2.0;
            let board = along.floor();
            let tone = 0.82 + 0.3 * hash(plank as i64, board as i64, 11);
            let grain = value_noise(u * 3.0, along * 40.0, 3) * 0.5 + value_noise(u * 12.0, along * 160.0, 5) * 0.25;
            let rings = ((u * 9.0 + grain * 2.5 + along * 0.7).sin() * 0.5 + 0.5).powi(4) * 0.1;
            let seam = (u.fract() < 0.012 || u.fract() > 0.988 || along.fract() < 0.004) as u8 as f64;
            let k = tone * (0.92 - rings + 0.08 * grain) * (1.0 - 0.55 * seam);
            let rgb = [0.62 * k, 0.43 * k, 0.27 * k];
            rgba.extend(rgb.iter().map(|c| (c.clamp(0.0, 1.0) * 255.0) as u8));
            rgba.push(255);
        }
    }
    Texture::from_pixels("floor (procedural oak)", n, n, rgba, true)
}

fn floor_mesh(half: f64, centre: DVec3) -> MeshAsset {
    let c = centre.as_vec3();
    let h = half as f32;
    let corners = [[-h, -h], [h, -h], [h, h], [-h, h]];
    let vertices = corners
        .iter()
        .map(|[x, z]| Vertex {
            position: [c.x + x, 0.0, c.z + z],
            normal: [0.0, 1.0, 0.0],
            // 2 m per texture tile.
            uv: [(c.x + x) / 2.0, (c.z + z) / 2.0],
        })
        .collect();
    let mut material = Material::plain("oak", [1.0; 4], 0.55);
    material.base_color_texture = Some(0);
    let primitive = Primitive { vertices, indices: vec![0, 2, 1, 0, 3, 2], material: 0, variant_materials: vec![], double_sided: true };
    let parts = (vec![primitive], vec![material], vec![floor_texture()]);
    MeshAsset::scenery("floor", "floor", parts, DVec3::new(2.0 * half, 1e-3, 2.0 * half), centre)
}

fn look_at(eye: DVec3, target: DVec3, roll: f64) -> DMat4 {
    let f = (target - eye).normalize();
    let right = f.cross(DVec3::Y).normalize();
    let up = right.cross(f);
    let rot = DMat3::from_cols(right, up, -f) * DMat3::from_rotation_z(roll);
    DMat4::from_translation(eye) * DMat4::from_mat3(rot)
}

/// (timestamp, world_from_camera) along a smooth orbit with hand tremor.
fn handheld_path(frames: usize) -> Vec<(f64, DMat4)> {
    let target = DVec3::new(0.0, FLOOR_Y, -0.8);
    (0..frames)
        .map(|i| {
            let t = i as f64 / 30.0;
            let s = i as f64 / frames.max(2) as f64 - 0.5;
            let phi = s * 1.4; // ~80° of orbit
            let radius = 0.62 + 0.05 * (t * 1.3).sin();
            let height = 0.72 + 0.04 * (t * 0.9).cos();
            let eye = target + DVec3::new(radius * phi.sin(), height, radius * phi.cos());
            // Tremor: a few small incommensurate sines.
            let jitter = DVec3::new(
                0.025 * (t * 2.3).sin() + 0.01 * (t * 7.1).sin(),
                0.02 * (t * 1.7).cos(),
                0.025 * (t * 3.1).cos() + 0.01 * (t * 5.3).sin(),
            );
            let roll = 0.03 * (t * 1.9).sin();
            (t, look_at(eye, target + jitter, roll))
        })
        .collect()
}

/// (timestamp, world_from_camera) once around a spot on the floor, `height` (metres) above
/// it and `radius` away, looking at it, with the handheld path's breathing and tremor.
fn orbit_path(frames: usize, height: f64, radius: f64) -> Vec<(f64, DMat4)> {
    let target = DVec3::new(0.0, FLOOR_Y, -0.8);
    (0..frames)
        .map(|i| {
            let t = i as f64 / 30.0;
            let phi = std::f64::consts::TAU * i as f64 / frames.max(1) as f64;
            let r = radius * (1.0 + 0.04 * (t * 1.3).sin());
            let h = height * (1.0 + 0.04 * (t * 0.9).cos());
            let eye = target + DVec3::new(r * phi.sin(), h, r * phi.cos());
            let jitter = DVec3::new(0.01 * (t * 2.3).sin(), 0.008 * (t * 1.7).cos(), 0.01 * (t * 3.1).cos());
            (t, look_at(eye, target + jitter, 0.03 * (t * 1.9).sin()))
        })
        .collect()
}

/// Reads an ARKit trajectory; the phone was held upright, so each landscape sensor pose is
/// turned by 90° about its optical axis to give an upright portrait camera.
fn arkit_path(file: &Path, start: usize, step: usize, frames: usize) -> Result<Vec<(f64, DMat4)>> {
    let text = std::fs::read_to_string(file).with_context(|| format!("reading trajectory {}", file.display()))?;
    let mut poses = Vec::new();
    for (line_no, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|s| s.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("{}:{}: not a number", file.display(), line_no + 1))?;
        if v.len() != 13 {
            bail!("{}:{}: expected 13 numbers (timestamp + 3×4 pose), found {}", file.display(), line_no + 1, v.len());
        }
        let rows = [[v[1], v[2], v[3], v[4]], [v[5], v[6], v[7], v[8]], [v[9], v[10], v[11], v[12]], [0.0, 0.0, 0.0, 1.0]];
        let m = crate::conventions::mat4_from_rows(&rows) * crate::conventions::ImageRotation::Clockwise.sensor_from_stored();
        poses.push((v[0] * 1e-9, m));
    }
    let picked: Vec<(f64, DMat4)> = poses.into_iter().skip(start).step_by(step.max(1)).take(frames).collect();
    if picked.len() < 2 {
        bail!("trajectory {} has too few poses after frame {start}", file.display());
    }
    let t0 = picked[0].0;
    Ok(picked.into_iter().map(|(t, m)| (t - t0, m)).collect())
}

fn light_at(t: f64) -> LightEstimate {
    LightEstimate {
        ambient_intensity: 960.0 + 50.0 * (t * 0.7).sin(),
        ambient_color_temperature: 5400.0 + 150.0 * (t * 0.4).cos(),
        spherical_harmonics: None,
        primary_light: Some(DirectionalLight { direction: [0.35, -1.0, 0.25], intensity: 900.0 }),
    }
}

/// `arsynth make-assets`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct MakeAssetsOptions {
    /// Render the scene along this ARKit trajectory instead of a generated handheld path.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// First pose of the trajectory to use.
    #[arg(long, default_value_t = 300)]
    pub start: usize,
    /// Use every N-th pose (the ARKit logs are ~60 Hz).
    #[arg(long, default_value_t = 2)]
    pub step: usize,
    /// Frames of the scene.
    #[arg(long, default_value_t = 60)]
    pub frames: usize,
    /// Folder of the scene to write.
    #[arg(long, default_value = DEFAULT_SCENE_DIR)]
    pub scene_dir: PathBuf,
    /// Scene name [default: the scene folder's name].
    #[arg(long)]
    pub name: Option<String>,
    /// Folder of the procedural shoe to write.
    #[arg(long, default_value = DEFAULT_MESH_DIR)]
    pub mesh_dir: PathBuf,
    /// Only the scene, not the shoe.
    #[arg(long)]
    pub scene_only: bool,
    /// Circle a spot on the floor once instead, HEIGHT metres above it and RADIUS away, looking at it (an object-centric capture), e.g. 0.4,0.6.
    #[arg(long, value_name = "HEIGHT,RADIUS", value_parser = parse_orbit, conflicts_with = "trajectory")]
    pub orbit: Option<(f64, f64)>,
    /// Frame size WIDTHxHEIGHT, the same field of view [default: 640x480; 480x640 along a trajectory, as ARKit logs are held; a capture's app's own size].
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Write a phone app's export of a known scene instead (a corridor with LiDAR depth; for transforms, a depth-less COLMAP-like table top), with its truth.json, to test import-capture.
    #[arg(long, requires = "out")]
    pub capture: Option<super::choices::FormatChoice>,
    /// Folder the --capture export is written to (new or empty).
    #[arg(long, requires = "capture")]
    pub out: Option<PathBuf>,
}

/// `HEIGHT,RADIUS` in metres, each in (0, 10].
fn parse_orbit(text: &str) -> std::result::Result<(f64, f64), String> {
    let (h, r) = text.split_once(',').ok_or_else(|| format!("{text:?}: expected HEIGHT,RADIUS in metres, e.g. 0.4,0.6"))?;
    let number = |s: &str| match s.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v <= 10.0 => Ok(v),
        Ok(v) => Err(format!("{text:?}: {v} m is not in (0, 10]")),
        Err(e) => Err(format!("{text:?}: {e}")),
    };
    Ok((number(h)?, number(r)?))
}

/// `WIDTHxHEIGHT`, e.g. `1920x1440`.
pub(crate) fn parse_size(text: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = text.split_once(['x', '×']).ok_or_else(|| format!("{text:?}: expected WIDTHxHEIGHT, e.g. 1920x1440"))?;
    let number = |s: &str| s.trim().parse::<u32>().map_err(|e| format!("{text:?}: {e}"));
    Ok((number(w)?, number(h)?))
}

/// The whole command: the shoe (unless `scene_only`; said as soon as it is written), then
/// the scene; what it wrote.
pub fn command(opts: &MakeAssetsOptions) -> Result<String> {
    if let (Some(choice), Some(out)) = (opts.capture, &opts.out) {
        let format = choice
            .format()
            .context("make-assets --capture auto: name the format to write (scannerapp, record3d, stray, arkitscenes, transforms)")?;
        let path = capture::make(format, out, opts.frames, opts.size, Default::default())?;
        return Ok(format!(
            "wrote a synthetic {} capture ({} frames) to {}; its truth in {}",
            format.name(),
            opts.frames,
            path.display(),
            out.join("truth.json").display()
        ));
    }
    if !opts.scene_only {
        let tris = make_shoe(&opts.mesh_dir)?;
        println!("wrote the procedural shoe ({tris} triangles) to {}", opts.mesh_dir.display());
    }
    let name = match &opts.name {
        Some(n) => n.clone(),
        None => opts.scene_dir.file_name().and_then(|n| n.to_str()).context("scene_dir has no folder name")?.to_string(),
    };
    let (path, (width, height)) = match &opts.trajectory {
        Some(file) => {
            (CameraPath::Arkit { file, start: opts.start, step: opts.step, frames: opts.frames }, opts.size.unwrap_or((480, 640)))
        }
        None => match opts.orbit {
            Some((height, radius)) => (CameraPath::Orbit { frames: opts.frames, height, radius }, opts.size.unwrap_or((640, 480))),
            None => (CameraPath::Handheld { frames: opts.frames }, opts.size.unwrap_or((640, 480))),
        },
    };
    if width < 16 || height < 16 {
        bail!("make-assets --size {width}x{height}: frames must be at least 16×16");
    }
    let spec = SceneSpec { name, path, width, height, backend: Default::default() };
    let n = make_scene(&opts.scene_dir, &spec)?;
    Ok(format!("wrote scene {} ({n} frames, {width}×{height}) to {}", spec.name, opts.scene_dir.display()))
}

/// Renders the session's frames and writes `scene.json` + `frames/*.jpg` into `dir`.
pub(crate) fn make_scene(dir: &Path, spec: &SceneSpec) -> Result<usize> {
    let poses = match &spec.path {
        CameraPath::Handheld { frames } => handheld_path(*frames),
        CameraPath::Arkit { file, start, step, frames } => arkit_path(file, *start, *step, *frames)?,
        CameraPath::Orbit { frames, height, radius } => orbit_path(*frames, *height, *radius),
    };
    let (w, h) = (spec.width, spec.height);
    // A phone-like field of view (~63° across the long side), principal point a little off-centre.
    let f = 0.81 * w.max(h) as f64;
    let k = Intrinsics { fx: f, fy: f, cx: w as f64 * 0.5 + 1.7, cy: h as f64 * 0.5 - 1.3 };
    // The floor under the middle of the path.
    let mean_eye = poses.iter().map(|(_, m)| m.transform_point3(DVec3::ZERO)).sum::<DVec3>() / poses.len() as f64;
    let floor_centre = DVec3::new(mean_eye.x, FLOOR_Y, mean_eye.z);
    let records = render_frames(dir, spec, k, &poses, floor_centre)?;
    // ARKit reports a polygon that grows as the floor is seen; here a fixed irregular 12-gon.
    let boundary: Vec<[f64; 2]> = (0..12)
        .map(|j| {
            let a = j as f64 / 12.0 * std::f64::consts::TAU;
            let r = 1.7 + 0.25 * hash(j, 1, 9);
            [r * a.cos(), r * a.sin()]
        })
        .collect();
    let plane = PlaneRecord {
        id: "floor".into(),
        alignment: Alignment::Horizontal,
        world_from_plane: mat4_to_rows(&DMat4::from_translation(floor_centre)),
        center: [0.0; 3],
        extent: [3.9, 3.9],
        boundary,
        holes: vec![],
    };
    let source = match &spec.path {
        CameraPath::Handheld { .. } => "procedural: floor and camera path made by `arsynth make-assets`".to_string(),
        CameraPath::Orbit { height, radius, .. } => {
            format!(
                "procedural: floor made by `arsynth make-assets`, the camera once around a spot {height} m above it and {radius} m away"
            )
        }
        CameraPath::Arkit { file, .. } => format!(
            "frames rendered by arsynth along the ARKit trajectory {} (MIT, © 2019 Pyojin Kim, github.com/PyojinKim/ARKit-Data-Logger)",
            file.display()
        ),
    };
    let scene = SceneFile {
        format: SCENE_FORMAT.into(),
        name: spec.name.clone(),
        source,
        frames: records,
        planes: vec![plane],
        environment: None,
        orientation: None,
        obstacles: vec![],
    };
    let json = serde_json::to_vec_pretty(&scene)?;
    write_atomic(&dir.join(SCENE_FILE), &json)?;
    Ok(poses.len())
}

/// Renders the floor along the camera path into `dir/frames/`; the frames' records.
fn render_frames(dir: &Path, spec: &SceneSpec, k: Intrinsics, poses: &[(f64, DMat4)], floor_centre: DVec3) -> Result<Vec<FrameRecord>> {
    let frames_dir = dir.join("frames");
    std::fs::create_dir_all(&frames_dir).with_context(|| format!("creating {}", frames_dir.display()))?;
    let (w, h) = (spec.width, spec.height);
    let floor = floor_mesh(6.0, DVec3::new(floor_centre.x, 0.0, floor_centre.z));
    let mut renderer = Renderer::new(GpuContext::new(spec.backend)?, w, h, 4, 64, false)?;
    let handle = renderer.add_mesh(&floor, &floor.materials_drawn([None])).handle;
    let floor_pose = DMat4::from_translation(DVec3::new(0.0, FLOOR_Y, 0.0));
    // Above the floor's far edge: a plain wall.
    let wall: Vec<u8> = (0..w * h)
        .flat_map(|i| {
            let v = (i / w) as f32 / h as f32;
            let g = (200.0 - 30.0 * v) as u8;
            [g, g.saturating_sub(6), g.saturating_sub(16)]
        })
        .collect();
    let lighting_cfg = LightingConfig::default();
    let mut records = Vec::new();
    for (i, (t, pose)) in poses.iter().enumerate() {
        let light = light_at(*t);
        let out = renderer.render(&FrameRequest {
            intrinsics: k,
            world_from_camera: *pose,
            // The floor is the whole scene: nothing to cast a shadow.
            lighting: Lighting { shadows: false, ..lighting_for(&light, &lighting_cfg, None) },
            instances: &[DrawInstance { mesh: handle, variant: None, world_from_object: floor_pose, id: 1, material: Default::default() }],
            environment: None,
            shadow_catcher: None,
            lod_max_error_px: 0.0,
            holdouts: &[],
            composite: None,
        })?;
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        composite_covered(&out.color, &out.coverage, w as usize, &wall, &mut rgb);
        let name = crate::scene::frame_image_name(i, "jpg");
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
            .encode(&rgb, w, h, image::ExtendedColorType::Rgb8)
            .context("encoding a scene frame")?;
        write_atomic(&dir.join(&name), &jpeg)?;
        records.push(FrameRecord {
            image: name,
            timestamp: *t,
            intrinsics: k.to_matrix(),
            world_from_camera: mat4_to_rows(pose),
            light: Some(light),
        });
    }
    Ok(records)
}
