//! Import of an Objectron AR session (`geometry.pbdata` + the video's frames extracted to a
//! folder) as a native scene. Record `i` of the stream belongs to the `i`-th image of the
//! folder in order (by number when every name is a number, as ffmpeg writes them, else by name).
//!
//! Objectron stores video turned relative to the sensor's landscape intrinsics; the turn is
//! found from the image size against `image_resolution_*` and, when the image is portrait,
//! from gravity (the stored camera's up axis should point up in the world).

use super::{
    Alignment, DirectionalLight, FrameRecord, LightEstimate, Orientation, PlaneRecord, Scene, SceneFile, SCENE_FILE, SCENE_FORMAT,
};
use crate::conventions::{is_rigid, mat4_from_rows, mat4_to_rows, orthonormalized, ImageRotation, Intrinsics};
use crate::formats::objectron::{ArCamera, ArFrame, ArLightEstimate, ArPlaneAnchor, PlaneAlignment};
use crate::formats::pbdata::read_pbdata;
use anyhow::{bail, Context, Result};
use glam::{DMat4, DVec3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub(crate) struct ImportOptions {
    pub geometry: PathBuf,
    pub frames: PathBuf,
    pub out: PathBuf,
    /// Scene name; default: the output folder's name.
    pub name: Option<String>,
    /// Keep records whose index is a multiple of this.
    pub every: usize,
    /// `None`: detect from the image size and gravity.
    pub rotation: Option<ImageRotation>,
}

#[derive(Debug)]
pub(crate) struct ImportReport {
    pub records: usize,
    pub frames: usize,
    pub rotation: ImageRotation,
    /// Stored-image pixels per sensor pixel.
    pub scale: f64,
    pub width: u32,
    pub height: u32,
    pub horizontal_planes: usize,
    pub planes: usize,
    pub warnings: Vec<String>,
}

/// A record whose camera is usable, in sensor terms.
struct SensorFrame {
    record: usize,
    timestamp: f64,
    world_from_sensor: DMat4,
    k: Intrinsics,
    resolution: (f64, f64),
    light: Option<LightEstimate>,
}

const IMAGE_EXTENSIONS: [&str; 3] = ["jpg", "jpeg", "png"];

pub(crate) fn import(opts: &ImportOptions) -> Result<ImportReport> {
    if opts.every == 0 {
        bail!("--every must be at least 1");
    }
    let stream = read_pbdata(&opts.geometry)?;
    let geometry = opts.geometry.display().to_string();
    let mut warnings: Vec<String> = stream.warnings.iter().map(|w| format!("{geometry}: {w}")).collect();
    let images = frame_images(&opts.frames)?;
    let (img_w, img_h) = image::image_dimensions(&images[0]).with_context(|| format!("reading frame image {}", images[0].display()))?;
    if img_w == 0 || img_h == 0 {
        bail!("frame image {} has zero size", images[0].display());
    }
    let usable = usable_frames(&stream.frames, images.len(), opts, &geometry, &mut warnings)?;
    let turn = image_turn(&usable, opts, &geometry, (img_w, img_h))?;
    let planes = final_planes(&stream.frames, &mut warnings, &geometry);
    let horizontal = planes.iter().filter(|p| p.alignment == Alignment::Horizontal).count();
    if horizontal == 0 {
        bail!("{geometry}: no horizontal plane anchor in any frame; objects need a horizontal plane to stand on (scan the floor or table until ARKit detects it)");
    }
    let out = &opts.out;
    let name =
        opts.name.clone().or_else(|| out.file_name().and_then(|n| n.to_str()).map(str::to_string)).unwrap_or_else(|| "objectron".into());
    let (rotation, sx) = (turn.rotation, turn.scale.0);
    let scene = SceneFile {
        format: SCENE_FORMAT.into(),
        name,
        source: format!(
            "imported by arsynth import-objectron from {geometry} and the frames in {} (images turned {rotation:?} from the sensor, scaled ×{sx:.4}, every {} record)",
            opts.frames.display(),
            opts.every
        ),
        frames: copy_frames(&usable, &images, opts, &turn)?,
        planes: planes.clone(),
        environment: None,
        // ARKit's sensor image is landscape: a capture whose images are turned was portrait.
        orientation: Some(if rotation == ImageRotation::None { Orientation::Landscape } else { Orientation::Portrait }),
        obstacles: vec![],
    };
    let json = serde_json::to_vec_pretty(&scene).context("serializing the scene")?;
    crate::io::fs::write_atomic(&out.join(SCENE_FILE), &json)?;
    // Everything the generator will rely on, checked now; a scene that fails is not left behind.
    let loaded = match Scene::load(out) {
        Ok(s) => s,
        Err(e) => {
            let _ = std::fs::remove_file(out.join(SCENE_FILE));
            return Err(e);
        }
    };
    Ok(ImportReport {
        records: stream.frames.len(),
        frames: loaded.frames.len(),
        rotation,
        scale: sx,
        width: loaded.width,
        height: loaded.height,
        horizontal_planes: horizontal,
        planes: planes.len(),
        warnings,
    })
}

/// The records with a usable camera and an image (record `i` goes with image `i`).
fn usable_frames(
    frames: &[Option<ArFrame>],
    images: usize,
    opts: &ImportOptions,
    geometry: &str,
    warnings: &mut Vec<String>,
) -> Result<Vec<SensorFrame>> {
    let mut usable = Vec::new();
    for (record, frame) in frames.iter().enumerate() {
        let Some(frame) = frame else { continue };
        match sensor_frame(record, frame) {
            Ok(Some(f)) => usable.push(f),
            Ok(None) => warnings.push(format!("{geometry}: frame {record}: no camera; skipped")),
            Err(e) => warnings.push(format!("{geometry}: frame {record}: {e:#}; skipped")),
        }
    }
    let records = frames.len();
    if images < records {
        warnings.push(format!(
            "{}: {images} images but {geometry} has {records} records: frames {images}..{} have no image and are dropped",
            opts.frames.display(),
            records - 1
        ));
        usable.retain(|f| f.record < images);
    } else if images > records {
        warnings.push(format!(
            "{}: {images} images but only {records} records: the last {} images are not used",
            opts.frames.display(),
            images - records
        ));
    }
    if usable.is_empty() {
        bail!("{geometry}: no frame has a usable camera and an image ({})", warnings.join("; "));
    }
    Ok(usable)
}

/// How the stored frames relate to the sensor's image.
struct ImageTurn {
    rotation: ImageRotation,
    /// The sensor's image size (one per session).
    resolution: (f64, f64),
    /// Stored-image pixels per (turned) sensor pixel, x and y.
    scale: (f64, f64),
}

/// The sensor's resolution, the turn of the stored images (given or detected) and their scale.
fn image_turn(usable: &[SensorFrame], opts: &ImportOptions, geometry: &str, (img_w, img_h): (u32, u32)) -> Result<ImageTurn> {
    let resolution = usable[0].resolution;
    if let Some(f) = usable.iter().find(|f| f.resolution != resolution) {
        bail!(
            "{geometry}: frame {} reports image resolution {:?}, frame {} {:?}; one session has one resolution",
            f.record,
            f.resolution,
            usable[0].record,
            resolution
        );
    }
    let rotation = match opts.rotation {
        Some(r) => r,
        None => detect_rotation(usable, resolution, (img_w as f64, img_h as f64))
            .with_context(|| format!("frame images in {} are {img_w}×{img_h}", opts.frames.display()))?,
    };
    let (stored_w, stored_h) = rotation.stored_size(resolution.0, resolution.1);
    let (sx, sy) = (img_w as f64 / stored_w, img_h as f64 / stored_h);
    if (sx / sy - 1.0).abs() > 0.01 {
        bail!(
            "frame images are {img_w}×{img_h}, the camera's {}×{} turned {rotation:?} is {stored_w}×{stored_h}: the aspect ratios differ",
            resolution.0,
            resolution.1
        );
    }
    Ok(ImageTurn { rotation, resolution, scale: (sx, sy) })
}

/// Copies every `every`-th usable frame's image into `out/frames/`; their records, with K
/// and the pose turned and scaled to the stored image.
fn copy_frames(usable: &[SensorFrame], images: &[PathBuf], opts: &ImportOptions, turn: &ImageTurn) -> Result<Vec<FrameRecord>> {
    let out = &opts.out;
    let frames_dir = out.join("frames");
    std::fs::create_dir_all(&frames_dir).with_context(|| format!("creating {}", frames_dir.display()))?;
    let (resolution, (sx, sy)) = (turn.resolution, turn.scale);
    let mut records = Vec::new();
    let t0 = usable[0].timestamp;
    for f in usable.iter().filter(|f| f.record % opts.every == 0) {
        let src = &images[f.record];
        let ext = src.extension().and_then(|e| e.to_str()).unwrap_or("jpg").to_ascii_lowercase();
        let name = super::frame_image_name(f.record, &ext);
        std::fs::copy(src, out.join(&name)).with_context(|| format!("copying {} to {}", src.display(), out.join(&name).display()))?;
        let k = turn.rotation.stored_intrinsics(&f.k, resolution.0, resolution.1);
        // Scaling the image scales focal lengths and the principal point (pixel-edge origin).
        let k = Intrinsics { fx: k.fx * sx, fy: k.fy * sy, cx: k.cx * sx, cy: k.cy * sy };
        records.push(FrameRecord {
            image: name,
            timestamp: f.timestamp - t0,
            intrinsics: k.to_matrix(),
            world_from_camera: mat4_to_rows(&(f.world_from_sensor * turn.rotation.sensor_from_stored())),
            light: f.light.clone(),
        });
    }
    Ok(records)
}

fn frame_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("reading the frames folder {}", dir.display()))?;
    let mut images = Vec::new();
    for e in entries {
        let path = e.with_context(|| format!("reading the frames folder {}", dir.display()))?.path();
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        if path.is_file() && ext.is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.as_str())) {
            images.push(path);
        }
    }
    if images.is_empty() {
        bail!("the frames folder {} holds no .jpg or .png images (extract them with ffmpeg, see README)", dir.display());
    }
    // ffmpeg's %d names (1.jpg, 2.jpg, …, 10.jpg) sort by number, other names by name.
    let number = |p: &PathBuf| p.file_stem().and_then(|s| s.to_str()).and_then(|s| s.parse::<u64>().ok());
    if images.iter().all(|p| number(p).is_some()) {
        images.sort_by_key(number);
    } else {
        images.sort();
    }
    Ok(images)
}

fn finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn mat4_row_major(v: &[f32]) -> DMat4 {
    let rows: [[f64; 4]; 4] = std::array::from_fn(|r| std::array::from_fn(|c| v[r * 4 + c] as f64));
    mat4_from_rows(&rows)
}

/// `Ok(None)`: the record has no camera.
fn sensor_frame(record: usize, frame: &ArFrame) -> Result<Option<SensorFrame>> {
    let Some(cam) = &frame.camera else { return Ok(None) };
    let (transform, k, resolution) = camera_parts(cam)?;
    let light = match &frame.light_estimate {
        Some(l) => Some(light_estimate(l)?),
        None => None,
    };
    Ok(Some(SensorFrame {
        record,
        timestamp: frame.timestamp.filter(|t| t.is_finite()).context("timestamp missing or not finite")?,
        world_from_sensor: transform,
        k,
        resolution,
        light,
    }))
}

fn camera_parts(cam: &ArCamera) -> Result<(DMat4, Intrinsics, (f64, f64))> {
    if cam.transform.len() != 16 || !finite(&cam.transform) {
        bail!("camera transform has {} values (16 finite expected)", cam.transform.len());
    }
    let m = mat4_row_major(&cam.transform);
    if !is_rigid(&m) {
        bail!("camera transform is not a rigid transform (scale, shear or a bad last row)");
    }
    if cam.intrinsics.len() != 9 || !finite(&cam.intrinsics) {
        bail!("camera intrinsics have {} values (9 finite expected)", cam.intrinsics.len());
    }
    let i = &cam.intrinsics;
    let k = Intrinsics { fx: i[0] as f64, fy: i[4] as f64, cx: i[2] as f64, cy: i[5] as f64 };
    if !k.is_valid() {
        bail!("camera intrinsics {i:?} have a non-positive focal length");
    }
    let (w, h) = (cam.image_resolution_width.unwrap_or(0), cam.image_resolution_height.unwrap_or(0));
    if w <= 0 || h <= 0 {
        bail!("camera image_resolution {w}×{h} is missing or not positive");
    }
    Ok((orthonormalized(&m), k, (w as f64, h as f64)))
}

/// ARKit stores 27 SH coefficients channel by channel (9 red, 9 green, 9 blue); native scenes
/// hold them coefficient by coefficient (9 RGB triples).
pub(crate) fn sh_from_channel_major(c: &[f32]) -> Vec<f64> {
    (0..9).flat_map(|k| (0..3).map(move |ch| c[ch * 9 + k] as f64)).collect()
}

fn light_estimate(l: &ArLightEstimate) -> Result<LightEstimate> {
    let sh = &l.spherical_harmonics_coefficients;
    let spherical_harmonics = match sh.len() {
        0 => None,
        27 if finite(sh) => Some(sh_from_channel_major(sh)),
        n => bail!("light estimate has {n} spherical-harmonics values (27 finite expected)"),
    };
    let primary_light = match (&l.primary_light_direction, l.primary_light_intensity) {
        (Some(d), Some(intensity)) => Some(DirectionalLight { direction: d.to_array(), intensity: intensity as f64 }),
        _ => None,
    };
    let estimate = LightEstimate {
        ambient_intensity: l.ambient_intensity.unwrap_or(1000.0),
        ambient_color_temperature: l.ambient_color_temperature.unwrap_or(6500.0),
        spherical_harmonics,
        primary_light,
    };
    super::validate_light(&estimate)?;
    Ok(estimate)
}

/// Picks the quarter turn that makes the stored camera's up axis point up in the world
/// (on average), when the images are the sensor's size turned.
fn detect_rotation(frames: &[SensorFrame], (w, h): (f64, f64), (iw, ih): (f64, f64)) -> Result<ImageRotation> {
    let same = ((iw / ih) / (w / h) - 1.0).abs() < 0.01;
    let turned = ((iw / ih) / (h / w) - 1.0).abs() < 0.01;
    if same && !turned {
        return Ok(ImageRotation::None);
    }
    if !turned {
        bail!("the camera reports {w}×{h} images: neither the same aspect ratio nor turned a quarter");
    }
    if same {
        // Square images: no way to tell from the size.
        return Ok(ImageRotation::None);
    }
    let up = |r: ImageRotation| -> f64 {
        frames.iter().map(|f| (f.world_from_sensor * r.sensor_from_stored()).transform_vector3(DVec3::Y).y).sum()
    };
    Ok(if up(ImageRotation::Clockwise) >= up(ImageRotation::Counterclockwise) {
        ImageRotation::Clockwise
    } else {
        ImageRotation::Counterclockwise
    })
}

/// The last reported state of each plane anchor (ARKit refines anchors as it sees more).
fn final_planes(frames: &[Option<ArFrame>], warnings: &mut Vec<String>, geometry: &str) -> Vec<PlaneRecord> {
    let mut latest: BTreeMap<String, (usize, &ArPlaneAnchor)> = BTreeMap::new();
    let mut order = Vec::new();
    for (record, frame) in frames.iter().enumerate() {
        let Some(frame) = frame else { continue };
        for (j, a) in frame.plane_anchor.iter().enumerate() {
            let id = a.identifier.clone().unwrap_or_else(|| format!("plane-{j}"));
            if !latest.contains_key(&id) {
                order.push(id.clone());
            }
            latest.insert(id, (record, a));
        }
    }
    let mut planes = Vec::new();
    for id in order {
        let (record, a) = latest[&id];
        match plane_record(&id, a) {
            Ok(Some(p)) => planes.push(p),
            Ok(None) => {}
            Err(e) => warnings.push(format!("{geometry}: frame {record}: plane {id:?}: {e:#}; not used")),
        }
    }
    planes
}

fn plane_record(id: &str, a: &ArPlaneAnchor) -> Result<Option<PlaneRecord>> {
    let alignment = match PlaneAlignment::try_from(a.alignment.unwrap_or(0)) {
        Ok(PlaneAlignment::Horizontal) => Alignment::Horizontal,
        Ok(PlaneAlignment::Vertical) => Alignment::Vertical,
        _ => return Ok(None),
    };
    if a.transform.len() != 16 || !finite(&a.transform) {
        bail!("transform has {} values (16 finite expected)", a.transform.len());
    }
    let m = mat4_row_major(&a.transform);
    if !is_rigid(&m) {
        bail!("transform is not rigid");
    }
    let center = a.center.as_ref().map(|c| c.to_array()).unwrap_or([0.0; 3]);
    let extent = a.extent.as_ref().map(|e| e.to_array()).context("no extent")?;
    let boundary: Vec<[f64; 2]> = a
        .geometry
        .as_ref()
        .map(|g| {
            g.boundary_vertices
                .iter()
                .map(|v| {
                    let p = v.to_array();
                    [p[0], p[2]]
                })
                .collect()
        })
        .unwrap_or_default();
    let record = PlaneRecord {
        id: id.to_string(),
        alignment,
        world_from_plane: mat4_to_rows(&m),
        center,
        extent: [extent[0], extent[2]],
        boundary,
        holes: vec![],
    };
    super::resolve_plane(&record)?;
    Ok(Some(record))
}
