//! Loading a job's inputs: scenes, meshes and environment maps. Every input error surfaces
//! here, before anything renders (textures as far as their headers: one damaged past its
//! header is found when first drawn, and warned about then).

use crate::assets::{load_mesh_with, MeshAsset};
use crate::config::Config;
use crate::lighting::environment::Environment;
use crate::lighting::PreparedEnvironment;
use crate::scene::Scene;
use anyhow::{bail, Result};
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The config's scenes and meshes, validated, with the warnings loading them gave.
pub(crate) struct Inputs {
    pub scenes: Vec<Scene>,
    pub meshes: Vec<MeshAsset>,
    pub warnings: Vec<String>,
}

/// Loads scenes and meshes.
pub(crate) fn inputs(config: &Config) -> Result<Inputs> {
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
        scenes.push(scene);
    }
    // Loaded side by side (a catalog may hold hundreds), kept in the config's order.
    let entries = config.mesh_files()?;
    let resting = config.placement.poses.resting > 0.0;
    let loaded: Vec<Result<MeshAsset>> = entries.par_iter().map(|e| load_mesh_with(&e.path, &e.overrides, resting)).collect();
    let mut meshes: Vec<MeshAsset> = Vec::new();
    for (entry, mesh) in entries.iter().zip(loaded) {
        let mut mesh = mesh?;
        mesh.weight = entry.weight;
        // Two entries may load the same file; ids stay distinct.
        let base = mesh.id.clone();
        let mut n = 1;
        while meshes.iter().any(|m| m.id == mesh.id) {
            n += 1;
            mesh.id = format!("{base}-{n}");
        }
        warnings.extend(mesh.warnings.iter().cloned());
        meshes.push(mesh);
    }
    Ok(Inputs { scenes, meshes, warnings })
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
