//! Real captures in (`arsynth import-capture`): AR sessions recorded with phone apps read by
//! format (`formats/`), their float32 poses cleaned (`poses`), up and scale found where the
//! capture lacks them (`gravity`), the free horizontal surfaces found in the depth or the
//! images (`planes/`), a light estimate per frame from the frame itself
//! (`lighting::from_frames`), the frames written without their location data (`frames`), and
//! the result written as a native scene, staged and moved into place whole, with a picture
//! of what was found (`picture`).
//!
//! None of these apps records ARKit's planes or light estimates, so they are estimated here;
//! a capture's location (GPS fields, EXIF tags) never reaches the scene.

pub(crate) mod formats;
mod frames;
mod gravity;
mod picture;
pub(crate) mod planes;
pub(crate) mod poses;

use crate::conventions::Intrinsics;
use anyhow::{bail, Context, Result};
use glam::{DMat4, DVec3};
use std::path::{Path, PathBuf};

pub(crate) use formats::Format;

/// Where a frame's image comes from.
#[derive(Clone, Debug)]
pub(crate) enum ImageSource {
    File(PathBuf),
    /// An entry of a zip archive (Record3D's `.r3d`).
    Zip {
        archive: PathBuf,
        entry: String,
    },
}

impl ImageSource {
    /// Its bytes; an image cut short is an error naming it (decoders would fill the missing
    /// part with grey).
    pub(crate) fn read(&self) -> Result<Vec<u8>> {
        let bytes = match self {
            ImageSource::File(p) => std::fs::read(p).with_context(|| format!("reading {}", p.display()))?,
            ImageSource::Zip { archive, entry } => formats::record3d::read_entry(archive, entry)?,
        };
        let (head, tail) = (&bytes[..bytes.len().min(12)], &bytes[bytes.len().saturating_sub(64)..]);
        if let Some(why) = crate::io::codec::why_truncated(head, tail, bytes.len() as u64) {
            bail!("{} is truncated: {why}", self.name());
        }
        Ok(bytes)
    }

    /// How messages name it.
    pub(crate) fn name(&self) -> String {
        match self {
            ImageSource::File(p) => p.display().to_string(),
            ImageSource::Zip { archive, entry } => format!("{}:{entry}", archive.display()),
        }
    }
}

/// Lens distortion as OpenCV (and COLMAP's OPENCV model) define it, in normalized camera
/// coordinates with y down: radial k1, k2, tangential p1, p2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
}

impl Distortion {
    /// Where the undistorted normalized point (x, y) is seen in the distorted image.
    pub(crate) fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    pub(crate) fn is_zero(&self) -> bool {
        [self.k1, self.k2, self.p1, self.p2].iter().all(|v| *v == 0.0)
    }
}

/// A frame's depth map, where the capture has one: where it is stored.
#[derive(Clone, Debug)]
pub(crate) enum DepthSource {
    /// A 16-bit PNG in millimetres (0 = no measurement), with its confidence PNG (0 low, 1
    /// medium, 2 high) where there is one.
    PngMm { depth: PathBuf, confidence: Option<PathBuf> },
    /// Record3D: LZFSE-compressed float32 metres (and uint8 confidence) in the `.r3d` zip.
    Record3d { archive: PathBuf, depth: String, confidence: Option<String>, size: (u32, u32) },
}

/// A depth map read back: metres per pixel (0 = none) and confidence (2 = high).
pub(crate) struct DepthMap {
    pub width: u32,
    pub height: u32,
    pub metres: Vec<f32>,
    pub confidence: Vec<u8>,
}

/// One frame of a capture, in the capture's own world (metres and gravity only where
/// [`Capture::arkit_world`]), camera axes ARKit's (x right, y up, looking along −z).
#[derive(Clone, Debug)]
pub(crate) struct CaptureFrame {
    /// `None`: the capture has this frame's pose and depth but no image (the 3D Scanner App
    /// keeps a JPEG for only some frames); its depth still helps find the planes.
    pub image: Option<ImageSource>,
    /// Seconds.
    pub timestamp: f64,
    /// The image's size and K in its pixels.
    pub size: (u32, u32),
    pub k: Intrinsics,
    pub distortion: Option<Distortion>,
    /// Exact rigid `world_from_camera` (cleaned by `poses::clean`).
    pub world_from_camera: DMat4,
    pub depth: Option<DepthSource>,
    /// Exposure time, seconds, where the capture records it.
    pub exposure_s: Option<f64>,
}

/// A capture as its reader found it.
pub(crate) struct Capture {
    pub format: Format,
    /// In time order.
    pub frames: Vec<CaptureFrame>,
    /// The world is ARKit's: metres, +y against gravity. Otherwise (COLMAP) neither is known.
    pub arkit_world: bool,
    /// A point cloud of the scene in the capture's world, where it comes with one (or one
    /// was triangulated from its frames).
    pub points: Option<Vec<DVec3>>,
    /// For triangulated points: the two frames that saw each (indices into `frames`).
    pub seen_from: Option<Vec<[usize; 2]>>,
    /// What the reader dropped or ignored, and why.
    pub notes: Vec<String>,
    /// What the scene's `source` says of it (never where it was made).
    pub source: String,
    /// Where frames decoded for the import live while it runs (Stray Scanner's video), so
    /// that nothing is written into the capture.
    pub scratch: Option<tempfile::TempDir>,
}

impl Capture {
    /// The frames that have an image.
    pub(crate) fn imaged(&self) -> impl Iterator<Item = &CaptureFrame> {
        self.frames.iter().filter(|f| f.image.is_some())
    }

    /// Every frame the same image size, or an error naming two that differ.
    pub(crate) fn check_sizes(&self) -> Result<(u32, u32)> {
        let mut imaged = self.imaged();
        let Some(first) = imaged.next() else {
            bail!("the capture has no frame with an image");
        };
        if let Some(other) = imaged.find(|f| f.size != first.size) {
            bail!(
                "frames of different sizes: {} is {}×{} but {} is {}×{}; a scene's frames share one size",
                first.image.as_ref().map(ImageSource::name).unwrap_or_default(),
                first.size.0,
                first.size.1,
                other.image.as_ref().map(ImageSource::name).unwrap_or_default(),
                other.size.0,
                other.size.1
            );
        }
        Ok(first.size)
    }

    /// Every pose and point taken into a new world: `metric_from_capture` is a similarity
    /// (rotation, uniform scale, translation); poses stay rigid (the scale goes into their
    /// positions).
    pub(crate) fn transform(&mut self, rotation: glam::DMat3, scale: f64, origin: DVec3) {
        let map = |p: DVec3| rotation * ((p - origin) * scale);
        for f in &mut self.frames {
            let r = rotation * glam::DMat3::from_mat4(f.world_from_camera);
            let t = map(f.world_from_camera.w_axis.truncate());
            f.world_from_camera = DMat4::from_cols(r.x_axis.extend(0.0), r.y_axis.extend(0.0), r.z_axis.extend(0.0), t.extend(1.0));
        }
        if let Some(points) = &mut self.points {
            for p in points.iter_mut() {
                *p = map(*p);
            }
        }
    }
}

/// `arsynth import-capture`'s choices.
#[derive(Clone, Debug)]
pub(crate) struct ImportOptions {
    pub path: PathBuf,
    pub out: PathBuf,
    pub format: Option<Format>,
    pub every: usize,
    pub size: Option<(u32, u32)>,
    pub metres_per_unit: Option<f64>,
    pub camera_height: Option<f64>,
    pub name: Option<String>,
    pub overwrite: bool,
    pub progress: bool,
}

/// What an import found and wrote.
pub(crate) struct ImportReport {
    pub format: Format,
    pub frames: usize,
    pub frames_in_capture: usize,
    pub size: (u32, u32),
    pub planes: Vec<planes::FoundPlane>,
    /// Lowest and highest ambient intensity (lm) and colour temperature (K) estimated.
    pub intensity: (f64, f64),
    pub temperature: (f64, f64),
    /// How up and scale were found.
    pub world: String,
    pub dropped: Vec<String>,
    pub picture: PathBuf,
    pub out: PathBuf,
}

/// The scene's name: `--name`, else the output folder's.
fn scene_name(opts: &ImportOptions) -> Result<String> {
    match &opts.name {
        Some(n) => Ok(n.clone()),
        None => Ok(opts
            .out
            .file_name()
            .and_then(|n| n.to_str())
            .context("--out has no folder name to name the scene by; pass --name")?
            .to_string()),
    }
}

/// Refuses an output folder that exists unless `overwrite`, before any work.
fn check_out(opts: &ImportOptions) -> Result<()> {
    if opts.out.exists() && !opts.overwrite {
        bail!("{} already exists; pass --overwrite to replace it", opts.out.display());
    }
    if opts.every == 0 {
        bail!("--every must be at least 1");
    }
    if let Some((w, h)) = opts.size {
        if w < 16 || h < 16 {
            bail!("--size {w}x{h}: frames must be at least 16×16");
        }
    }
    if opts.metres_per_unit.is_some() && opts.camera_height.is_some() {
        bail!("give --metres-per-unit or --camera-height, not both: each sets the scale");
    }
    for (flag, v) in [("--metres-per-unit", opts.metres_per_unit), ("--camera-height", opts.camera_height)] {
        if let Some(v) = v.filter(|v| !(v.is_finite() && *v > 0.0)) {
            bail!("{flag} {v}: must be a positive number");
        }
    }
    Ok(())
}

/// Reads the capture, finds its world, planes and lights, and writes the scene into
/// `opts.out` (staged beside it, moved into place whole).
pub(crate) fn import(opts: &ImportOptions) -> Result<ImportReport> {
    check_out(opts)?;
    let name = scene_name(opts)?;
    let format = match opts.format {
        Some(f) => f,
        None => formats::detect(&opts.path)?,
    };
    let mut capture =
        formats::read(format, &opts.path).with_context(|| format!("reading the {} capture {}", format.name(), opts.path.display()))?;
    let size = capture.check_sizes()?;
    let frames_in_capture = capture.imaged().count();
    let world = gravity::settle(&mut capture, opts)?;
    let found = planes::find(&capture, opts.progress)?;
    let parent = opts.out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let staging = tempfile::Builder::new()
        .prefix(&format!(".{name}-import-"))
        .tempdir_in(parent)
        .with_context(|| format!("creating a staging folder in {}", parent.display()))?;
    let written = frames::write(&capture, opts, staging.path())?;
    // The decoded video's frames are written: their scratch folder goes.
    drop(capture.scratch.take());
    let scene = frames::scene_file(&name, &capture, &written, &found);
    let json = serde_json::to_vec_pretty(&scene).context("serializing the scene")?;
    crate::io::fs::write_atomic(&staging.path().join(crate::scene::SCENE_FILE), &json)?;
    // The scene must load as `generate` will load it.
    crate::scene::Scene::load(staging.path()).context("the imported scene does not load back")?;
    let picture_name = format!("{name}.import.png");
    picture::write(&staging.path().join(&picture_name), staging.path(), &scene, &found.planes)?;
    move_into_place(staging, &opts.out, opts.overwrite)?;
    let lights: Vec<_> = written.iter().map(|w| &w.light).collect();
    let range = |f: &dyn Fn(&crate::scene::LightEstimate) -> f64| {
        lights.iter().map(|l| f(l)).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)))
    };
    let mut dropped = capture.notes;
    dropped.extend(found.notes);
    Ok(ImportReport {
        format,
        frames: written.len(),
        frames_in_capture,
        size: opts.size.unwrap_or(size),
        planes: found.planes,
        intensity: range(&|l| l.ambient_intensity),
        temperature: range(&|l| l.ambient_color_temperature),
        world,
        dropped,
        picture: opts.out.join(picture_name),
        out: opts.out.clone(),
    })
}

/// Moves the staged scene to `out`, the folder there (with `overwrite`) moved aside first
/// and removed once the new one is in place.
fn move_into_place(staging: tempfile::TempDir, out: &Path, overwrite: bool) -> Result<()> {
    let staged = staging.keep();
    let aside = staged.with_extension("replaced");
    let had_old = out.exists();
    if had_old {
        debug_assert!(overwrite);
        std::fs::rename(out, &aside).with_context(|| format!("moving {} aside", out.display()))?;
    }
    if let Err(e) = std::fs::rename(&staged, out) {
        if had_old {
            let _ = std::fs::rename(&aside, out);
        }
        let _ = std::fs::remove_dir_all(&staged);
        return Err(e).with_context(|| format!("moving the imported scene to {}", out.display()));
    }
    if had_old {
        std::fs::remove_dir_all(&aside).with_context(|| format!("removing the earlier scene {}", aside.display()))?;
    }
    Ok(())
}
