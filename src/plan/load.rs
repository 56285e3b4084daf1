//! Loading a job's inputs: scenes, meshes and environment maps. Every input error surfaces
//! here, before anything renders (textures as far as their headers: one damaged past its
//! header is found when first drawn, and warned about then).

use crate::assets::cache::MeshCache;
use crate::assets::catalog::{summarize, Catalog, MeshSummary};
use crate::config::Config;
use crate::lighting::environment::Environment;
use crate::lighting::PreparedEnvironment;
use crate::scene::Scene;
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The config's scenes and meshes, validated, with the warnings loading them gave.
pub(crate) struct Inputs {
    pub scenes: Vec<Scene>,
    /// Each mesh's summary; the meshes themselves load when frames draw them.
    pub catalog: Catalog,
    pub warnings: Vec<String>,
}

/// Loads scenes and each mesh's summary (through `cache`, when there is one).
pub(crate) fn inputs(config: &Config, cache: Option<Arc<MeshCache>>) -> Result<Inputs> {
    config.validate()?;
    let mut warnings = Vec::new();
    let mut scenes = Vec::new();
    for entry in &config.scenes {
        if !entry.path.exists() {
            bail!("{}", missing_scene(&entry.path));
        }
        let scene = Scene::load(&entry.path)?;
        if scene.horizontal_planes().next().is_none() {
            bail!("scene {}: no horizontal plane to place objects on", entry.path.display());
        }
        if scenes.iter().any(|s: &Scene| s.name == scene.name) {
            bail!("scene {}: another scene is also named {:?}", entry.path.display(), scene.name);
        }
        warnings.extend(recorded_light_warning(&scene, &config.lighting)?);
        scenes.push(scene);
    }
    // Read side by side (a catalog may hold thousands), kept in the config's order.
    let entries = config.mesh_files()?;
    let resting = config.placement.poses.resting > 0.0 || config.placement.pairs.lying > 0.0;
    let loaded: Vec<Result<MeshSummary>> =
        entries.par_iter().map(|e| summarize(&e.path, &e.overrides, resting, cache.as_deref())).collect();
    let mut meshes: Vec<MeshSummary> = Vec::new();
    let mut ids = DistinctIds::default();
    for (entry, mesh) in entries.iter().zip(loaded) {
        let mut mesh = mesh?;
        mesh.weight = entry.weight;
        // Two entries may load the same file (or files of one name); ids stay distinct.
        mesh.id = ids.take(&mesh.id);
        warnings.extend(mesh.warnings.iter().cloned());
        meshes.push(mesh);
    }
    if !config.placement.pairs.is_off() {
        add_mirror_images(&mut meshes, &mut ids);
    }
    let budget = config.render.mesh_cpu_memory_mb.saturating_mul(1 << 20);
    Ok(Inputs { scenes, catalog: Catalog::new(meshes, cache, budget), warnings })
}

/// Appends each mesh's mirror image (`<id>-mirrored`), drawn only as the other shoe of a pair
/// (weight 0), and links the two.
fn add_mirror_images(meshes: &mut Vec<MeshSummary>, ids: &mut DistinctIds) {
    let originals = meshes.len();
    for i in 0..originals {
        let mut twin = meshes[i].mirrored(ids.take(&format!("{}-mirrored", meshes[i].id)));
        (twin.weight, twin.twin) = (0.0, Some(i));
        meshes[i].twin = Some(meshes.len());
        meshes.push(twin);
    }
}

/// Mesh ids handed out: each the first of `base`, `base-2`, `base-3`, … not taken yet.
#[derive(Default)]
struct DistinctIds {
    taken: std::collections::HashSet<String>,
    /// Per base, the lowest suffix that may be free (it only moves on): a catalog of
    /// thousands of files of one name is not rescanned per file.
    next: HashMap<String, usize>,
}

impl DistinctIds {
    fn take(&mut self, base: &str) -> String {
        let n = self.next.entry(base.to_string()).or_insert(1);
        let named = |n: usize| if n == 1 { base.to_string() } else { format!("{base}-{n}") };
        while self.taken.contains(&named(*n)) {
            *n += 1;
        }
        let id = named(*n);
        self.taken.insert(id.clone());
        id
    }
}

/// Frames of a scene whose recorded light estimates are compared with what they show.
const LIGHT_CHECK_FRAMES: usize = 5;
/// How many times brighter (or darker) than its frame a recorded estimate may light a grey
/// surface before it is warned about.
const LIGHT_CHECK_RATIO: f64 = 3.0;

/// A warning when the scene's recorded light estimates would light objects far brighter or
/// darker than its frames show their surroundings lit (an uncalibrated spherical-harmonics
/// DC of 0.3 renders near-black shoes): the median over a few frames, judged by the estimate
/// `import-capture` makes from the frames themselves (`lighting::from_frames`).
fn recorded_light_warning(scene: &Scene, cfg: &crate::config::LightingConfig) -> Result<Option<String>> {
    let recorded: Vec<&crate::scene::Frame> = scene.frames.iter().filter(|f| f.light_recorded).collect();
    if recorded.is_empty() {
        return Ok(None);
    }
    let n = LIGHT_CHECK_FRAMES.min(recorded.len());
    let mut ratios = Vec::with_capacity(n);
    for i in 0..n {
        let f = recorded[i * (recorded.len() - 1) / (n - 1).max(1)];
        let rgb = image::open(&f.image).with_context(|| format!("reading frame {}", f.image.display()))?.to_rgb8();
        let mean = crate::lighting::from_frames::mean_linear(rgb.as_raw(), rgb.width(), rgb.height());
        ratios.push(crate::lighting::from_frames::recorded_against_frame(&f.light, mean, cfg));
    }
    ratios.sort_by(f64::total_cmp);
    let ratio = ratios[ratios.len() / 2];
    if (1.0 / LIGHT_CHECK_RATIO..=LIGHT_CHECK_RATIO).contains(&ratio) {
        return Ok(None);
    }
    let (how, looks) = if ratio > 1.0 { (ratio, "brighter") } else { (1.0 / ratio, "darker") };
    Ok(Some(format!(
        "scene {:?}: its recorded light estimates light objects about {how:.1}× {looks} than its frames show their surroundings lit (median of {n} frames; an uncalibrated spherical-harmonics DC, or a wrong ambient_intensity?): its objects will look {} beside the real surfaces. Fix the frames' `light` in {} (import-capture estimates it from the frames' pixels for the captures it reads)",
        scene.name,
        if ratio > 1.0 { "too bright" } else { "too dark" },
        scene.dir.join(crate::scene::SCENE_FILE).display()
    )))
}

/// The environment map that lights `scene`: the config's for every scene, else the scene's own
/// (none when `lighting.use_environment` is off).
pub(crate) fn environment_path(config: &Config, scene: &Scene) -> Option<PathBuf> {
    config.lighting.environment.clone().or_else(|| scene.environment.clone()).filter(|_| config.lighting.use_environment)
}

/// Loads each environment map once (the config's for every scene, else each scene's own).
pub(crate) fn environments(config: &Config, scenes: &[Scene], warnings: &mut Vec<String>) -> Result<Vec<Option<Arc<PreparedEnvironment>>>> {
    let mut loaded: HashMap<PathBuf, Arc<PreparedEnvironment>> = HashMap::new();
    let mut out = Vec::new();
    for scene in scenes {
        let Some(path) = environment_path(config, scene) else {
            out.push(None);
            continue;
        };
        if !loaded.contains_key(&path) {
            let env = Environment::load(&path, config.lighting.environment_rotation_deg)?;
            if env.clamped > 0 {
                warnings.push(format!(
                    "environment {}: {} of {} pixels had negative values (lossy encoding); clamped to 0",
                    path.display(),
                    env.clamped,
                    env.width * env.height
                ));
            }
            loaded.insert(path.clone(), Arc::new(PreparedEnvironment::new(env, &config.lighting)));
        }
        out.push(Some(Arc::clone(&loaded[&path])));
    }
    Ok(out)
}

/// What to say of a scene folder that does not exist: where config paths are taken from, and
/// the scenes that are beside where it was looked for.
fn missing_scene(path: &Path) -> String {
    let parent = path.parent().unwrap_or(Path::new("."));
    let mut beside: Vec<String> = std::fs::read_dir(parent)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join(crate::scene::SCENE_FILE).is_file())
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    beside.sort();
    let known = if beside.is_empty() {
        format!("no scene folder is in {}", parent.display())
    } else {
        format!("scenes in {}: {}", parent.display(), beside.join(", "))
    };
    format!(
        "scene folder {} does not exist (a [[scenes]] path in a config file is relative to that file's folder); {known}",
        path.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-frame scene whose frame is an even 18 % grey (sRGB 118), with `light` recorded.
    fn grey_scene(dir: &Path, light: &str) -> Scene {
        image::RgbImage::from_pixel(64, 48, image::Rgb([118, 118, 118])).save(dir.join("f.png")).unwrap();
        let json = format!(
            r#"{{"format": "arsynth-scene/2", "name": "grey", "source": "test",
                "frames": [{{"image": "f.png", "timestamp": 0, "intrinsics": [[50, 0, 32], [0, 50, 24], [0, 0, 1]],
                             "world_from_camera": [[1, 0, 0, 0], [0, 1, 0, 1.4], [0, 0, 1, 0], [0, 0, 0, 1]]{light}}}],
                "planes": [{{"id": "floor", "alignment": "horizontal", "world_from_plane": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], "extent": [2, 2]}}]}}"#
        );
        std::fs::write(dir.join(crate::scene::SCENE_FILE), json).unwrap();
        Scene::load(dir).unwrap()
    }

    #[test]
    fn ids_of_meshes_of_one_name_are_distinct_and_in_order() {
        let mut ids = DistinctIds::default();
        let got: Vec<String> = ["a", "a", "a-2", "a", "b", "a-3"].iter().map(|b| ids.take(b)).collect();
        assert_eq!(got, ["a", "a-2", "a-2-2", "a-3", "b", "a-3-2"]);
    }

    #[test]
    fn a_recorded_light_far_from_what_the_frame_shows_is_warned_about() {
        let cfg = crate::config::LightingConfig::default();
        let dir = tempfile::tempdir().unwrap();
        // The neutral estimate lights an 18 % grey as the frame shows it: nothing to say.
        let neutral = r#", "light": {"ambient_intensity": 1000, "ambient_color_temperature": 6500}"#;
        assert_eq!(recorded_light_warning(&grey_scene(dir.path(), neutral), &cfg).unwrap(), None);
        // No recorded light: nothing to compare.
        assert_eq!(recorded_light_warning(&grey_scene(dir.path(), ""), &cfg).unwrap(), None);
        // An uncalibrated SH DC of 0.3 (an Objectron fixture's): objects near-black.
        let sh: Vec<String> = (0..27).map(|i| if i < 3 { "0.3".into() } else { "0".into() }).collect();
        let dark = format!(
            r#", "light": {{"ambient_intensity": 1000, "ambient_color_temperature": 6500, "spherical_harmonics": [{}]}}"#,
            sh.join(", ")
        );
        let w = recorded_light_warning(&grey_scene(dir.path(), &dark), &cfg).unwrap().expect("warned");
        assert!(w.contains("darker") && w.contains("too dark") && w.contains("scene.json"), "{w}");
        // Ten times the light: too bright.
        let bright = r#", "light": {"ambient_intensity": 10000, "ambient_color_temperature": 6500}"#;
        assert!(recorded_light_warning(&grey_scene(dir.path(), bright), &cfg).unwrap().unwrap().contains("too bright"));
    }
}
