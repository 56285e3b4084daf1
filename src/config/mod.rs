//! The generation config (TOML). Every field has a default, so an empty file (or none)
//! runs the bundled procedural scene and shoe. One file per section, each with its struct,
//! default and validation; `paths` resolves what the config names. docs/config.md documents
//! each field.

mod camera;
mod check;
mod inputs;
mod lighting;
mod materials;
mod output;
mod paths;
pub use paths::set_bundled_root;
mod placement;
mod render;
mod sequences;

pub(crate) use camera::CameraConfig;
pub(crate) use inputs::{Foot, MeshEntry, MeshOverrides, SceneEntry};
pub(crate) use lighting::LightingConfig;
pub(crate) use materials::MaterialConfig;
pub(crate) use output::{MobilePoseTargetConfig, ObjectronExportConfig, OutputConfig, TargetsKind, WebDatasetConfig};
pub(crate) use paths::scene_folder;
pub(crate) use placement::{PlacementConfig, PoseShares, SizeSource, ANY_SCREEN_HEIGHT, FARTHEST_M, NEAR_BAND_M, NEAR_MIN_M};
pub(crate) use render::{BackendChoice, Compositing, RenderConfig};
pub(crate) use sequences::SequenceConfig;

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

/// The bundled scene and shoe, relative to the repository.
const BUNDLED_SCENE: &str = "scenes/procedural-floor";
const BUNDLED_MESH: &str = "meshes/procedural-shoe/shoe.obj";

impl Default for Config {
    fn default() -> Self {
        Config {
            seed: 0,
            out: PathBuf::from("out"),
            threads: 0,
            scenes: vec![SceneEntry { path: PathBuf::from(BUNDLED_SCENE) }],
            meshes: vec![MeshEntry::file(PathBuf::from(BUNDLED_MESH))],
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
        Config::from_toml(&text, path.parent().unwrap_or(Path::new(""))).with_context(|| format!("config {}", path.display()))
    }

    /// A config from TOML text whose relative paths are relative to `base`.
    pub fn from_toml(text: &str, base: &Path) -> Result<Config> {
        let mut config: Config = toml::from_str(text).context("parsing config")?;
        let written: toml::Table = toml::from_str(text).context("parsing config")?;
        let fix = |p: &mut PathBuf, in_file: bool| {
            *p = if in_file { paths::from_config_file(base, p) } else { paths::locate_bundled(p) };
        };
        for s in &mut config.scenes {
            fix(&mut s.path, written.contains_key("scenes"));
            s.path = paths::scene_folder(&s.path);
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
        config.validate().context("invalid config")?;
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
        c.materials = MaterialConfig::none();
        c
    }

    /// The bundled defaults, with paths found from the current folder, the binary or the source tree.
    pub fn bundled() -> Config {
        let mut c = Config::default();
        for s in &mut c.scenes {
            s.path = paths::locate_bundled(&s.path);
        }
        for m in &mut c.meshes {
            m.path = paths::locate_bundled(&m.path);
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

    /// Every field in range, each error naming its key.
    pub fn validate(&self) -> Result<()> {
        if self.scenes.is_empty() {
            bail!("no scenes: add at least one [[scenes]] entry");
        }
        if self.meshes.is_empty() {
            bail!("no meshes: add at least one [[meshes]] entry");
        }
        for m in &self.meshes {
            m.validate()?;
        }
        self.sequences.validate()?;
        self.placement.validate()?;
        self.lighting.validate()?;
        self.camera.validate()?;
        self.materials.validate()?;
        self.render.validate()?;
        self.output.validate()?;
        if self.output.bop && self.placement.size == SizeSource::Prior {
            bail!("output.bop needs placement.size = \"mesh\": BOP poses are rigid, one model per object id, and prior sizes scale each instance");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conventions::Axis;

    #[test]
    fn empty_config_is_all_defaults() {
        let c: Config = toml::from_str("").unwrap();
        assert_eq!(c.seed, 0);
        assert_eq!(c.sequences.objects, [1, 3]);
        c.validate().unwrap();
    }

    #[test]
    fn mesh_overrides_parse_inline() {
        let c: Config = toml::from_str(
            r#"
            [[meshes]]
            path = "a.obj"
            up = "+z"
            length_m = 0.28
            "#,
        )
        .unwrap();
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
    fn unknown_fields_and_bad_ranges_are_errors_naming_the_key() {
        assert!(toml::from_str::<Config>("sed = 3").is_err());
        for (text, key) in [
            ("[sequences]\nobjects = [3, 1]", "sequences.objects"),
            ("[sequences]\nstride = 0", "sequences.stride"),
            ("[placement]\nmargin_m = -1", "placement.margin_m"),
            ("[lighting.shadows]\nstrength = 2", "lighting.shadows.strength"),
            ("[camera]\nnoise = 11", "camera.noise"),
            ("[materials]\ntint = 0.9", "materials.tint"),
            ("[output]\nmax_in_flight = 0", "output.max_in_flight"),
        ] {
            let c: Config = toml::from_str(text).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(key), "{text:?}: {e}");
        }
    }
}
