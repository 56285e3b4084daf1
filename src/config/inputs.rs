//! `[[scenes]]` and `[[meshes]]`: what a run reads, and the per-mesh canonical-frame settings
//! that a mesh's sidecar file shares.

use super::paths::expand_mesh_entry;
use crate::conventions::Axis;
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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

impl MeshEntry {
    /// An entry for one mesh file with default settings.
    pub fn file(path: PathBuf) -> MeshEntry {
        MeshEntry { path, weight: 1.0, overrides: MeshOverrides::default() }
    }

    /// The mesh files this entry names, in sorted order: the file itself, every mesh file
    /// below a folder, or every mesh file a glob matches. An entry that names none is an error.
    pub fn files(&self) -> Result<Vec<PathBuf>> {
        expand_mesh_entry(&self.path)
    }

    pub(super) fn validate(&self) -> Result<()> {
        if !(self.weight.is_finite() && self.weight > 0.0) {
            bail!("mesh {}: weight {} must be positive", self.path.display(), self.weight);
        }
        Ok(())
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
    /// Which foot the scanned shoe is for; unknown unless said (a scan does not tell it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub foot: Option<Foot>,
}

/// A shoe's foot. A mesh's mirror image is the other foot's shoe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Foot {
    Left,
    Right,
}

impl Foot {
    pub(crate) fn other(self) -> Foot {
        match self {
            Foot::Left => Foot::Right,
            Foot::Right => Foot::Left,
        }
    }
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
            foot: self.foot.or(o.foot),
        }
    }
}
