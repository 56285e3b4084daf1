//! Bringing a mesh into the canonical object frame: which source axis is up, which is
//! front, what the metric scale is. Decided by, in order: the config's per-mesh
//! overrides, a sidecar `<stem>.arsynth.toml` beside the mesh, a documented guess.
//!
//! The guess: glTF is +y up by its specification; for OBJ the up axis is the opposite
//! of the axis direction that the most surface area faces (a shoe's flat sole faces
//! down). Front is the longer horizontal axis, signed toward the end whose top is
//! lower (a shoe's toe is lower than its heel collar). Units are taken as metres.

use super::{MeshAsset, RawMesh};
use crate::config::MeshOverrides;
use crate::conventions::Axis;
use anyhow::{bail, Context, Result};
use glam::{DMat3, DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The sidecar file of a mesh: `<stem>.arsynth.toml` beside it.
pub fn sidecar_path(mesh: &Path) -> PathBuf {
    let stem = mesh.file_stem().and_then(|s| s.to_str()).unwrap_or("mesh");
    mesh.with_file_name(format!("{stem}.arsynth.toml"))
}

/// The mesh's sidecar settings, if it has a sidecar.
pub fn find_sidecar(mesh: &Path) -> Result<Option<MeshOverrides>> {
    let path = sidecar_path(mesh);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading sidecar {}", path.display()))?;
    let s: MeshOverrides = toml::from_str(&text).with_context(|| format!("parsing sidecar {}", path.display()))?;
    Ok(Some(s))
}

/// How the mesh was put into the canonical frame (written into the manifest).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CanonicalFrame {
    pub up: Axis,
    pub front: Axis,
    pub scale: f64,
    /// Where each choice came from: "config", "sidecar", "glTF", "guess".
    pub up_from: String,
    pub front_from: String,
    pub scale_from: String,
    /// Source-frame offset removed so the box centre sits on the origin (after rotation and scale).
    pub centre_offset: [f64; 3],
}

pub(super) fn canonicalize(raw: RawMesh, path: &Path, overrides: &MeshOverrides, sidecar: Option<&MeshOverrides>) -> Result<MeshAsset> {
    let settings = overrides.or(sidecar);
    let origin = |from_config: bool| if from_config { "config" } else { "sidecar" };
    let (up, up_from) = match settings.up {
        Some(a) => (a, origin(overrides.up.is_some()).to_string()),
        None => match raw.up_known {
            Some(a) => (a, "glTF".to_string()),
            None => (guess_up(&raw), "guess (flat base)".to_string()),
        },
    };
    let (front, front_from) = match settings.front {
        Some(a) => (a, origin(overrides.front.is_some()).to_string()),
        None => (guess_front(&raw, up), "guess (toe lower than heel)".to_string()),
    };
    if up.index() == front.index() {
        bail!("up {} and front {} must be different axes", up.name(), front.name());
    }
    // Rows of the rotation: canonical x, y, z expressed in source coordinates.
    let y = up.vector();
    let z = front.vector();
    let x = y.cross(z);
    let rot = DMat3::from_cols(x, y, z).transpose();

    let rotated_bounds = bounds(&raw, |p| rot * p);
    let raw_length = rotated_bounds.1.z - rotated_bounds.0.z;
    let mut warnings = raw.warnings;
    let (scale, scale_from) = metric_scale(&settings, raw_length)?;
    let category = settings.category.clone().unwrap_or_else(|| "shoe".to_string());
    let length = raw_length * scale;
    if let Some((lo, hi)) = category_length_prior(&category) {
        if !(length >= lo * 0.5 && length <= hi * 2.0) {
            warnings.push(format!(
                "mesh {}: length {:.3} m is implausible for a {category} ({lo}–{hi} m); set length_m or scale in its sidecar or the config",
                path.display(),
                length
            ));
        }
    }
    let lo = rotated_bounds.0 * scale;
    let hi = rotated_bounds.1 * scale;
    let centre = (lo + hi) * 0.5;
    let box_size = hi - lo;
    if box_size.min_element() <= 0.0 {
        bail!("mesh {} is flat (box size {:?}); it cannot stand on a plane", path.display(), box_size.to_array());
    }
    let rot32 = rot.as_mat3();
    let mut primitives = raw.primitives;
    for p in &mut primitives {
        for v in &mut p.vertices {
            let q = rot * DVec3::from_array(v.position.map(f64::from)) * scale - centre;
            v.position = q.as_vec3().to_array();
            v.normal = (rot32 * Vec3::from_array(v.normal)).normalize_or(Vec3::Y).to_array();
        }
    }
    Ok(MeshAsset {
        id: mesh_id(path),
        path: path.to_path_buf(),
        category,
        primitives,
        materials: raw.materials,
        textures: raw.textures,
        variants: raw.variants,
        box_size,
        frame: CanonicalFrame { up, front, scale, up_from, front_from, scale_from, centre_offset: centre.to_array() },
        attribution: None,
        warnings,
        winding: String::new(),
    })
}

/// Source units → metres, and where that came from: `length_m`, `scale`, or metres as stored.
fn metric_scale(settings: &MeshOverrides, raw_length: f64) -> Result<(f64, String)> {
    if let Some(len) = settings.length_m {
        if !(len.is_finite() && len > 0.0) {
            bail!("length_m {len} must be positive");
        }
        Ok((len / raw_length, format!("length_m = {len}")))
    } else if let Some(s) = settings.scale {
        if !(s.is_finite() && s > 0.0) {
            bail!("scale {s} must be positive");
        }
        Ok((s, "scale".to_string()))
    } else {
        Ok((1.0, "metres (as stored)".to_string()))
    }
}

/// The mesh's id: its file stem, or for GSO's `model.obj` its folder's name.
fn mesh_id(path: &Path) -> String {
    let id = path.file_stem().and_then(|s| s.to_str()).unwrap_or("mesh").to_string();
    if id == "model" {
        // GSO folders all call their mesh model.obj: the folder names it.
        path.parent().and_then(|d| d.file_name()).and_then(|s| s.to_str()).unwrap_or("model").to_string()
    } else {
        id
    }
}

/// Plausible real lengths for a category (metres).
pub fn category_length_prior(category: &str) -> Option<(f64, f64)> {
    match category {
        "shoe" | "sneaker" | "sneakers" => Some((0.22, 0.32)),
        _ => None,
    }
}

fn bounds(raw: &RawMesh, f: impl Fn(DVec3) -> DVec3) -> (DVec3, DVec3) {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for p in &raw.primitives {
        for &i in &p.indices {
            let q = f(DVec3::from_array(p.vertices[i as usize].position.map(f64::from)));
            lo = lo.min(q);
            hi = hi.max(q);
        }
    }
    (lo, hi)
}

fn guess_up(raw: &RawMesh) -> Axis {
    // Area of faces whose normal lies along each axis direction.
    let mut area = [0.0f64; 6];
    for p in &raw.primitives {
        for t in p.indices.chunks_exact(3) {
            let v = |i: u32| DVec3::from_array(p.vertices[i as usize].position.map(f64::from));
            let n = (v(t[1]) - v(t[0])).cross(v(t[2]) - v(t[0]));
            let a = n.length() * 0.5;
            if a <= 0.0 {
                continue;
            }
            let n = n / (2.0 * a);
            for (k, axis) in Axis::ALL.iter().enumerate() {
                // Flat faces only (within ~14°): a sole is flat, an upper is curved.
                if n.dot(axis.vector()) > 0.97 {
                    area[k] += a;
                }
            }
        }
    }
    let down = (0..6).max_by(|&a, &b| area[a].total_cmp(&area[b])).unwrap();
    let d = Axis::ALL[down];
    Axis::from_index(d.index(), d.vector().dot(DVec3::ONE) < 0.0)
}

fn guess_front(raw: &RawMesh, up: Axis) -> Axis {
    let (lo, hi) = bounds(raw, |p| p);
    let ext = hi - lo;
    let horizontal: Vec<usize> = (0..3).filter(|&i| i != up.index()).collect();
    let long = if ext[horizontal[0]] >= ext[horizontal[1]] { horizontal[0] } else { horizontal[1] };
    let mid = (lo[long] + hi[long]) * 0.5;
    let upv = up.vector();
    let (mut top_pos, mut top_neg) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in &raw.primitives {
        for v in &p.vertices {
            let q = DVec3::from_array(v.position.map(f64::from));
            let h = q.dot(upv);
            if q[long] > mid {
                top_pos = top_pos.max(h);
            } else {
                top_neg = top_neg.max(h);
            }
        }
    }
    // The heel is the taller end; front points away from it.
    Axis::from_index(long, top_pos <= top_neg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assets::{Material, Primitive, Vertex};

    /// A wedge: flat base on −z (source is z-up), tall end at −y (the heel), so front = +y.
    fn wedge() -> RawMesh {
        let mut verts = Vec::new();
        let mut idx = Vec::new();
        let corners = [
            [-0.05, -0.14, 0.0],
            [0.05, -0.14, 0.0],
            [0.05, 0.14, 0.0],
            [-0.05, 0.14, 0.0],
            [-0.05, -0.14, 0.12],
            [0.05, -0.14, 0.12],
            [0.05, 0.14, 0.03],
            [-0.05, 0.14, 0.03],
        ];
        for c in corners {
            verts.push(Vertex { position: c, normal: [0.0, 0.0, 1.0], uv: [0.0; 2] });
        }
        for f in [
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ] {
            idx.extend_from_slice(&f);
        }
        RawMesh {
            primitives: vec![Primitive { vertices: verts, indices: idx, material: 0, variant_materials: vec![], double_sided: true }],
            materials: vec![Material::plain("m", [1.0; 4], 0.5)],
            textures: vec![],
            variants: vec![],
            warnings: vec![],
            up_known: None,
            winding_from_geometry: true,
        }
    }

    #[test]
    fn guesses_z_up_and_toe_front() {
        let raw = wedge();
        assert_eq!(guess_up(&raw), Axis::PosZ);
        assert_eq!(guess_front(&raw, Axis::PosZ), Axis::PosY);
        let asset = canonicalize(raw, Path::new("wedge.obj"), &MeshOverrides::default(), None).unwrap();
        assert!((asset.box_size - DVec3::new(0.10, 0.12, 0.28)).abs().max_element() < 1e-6, "{:?}", asset.box_size);
        // Canonical frame: the tall end (heel) is at −z.
        let heel_top = asset.positions().filter(|p| p.z < 0.0).map(|p| p.y).fold(f32::MIN, f32::max);
        let toe_top = asset.positions().filter(|p| p.z > 0.0).map(|p| p.y).fold(f32::MIN, f32::max);
        assert!(heel_top > toe_top);
    }

    #[test]
    fn overrides_win_and_length_rescales() {
        let o = MeshOverrides { up: Some(Axis::PosZ), front: Some(Axis::NegY), length_m: Some(0.56), ..Default::default() };
        let asset = canonicalize(wedge(), Path::new("wedge.obj"), &o, None).unwrap();
        assert_eq!(asset.frame.front, Axis::NegY);
        assert!((asset.box_size.z - 0.56).abs() < 1e-6);
        assert!((asset.frame.scale - 2.0).abs() < 1e-6);
        let bad = MeshOverrides { up: Some(Axis::PosZ), front: Some(Axis::NegZ), ..Default::default() };
        assert!(canonicalize(wedge(), Path::new("w.obj"), &bad, None).is_err());
    }
}
