//! Where a config's paths point: relative to the config file, globs and folders of meshes
//! expanded, and the bundled scene and shoe found whatever folder the tool runs in.

use crate::io::fs::{absolute_path, files_below, is_glob};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The file extensions a mesh may have.
pub(crate) const MESH_EXTENSIONS: [&str; 3] = ["obj", "gltf", "glb"];

fn is_mesh_file(path: &Path) -> bool {
    path.is_file() && path.extension().and_then(|e| e.to_str()).is_some_and(|e| MESH_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// The mesh files a `[[meshes]]` path names, sorted: the file itself, every mesh file below a
/// folder, or every mesh file a glob matches. A folder or glob that names none is an error.
pub(super) fn expand_mesh_entry(path: &Path) -> Result<Vec<PathBuf>> {
    let text = path.to_string_lossy();
    // A path that exists is taken as it is, even with glob characters in its name.
    let mut found: Vec<PathBuf> = if !path.exists() && is_glob(&text) {
        let paths = glob::glob(&text).with_context(|| format!("[[meshes]] path {text:?} is not a valid glob"))?;
        let mut found = Vec::new();
        for p in paths {
            let p = p.with_context(|| format!("[[meshes]] glob {text:?}"))?;
            if is_mesh_file(&p) {
                found.push(p);
            }
        }
        found
    } else if path.is_dir() {
        files_below(path, is_mesh_file)?
    } else {
        return Ok(vec![path.to_path_buf()]);
    };
    found.sort();
    if found.is_empty() {
        let what = if path.is_dir() { "folder" } else { "glob" };
        bail!("[[meshes]] {what} {text:?} names no mesh file (.obj, .gltf or .glb)");
    }
    Ok(found)
}

/// A path written in a config file in folder `base`, made absolute (so that a dataset's
/// manifest can name its inputs relative to one folder whatever folder a later merge runs
/// in); a glob pattern stays a pattern.
pub(super) fn from_config_file(base: &Path, p: &Path) -> PathBuf {
    if !p.is_relative() {
        return p.to_path_buf();
    }
    let pattern = !base.join(p).exists() && is_glob(&p.to_string_lossy());
    if pattern {
        glob_below(base, p)
    } else {
        absolute_path(&base.join(p))
    }
}

/// A scene named by its folder or by the `scene.json` in it: the folder.
pub(crate) fn scene_folder(path: &Path) -> PathBuf {
    match path.parent() {
        Some(dir) if path.file_name().is_some_and(|n| n == "scene.json") && path.is_file() => dir.to_path_buf(),
        _ => path.to_path_buf(),
    }
}

/// Where a package that carries the bundled assets keeps them (the Python wheel), once set.
static BUNDLED_ROOT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

/// Says where the bundled `scenes/` and `meshes/` travel with their package (the Python
/// wheel's data folder), for where the CLI's places have none (the source tree the package was
/// built from, deleted). Set once, before any config is read; false when it was set already.
pub fn set_bundled_root(folder: PathBuf) -> bool {
    BUNDLED_ROOT.set(folder).is_ok()
}

/// Bundled assets (`scenes/`, `meshes/` of this repository), for a default path: from the
/// current folder when it holds them, else up to two folders above the binary's
/// (`target/release/arsynth` in a clone), else in the source tree the binary was built from,
/// else in the package that carries them ([`set_bundled_root`]). The CLI and a package built
/// from the same clone find the same files, so their manifests and journals agree.
pub(super) fn locate_bundled(rel: &Path) -> PathBuf {
    if rel.exists() {
        return absolute_path(rel);
    }
    let beside_binary =
        std::env::current_exe().ok().and_then(|exe| exe.ancestors().skip(1).take(3).map(|d| d.join(rel)).find(|p| p.exists()));
    if let Some(found) = beside_binary {
        return found;
    }
    let in_tree = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    if in_tree.exists() {
        return in_tree;
    }
    match BUNDLED_ROOT.get().map(|root| root.join(rel)).filter(|p| p.exists()) {
        Some(packaged) => packaged,
        None => absolute_path(rel),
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
