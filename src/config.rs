//! The generation config (TOML). Every field has a default, so an empty file (or none)
//! runs the bundled procedural scene and shoe. README.md documents each field.

use crate::conventions::{Axis, MAX_OBJECTS_PER_FRAME};
use crate::io::fs::absolute_path;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// Master seed of every random choice.
    pub seed: u64,
    /// Dataset folder.
    pub out: PathBuf,
    /// Encoder threads; 0 = all cores. Outputs do not depend on it, so the manifest leaves it out.
    #[serde(skip_serializing)]
    pub threads: usize,
    pub scenes: Vec<SceneEntry>,
    pub meshes: Vec<MeshEntry>,
    pub sequences: SequenceConfig,
    pub placement: PlacementConfig,
    pub lighting: LightingConfig,
    pub camera: CameraConfig,
    pub materials: MaterialConfig,
    pub render: RenderConfig,
    pub output: OutputConfig,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneEntry {
    /// Folder holding scene.json.
    pub path: PathBuf,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshEntry {
    /// A .gltf, .glb or .obj file; or a folder (every mesh file below it); or a glob
    /// (`gso/*/meshes/model.obj`). Each mesh a folder or glob matches gets this entry's
    /// settings and weight.
    pub path: PathBuf,
    /// Relative frequency of each mesh it names among all the meshes.
    #[serde(default = "one")]
    pub weight: f64,
    /// Canonical-frame settings (up, front, length_m, scale, category) that win over a sidecar.
    #[serde(flatten)]
    pub overrides: MeshOverrides,
}

fn one() -> f64 {
    1.0
}

/// `render.lod_max_error_px` by default: a quarter of a pixel, below what the mask's and the
/// coverage's sampling resolve.
pub const DEFAULT_LOD_MAX_ERROR_PX: f32 = 0.25;
/// Past a few pixels a level of detail would visibly change the shape.
const MAX_LOD_ERROR_PX: f32 = 4.0;
/// The file extensions a mesh may have.
pub const MESH_EXTENSIONS: [&str; 3] = ["obj", "gltf", "glb"];

fn is_mesh_file(path: &std::path::Path) -> bool {
    path.is_file() && path.extension().and_then(|e| e.to_str()).is_some_and(|e| MESH_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

impl MeshEntry {
    /// The mesh files this entry names, in sorted order: the file itself, every mesh file
    /// below a folder, or every mesh file a glob matches. An entry that names none is an error.
    pub fn files(&self) -> Result<Vec<PathBuf>> {
        let text = self.path.to_string_lossy();
        // A path that exists is taken as it is, even with glob characters in its name.
        let found: Vec<PathBuf> = if !self.path.exists() && crate::io::fs::is_glob(&text) {
            let paths = glob::glob(&text).with_context(|| format!("[[meshes]] path {text:?} is not a valid glob"))?;
            let mut found = Vec::new();
            for p in paths {
                let p = p.with_context(|| format!("[[meshes]] glob {text:?}"))?;
                if is_mesh_file(&p) {
                    found.push(p);
                }
            }
            found
        } else if self.path.is_dir() {
            crate::io::fs::files_below(&self.path, is_mesh_file)?
        } else {
            return Ok(vec![self.path.clone()]);
        };
        let mut found = found;
        found.sort();
        if found.is_empty() {
            let what = if self.path.is_dir() { "folder" } else { "glob" };
            bail!("[[meshes]] {what} {text:?} names no mesh file (.obj, .gltf or .glb)");
        }
        Ok(found)
    }
}

/// Per-mesh canonical-frame settings; every field optional. The same fields make a mesh's
/// sidecar file (`<stem>.arsynth.toml`) and its inline `[[meshes]]` overrides.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshOverrides {
    /// Source axis pointing up (out of the sole).
    pub up: Option<Axis>,
    /// Source axis pointing to the front (the toe).
    pub front: Option<Axis>,
    /// Real length along the front axis in metres (rescales the mesh).
    pub length_m: Option<f64>,
    /// Multiplier from source units to metres (ignored when `length_m` is set).
    pub scale: Option<f64>,
    pub category: Option<String>,
    /// `up` wins even where it contradicts the source's convention (glTF's +y, GSO's +z).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub override_source: Option<bool>,
}

impl MeshOverrides {
    /// These settings, each missing one taken from `other`.
    pub fn or(&self, other: Option<&MeshOverrides>) -> MeshOverrides {
        let o = other.cloned().unwrap_or_default();
        MeshOverrides {
            up: self.up.or(o.up),
            front: self.front.or(o.front),
            length_m: self.length_m.or(o.length_m),
            scale: self.scale.or(o.scale),
            category: self.category.clone().or(o.category),
            override_source: self.override_source.or(o.override_source),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SequenceConfig {
    /// Sequences generated from each scene (each with its own object placement).
    pub per_scene: usize,
    /// Frames per sequence; 0 = every (strided) frame of the scene.
    pub frames: usize,
    /// Take every `stride`-th frame of the scene.
    pub stride: usize,
    /// Objects per sequence, inclusive range.
    pub objects: [usize; 2],
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SizeSource {
    /// Metric size as the mesh (after its canonical scale) says.
    Mesh,
    /// Length drawn per instance from the category prior (shoes 0.22–0.32 m).
    Prior,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlacementConfig {
    /// Each object must be in view (box centre inside the image) in at least this share of its sequence's frames.
    pub min_visible_fraction: f64,
    /// Gap kept between object footprints and to the plane's boundary, metres.
    pub margin_m: f64,
    /// Tries per object before giving up on it.
    pub max_attempts: usize,
    pub size: SizeSource,
    /// Placement targets are cast through this central share of the image.
    pub target_region: f64,
    /// How objects lie on their plane: shares of upright and resting poses.
    pub poses: PoseShares,
}

/// Relative shares of the two ways an object is put on its plane (e.g. 0.8 and 0.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseShares {
    /// Standing on its sole (the canonical −y down) with a random yaw.
    pub upright: f64,
    /// Lying as a dropped object comes to rest: a stable face of its convex hull, drawn by its
    /// quasi-static probability, then a random yaw (on its side, upside down, leaning).
    pub resting: f64,
}

impl Default for PoseShares {
    fn default() -> Self {
        PoseShares { upright: 1.0, resting: 0.0 }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LightingConfig {
    /// World direction of the directional light when a frame's estimate has no primary light.
    pub default_direction: [f64; 3],
    /// Ambient radiance at a neutral estimate (1000 lm, 6500 K).
    pub ambient: f64,
    /// Directional irradiance at a neutral estimate.
    pub directional: f64,
    /// Equirectangular HDR environment (EXR): reflections, and the lights of frames whose
    /// estimate has no SH. Wins over a scene's own `environment`.
    pub environment: Option<PathBuf>,
    /// Use an environment map at all (the config's or the scene's).
    pub use_environment: bool,
    /// Turns the environment about +y (degrees).
    pub environment_rotation_deg: f64,
    /// Multiplies the environment after its normalization to the neutral brightness.
    pub environment_exposure: f64,
    /// Light frames from their estimate's spherical harmonics when they have them.
    pub use_estimate_sh: bool,
    /// Multiplies the estimate's SH (their units depend on the AR framework).
    pub estimate_sh_scale: f64,
    pub shadows: ShadowConfig,
    pub contact_shadow: ContactShadowConfig,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowConfig {
    /// Shadow map for the directional light: objects shadow each other and the plane.
    pub enabled: bool,
    /// Shadow-map side, texels.
    pub map_size: u32,
    /// 0–1: how much of the directional light a shadow takes away on the plane.
    pub strength: f64,
    /// Spacing of the 2×2 filter taps in texels (soft edges; each tap is itself bilinear).
    pub softness: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactShadowConfig {
    /// Ambient occlusion on the plane around each object's footprint.
    pub enabled: bool,
    /// 0–1: ambient light taken away right at the footprint.
    pub strength: f64,
    /// Falloff distance as a share of the footprint's shorter side.
    pub radius: f64,
}

/// Camera effects matched to each background frame. They change RGB only, never a label.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Master switch: off leaves the rendered objects exactly as shaded.
    pub enabled: bool,
    /// Exposure jitter of the objects, EV range (uniform).
    pub exposure_ev: [f64; 2],
    /// Share of the light's colour cast the camera's white balance removes (uniform range;
    /// for frames lit by a colour temperature, not by SH or an environment).
    pub white_balance: [f64; 2],
    /// Sensor noise on object pixels, as a multiple of the frame's own noise level.
    pub noise: f64,
    /// Exposure time, seconds (uniform range): motion blur from the camera's motion.
    pub shutter_s: [f64; 2],
    /// Gaussian defocus blur of the objects, σ in pixels (uniform range).
    pub defocus_px: [f64; 2],
    /// Encode the RGB JPEG at the background frame's own JPEG quality (estimated from its
    /// quantization table) instead of `output.jpeg_quality`.
    pub match_jpeg: bool,
}

/// Bounded random material changes, per object (constant through its sequence).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaterialConfig {
    /// Per-channel base-colour factor in [1 − t, 1 + t].
    pub tint: f64,
    /// Roughness multiplier range.
    pub roughness_scale: [f64; 2],
    /// Specular (F0) multiplier range.
    pub specular_scale: [f64; 2],
}

impl Default for ShadowConfig {
    fn default() -> Self {
        ShadowConfig { enabled: true, map_size: 1024, strength: 0.85, softness: 2.0 }
    }
}

impl Default for ContactShadowConfig {
    fn default() -> Self {
        ContactShadowConfig { enabled: true, strength: 0.6, radius: 0.35 }
    }
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            enabled: true,
            exposure_ev: [-0.3, 0.3],
            white_balance: [0.5, 0.9],
            noise: 1.0,
            shutter_s: [1.0 / 120.0, 1.0 / 40.0],
            defocus_px: [0.0, 0.8],
            match_jpeg: true,
        }
    }
}

impl Default for MaterialConfig {
    fn default() -> Self {
        MaterialConfig { tint: 0.08, roughness_scale: [0.85, 1.15], specular_scale: [0.8, 1.2] }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Colour samples per pixel (1 or 4); labels are always one sample at the pixel centre.
    pub msaa: u32,
    pub backend: BackendChoice,
    /// Level of detail: each object is drawn with the coarsest simplified copy of its mesh
    /// whose geometric error, projected, stays within this many pixels of the full mesh (the
    /// labels' box is the full mesh's either way; masks, NOCS and depth come from what was
    /// drawn). 0 draws every mesh in full.
    pub lod_max_error_px: f32,
    /// GPU memory (MiB) the uploaded meshes may hold; the least recently drawn are freed past
    /// it. Outputs do not depend on it, so the manifest leaves it out.
    #[serde(skip_serializing)]
    pub mesh_memory_mb: u64,
}

/// Which wgpu backend to open.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// Vulkan when an adapter exists, else GL (llvmpipe through EGL), else anything.
    #[default]
    Auto,
    Vulkan,
    Gl,
}

impl BackendChoice {
    /// The wgpu backends to request.
    pub fn backends(self) -> wgpu::Backends {
        match self {
            BackendChoice::Auto => wgpu::Backends::all(),
            BackendChoice::Vulkan => wgpu::Backends::VULKAN,
            BackendChoice::Gl => wgpu::Backends::GL,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RgbFormat {
    Jpeg,
    Png,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExrCompression {
    None,
    Rle,
    Zip,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputConfig {
    pub rgb_format: RgbFormat,
    pub jpeg_quality: u8,
    pub exr_compression: ExrCompression,
    /// Frames rendered but not yet written, at most (bounds memory).
    pub max_in_flight: usize,
    /// Training targets written beside each frame: "none" or "mobilepose".
    pub targets: TargetsKind,
    /// Heatmap σ settings of the MobilePose targets.
    pub mobilepose: MobilePoseTargetConfig,
    /// Objectron export after the last frame (annotation `Sequence`s and TFRecords).
    pub objectron: ObjectronExportConfig,
    /// Also a WebDataset export (tar shards of whole samples), when set.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub webdataset: Option<WebDatasetConfig>,
    /// Also a BOP export (BOP-scenewise layout, models, masks drawn alone), when true.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub bop: bool,
}

/// Heatmap σ of the MobilePose training targets.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MobilePoseTargetConfig {
    /// σ as a fraction of the longer side of the projected box.
    pub sigma_scale: f64,
    /// Smallest σ, in heatmap cells.
    pub sigma_min: f64,
}

impl Default for MobilePoseTargetConfig {
    fn default() -> Self {
        Self { sigma_scale: 0.1, sigma_min: 1.0 }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WebDatasetConfig {
    /// Frames (samples) per tar shard.
    pub shard_frames: usize,
}

impl Default for WebDatasetConfig {
    fn default() -> Self {
        Self { shard_frames: 1000 }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObjectronExportConfig {
    pub export: bool,
    /// Frames per TFRecord shard (SequenceExample shards hold whole sequences up to as many).
    pub shard_frames: usize,
    /// Also one `tf.train.SequenceExample` per sequence (Objectron's video form).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub sequence_examples: bool,
}

impl Default for ObjectronExportConfig {
    fn default() -> Self {
        Self { export: false, shard_frames: 500, sequence_examples: false }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum TargetsKind {
    None,
    /// `<frame>.heatmap.npy`, `<frame>.offsets.npy`, `<frame>.shape.npy` (see README).
    Mobilepose,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            seed: 0,
            out: PathBuf::from("out"),
            threads: 0,
            scenes: vec![SceneEntry { path: PathBuf::from("scenes/procedural-floor") }],
            meshes: vec![MeshEntry {
                path: PathBuf::from("meshes/procedural-shoe/shoe.obj"),
                weight: 1.0,
                overrides: MeshOverrides::default(),
            }],
            sequences: SequenceConfig::default(),
            placement: PlacementConfig::default(),
            lighting: LightingConfig::default(),
            camera: CameraConfig::default(),
            materials: MaterialConfig::default(),
            render: RenderConfig::default(),
            output: OutputConfig::default(),
        }
    }
}

impl Default for SequenceConfig {
    fn default() -> Self {
        SequenceConfig { per_scene: 2, frames: 24, stride: 1, objects: [1, 3] }
    }
}

impl Default for PlacementConfig {
    fn default() -> Self {
        PlacementConfig {
            min_visible_fraction: 0.5,
            margin_m: 0.01,
            max_attempts: 300,
            size: SizeSource::Mesh,
            target_region: 0.9,
            poses: PoseShares::default(),
        }
    }
}

impl Default for LightingConfig {
    fn default() -> Self {
        LightingConfig {
            default_direction: [0.35, -1.0, 0.25],
            ambient: 0.45,
            directional: 2.6,
            environment: None,
            use_environment: true,
            environment_rotation_deg: 0.0,
            environment_exposure: 1.0,
            use_estimate_sh: true,
            estimate_sh_scale: 1.0,
            shadows: ShadowConfig::default(),
            contact_shadow: ContactShadowConfig::default(),
        }
    }
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig { msaa: 4, backend: BackendChoice::Auto, lod_max_error_px: DEFAULT_LOD_MAX_ERROR_PX, mesh_memory_mb: 1024 }
    }
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            rgb_format: RgbFormat::Jpeg,
            jpeg_quality: 92,
            exr_compression: ExrCompression::Rle,
            max_in_flight: 8,
            targets: TargetsKind::None,
            mobilepose: MobilePoseTargetConfig::default(),
            objectron: ObjectronExportConfig::default(),
            webdataset: None,
            bop: false,
        }
    }
}

impl Config {
    /// The config at `path`, or the bundled defaults without one.
    pub fn load_or_bundled(path: Option<&Path>) -> Result<Config> {
        match path {
            Some(p) => Config::load(p),
            None => Ok(Config::bundled()),
        }
    }

    /// Reads a config; relative paths written in it are taken from the config file's folder,
    /// the defaults of fields it leaves out are the bundled ones.
    pub fn load(path: &Path) -> Result<Config> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading config {}", path.display()))?;
        let mut config: Config = toml::from_str(&text).with_context(|| format!("parsing config {}", path.display()))?;
        let written: toml::Table = toml::from_str(&text).with_context(|| format!("parsing config {}", path.display()))?;
        let base = path.parent().unwrap_or(Path::new(""));
        // Absolute, so that a dataset's manifest can name its inputs relative to one folder
        // whatever folder a later merge runs in.
        let fix = |p: &mut PathBuf, in_file: bool| {
            if !in_file {
                *p = locate_bundled(p);
            } else if p.is_relative() {
                let pattern = !base.join(&*p).exists() && crate::io::fs::is_glob(&p.to_string_lossy());
                *p = if pattern { glob_below(base, p) } else { absolute_path(&base.join(&*p)) };
            }
        };
        for s in &mut config.scenes {
            fix(&mut s.path, written.contains_key("scenes"));
        }
        for m in &mut config.meshes {
            fix(&mut m.path, written.contains_key("meshes"));
        }
        if written.contains_key("out") {
            fix(&mut config.out, true);
        }
        if let Some(env) = &mut config.lighting.environment {
            fix(env, true);
        }
        config.validate().with_context(|| format!("invalid config {}", path.display()))?;
        Ok(config)
    }

    /// The same config with every realism feature of the renderer off: uniform ambient and
    /// one unshadowed directional light from the light estimate's intensity and temperature,
    /// no environment, no shadow catcher, no camera effects, no material variation. Placements
    /// do not depend on any of these, so both configs place the same objects.
    pub fn without_realism(&self) -> Config {
        let mut c = self.clone();
        c.lighting.use_environment = false;
        c.lighting.use_estimate_sh = false;
        c.lighting.shadows.enabled = false;
        c.lighting.contact_shadow.enabled = false;
        c.camera.enabled = false;
        c.materials = MaterialConfig { tint: 0.0, roughness_scale: [1.0, 1.0], specular_scale: [1.0, 1.0] };
        c
    }

    /// The bundled defaults, with paths found from the current folder or the source tree.
    pub fn bundled() -> Config {
        let mut c = Config::default();
        for s in &mut c.scenes {
            s.path = locate_bundled(&s.path);
        }
        for m in &mut c.meshes {
            m.path = locate_bundled(&m.path);
        }
        c
    }

    /// Every `[[meshes]]` entry with its folder or glob expanded: one entry per mesh file.
    pub fn mesh_files(&self) -> Result<Vec<MeshEntry>> {
        let mut out = Vec::new();
        for entry in &self.meshes {
            out.extend(entry.files()?.into_iter().map(|path| MeshEntry { path, ..entry.clone() }));
        }
        Ok(out)
    }

    pub fn validate(&self) -> Result<()> {
        if self.scenes.is_empty() {
            bail!("no scenes: add at least one [[scenes]] entry");
        }
        if self.meshes.is_empty() {
            bail!("no meshes: add at least one [[meshes]] entry");
        }
        for m in &self.meshes {
            if !(m.weight.is_finite() && m.weight > 0.0) {
                bail!("mesh {}: weight {} must be positive", m.path.display(), m.weight);
            }
        }
        let [lo, hi] = self.sequences.objects;
        if lo == 0 || lo > hi || hi > MAX_OBJECTS_PER_FRAME {
            bail!("sequences.objects = [{lo}, {hi}] must satisfy 1 ≤ min ≤ max ≤ {MAX_OBJECTS_PER_FRAME}");
        }
        if self.sequences.per_scene == 0 || self.sequences.stride == 0 {
            bail!("sequences.per_scene and sequences.stride must be at least 1");
        }
        let p = &self.placement;
        if !((0.0..=1.0).contains(&p.min_visible_fraction) && p.target_region > 0.0 && p.target_region <= 1.0) {
            bail!("placement.min_visible_fraction and placement.target_region must lie in [0, 1]");
        }
        if !(p.margin_m.is_finite() && p.margin_m >= 0.0) || p.max_attempts == 0 {
            bail!("placement.margin_m must be ≥ 0 and placement.max_attempts ≥ 1");
        }
        let PoseShares { upright, resting } = p.poses;
        if !(upright.is_finite() && resting.is_finite() && upright >= 0.0 && resting >= 0.0 && upright + resting > 0.0) {
            bail!("placement.poses = {{ upright = {upright}, resting = {resting} }}: shares must be ≥ 0 and not both 0");
        }
        let lod = self.render.lod_max_error_px;
        if !(0.0..=MAX_LOD_ERROR_PX).contains(&lod) {
            bail!("render.lod_max_error_px must be between 0 (full meshes) and {MAX_LOD_ERROR_PX} pixels, got {lod}");
        }
        if !matches!(self.render.msaa, 1 | 4) {
            bail!("render.msaa must be 1 or 4, got {}", self.render.msaa);
        }
        if !(1..=100).contains(&self.output.jpeg_quality) {
            bail!("output.jpeg_quality must be 1–100, got {}", self.output.jpeg_quality);
        }
        if self.output.webdataset.as_ref().is_some_and(|w| w.shard_frames == 0) {
            bail!("output.webdataset.shard_frames must be at least 1");
        }
        if self.output.bop && p.size == SizeSource::Prior {
            bail!("output.bop needs placement.size = \"mesh\": BOP poses are rigid, one model per object id, and prior sizes scale each instance");
        }
        if self.output.objectron.shard_frames == 0 {
            bail!("output.objectron.shard_frames must be at least 1");
        }
        if self.output.max_in_flight == 0 {
            bail!("output.max_in_flight must be at least 1");
        }
        self.lighting.validate()?;
        validate_camera_and_materials(&self.camera, &self.materials)?;
        Ok(())
    }
}

impl LightingConfig {
    /// Every lighting field in range.
    fn validate(&self) -> Result<()> {
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        if !(self.environment_exposure.is_finite()
            && self.environment_exposure >= 0.0
            && self.estimate_sh_scale.is_finite()
            && self.estimate_sh_scale >= 0.0
            && self.environment_rotation_deg.is_finite())
        {
            bail!("lighting.environment_exposure and lighting.estimate_sh_scale must be finite and ≥ 0, environment_rotation_deg finite");
        }
        if !((64..=8192).contains(&self.shadows.map_size)
            && unit(self.shadows.strength)
            && self.shadows.softness.is_finite()
            && self.shadows.softness >= 0.0)
        {
            bail!("lighting.shadows: map_size must be 64–8192, strength in [0, 1], softness ≥ 0");
        }
        if !(unit(self.contact_shadow.strength) && self.contact_shadow.radius.is_finite() && self.contact_shadow.radius > 0.0) {
            bail!("lighting.contact_shadow: strength in [0, 1], radius > 0");
        }
        let d = glam::DVec3::from_array(self.default_direction);
        if !d.is_finite() || d.length() < 1e-9 {
            bail!("lighting.default_direction must be a finite non-zero vector");
        }
        Ok(())
    }
}

/// A range [min, max] within [lo, hi].
fn check_range(name: &str, r: [f64; 2], lo: f64, hi: f64) -> Result<()> {
    if !(r[0].is_finite() && r[1].is_finite() && lo <= r[0] && r[0] <= r[1] && r[1] <= hi) {
        bail!("{name} = {r:?} must be a range [min, max] within [{lo}, {hi}]");
    }
    Ok(())
}

/// Camera effects and material variation in range.
fn validate_camera_and_materials(c: &CameraConfig, m: &MaterialConfig) -> Result<()> {
    check_range("camera.exposure_ev", c.exposure_ev, -4.0, 4.0)?;
    check_range("camera.white_balance", c.white_balance, 0.0, 1.0)?;
    check_range("camera.shutter_s", c.shutter_s, 0.0, 0.25)?;
    check_range("camera.defocus_px", c.defocus_px, 0.0, 8.0)?;
    if !(c.noise.is_finite() && (0.0..=10.0).contains(&c.noise)) {
        bail!("camera.noise must lie in [0, 10]");
    }
    if !(m.tint.is_finite() && (0.0..=0.5).contains(&m.tint)) {
        bail!("materials.tint must lie in [0, 0.5]");
    }
    check_range("materials.roughness_scale", m.roughness_scale, 0.0, 4.0)?;
    check_range("materials.specular_scale", m.specular_scale, 0.0, 4.0)?;
    Ok(())
}

/// Bundled assets live beside Cargo.toml; a user may run the binary from elsewhere.
fn locate_bundled(rel: &Path) -> PathBuf {
    if rel.exists() {
        return absolute_path(rel);
    }
    let in_tree = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    if in_tree.exists() {
        in_tree
    } else {
        absolute_path(rel)
    }
}

/// A glob pattern written relative to `base`, made absolute: its leading `..` taken out of
/// `base`, and `base` escaped (a `[` in a folder's name is a name, not a class).
fn glob_below(base: &Path, pattern: &Path) -> PathBuf {
    use std::path::Component;
    let mut folder = absolute_path(base);
    let mut rest = PathBuf::new();
    for c in pattern.components() {
        match c {
            Component::ParentDir if rest.as_os_str().is_empty() => {
                folder.pop();
            }
            Component::CurDir => {}
            c => rest.push(c),
        }
    }
    PathBuf::from(glob::Pattern::escape(&folder.to_string_lossy())).join(rest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_config_is_all_defaults() {
        let c: Config = toml::from_str("").unwrap();
        assert_eq!(c.seed, 0);
        assert_eq!(c.sequences.objects, [1, 3]);
        c.validate().unwrap();
    }

    #[test]
    fn mesh_overrides_parse_inline() {
        let c: Config = toml::from_str("[[meshes]]\npath = \"a.obj\"\nup = \"+z\"\nlength_m = 0.28\n").unwrap();
        assert_eq!(c.meshes[0].overrides.up, Some(Axis::PosZ));
        assert_eq!(c.meshes[0].overrides.length_m, Some(0.28));
    }

    #[test]
    fn paths_in_a_config_are_relative_to_it_and_left_out_ones_are_bundled() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, "out = \"data\"\n[[meshes]]\npath = \"m/shoe.obj\"\n").unwrap();
        let c = Config::load(&path).unwrap();
        assert_eq!(c.out, dir.path().join("data"));
        assert_eq!(c.meshes[0].path, dir.path().join("m/shoe.obj"));
        assert!(c.scenes[0].path.join("scene.json").exists(), "bundled scene found: {}", c.scenes[0].path.display());
        std::fs::write(&path, "seed = 1\n").unwrap();
        assert_eq!(Config::load(&path).unwrap().out, PathBuf::from("out"));
        // `..` is taken out (the manifest's input root is then the folder that holds the
        // inputs); a `[` in the config's folder is not a glob class in a pattern below it.
        let odd = dir.path().join("run[1]/configs");
        std::fs::create_dir_all(odd.join("../meshes")).unwrap();
        std::fs::write(odd.join("../meshes/a.obj"), "").unwrap();
        let path = odd.join("c.toml");
        std::fs::write(&path, "[[meshes]]\npath = \"../meshes/*.obj\"\n[[scenes]]\npath = \"../scene\"\n").unwrap();
        let c = Config::load(&path).unwrap();
        assert_eq!(c.scenes[0].path, dir.path().join("run[1]/scene"));
        let found = c.meshes[0].files().unwrap();
        assert_eq!(found, [dir.path().join("run[1]/meshes/a.obj")]);
    }

    #[test]
    fn unknown_fields_and_bad_ranges_are_errors() {
        assert!(toml::from_str::<Config>("sed = 3").is_err());
        let c: Config = toml::from_str("[sequences]\nobjects = [3, 1]").unwrap();
        assert!(c.validate().unwrap_err().to_string().contains("sequences.objects"));
    }
}
