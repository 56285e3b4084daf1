//! The BOP export's object models: the dataset's meshes loaded again as `generate` loaded them,
//! written as binary PLY in millimetres in BOP's model frame (z up, origin at the box centre),
//! with vertex normals and vertex colours, and their `models_info.json` entries.

use crate::assets::cache::{CacheLocation, MeshCache};
use crate::assets::catalog::detail_of;
use crate::assets::{load_geometry, MeshAsset};
use crate::color::{linear_to_srgb, srgb_to_linear};
use crate::config::Config;
use crate::conventions::BOP_MODEL_FROM_CANONICAL;
use crate::output::manifest::MeshInfo;
use anyhow::{bail, Result};
use glam::{DVec3, Vec3};
use serde::Serialize;
use std::path::Path;

/// The meshes `infos` lists (a manifest's), from the files under `input_root` with the
/// settings of a config entry that names each; one whose canonical box or category no longer
/// matches what the dataset recorded (the file or its settings changed) is refused. A file two
/// entries name with different settings gets the first whose settings give what was recorded.
pub(super) fn load_meshes(config: &Config, input_root: &Path, infos: &[MeshInfo]) -> Result<Vec<MeshAsset>> {
    let mut rooted = config.clone();
    for m in &mut rooted.meshes {
        m.path = crate::io::fs::absolute_path(&input_root.join(&m.path));
    }
    let entries = rooted.mesh_files()?;
    // The levels of detail generate derived are in the user's cache, where it has one.
    let cache = MeshCache::open(&CacheLocation::choose(None), None).ok().flatten();
    infos.iter().map(|info| load_recorded(info, &entries, input_root, cache.as_ref())).collect()
}

fn load_recorded(info: &MeshInfo, entries: &[crate::config::MeshEntry], input_root: &Path, cache: Option<&MeshCache>) -> Result<MeshAsset> {
    let path = crate::io::fs::absolute_path(&input_root.join(&info.path));
    let recorded = DVec3::from_array(info.box_size);
    let as_recorded = |m: &MeshAsset| {
        (m.box_size - recorded).abs().max_element() <= 1e-9 * recorded.max_element().max(1.0) && m.category == info.category
    };
    let mut first = None;
    for entry in entries.iter().filter(|e| e.path == path) {
        let (mut mesh, _) = load_geometry(&path, &entry.overrides)?;
        if as_recorded(&mesh) {
            mesh.detail = detail_of(&mesh, cache);
            if info.mirrored {
                mesh = crate::assets::mirror::mirror(mesh);
            }
            mesh.id = info.id.clone();
            return Ok(mesh);
        }
        first.get_or_insert(mesh);
    }
    match first {
        None => bail!("mesh {:?}: {} is not among the config's meshes any more", info.id, path.display()),
        Some(mesh) => bail!(
            "mesh {:?} ({}) changed since the dataset was made: its box is {:?} m and its category {:?}, the dataset recorded \
             {:?} m and {:?}",
            info.id,
            path.display(),
            mesh.box_size.to_array(),
            mesh.category,
            info.box_size,
            info.category
        ),
    }
}

/// A model's `models_info.json` entry: millimetres in the model frame.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub(super) struct ModelInfo {
    /// The largest distance between two of its vertices.
    pub diameter: f64,
    pub min_x: f64,
    pub min_y: f64,
    pub min_z: f64,
    pub size_x: f64,
    pub size_y: f64,
    pub size_z: f64,
}

/// A model's vertices (position mm, normal, sRGB colour) and triangles, as the PLY holds them.
pub(super) struct Model {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub colors: Vec<[u8; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// `mesh` in BOP's model frame and millimetres, coloured by its default material's base colour
/// (the base-colour texture sampled at each vertex's UV, times the factor). A texture that
/// cannot be decoded leaves the factor alone, as the renderer draws it, with a warning in
/// `warnings`.
pub(super) fn model_of(mesh: &MeshAsset, warnings: &mut Vec<String>) -> Result<Model> {
    let rotation = BOP_MODEL_FROM_CANONICAL.as_mat3();
    // Decoded on first use; `Some(None)`: could not be.
    let mut textures: Vec<Option<Option<Vec<u8>>>> = vec![None; mesh.textures.len()];
    let mut model = Model { positions: Vec::new(), normals: Vec::new(), colors: Vec::new(), triangles: Vec::new() };
    for prim in &mesh.primitives {
        // Only the vertices its triangles use (the canonical box is theirs).
        let mut index_of: Vec<Option<u32>> = vec![None; prim.vertices.len()];
        let mut used: Vec<usize> = Vec::new();
        for &i in &prim.indices {
            if index_of[i as usize].is_none() {
                index_of[i as usize] = Some((model.positions.len() + used.len()) as u32);
                used.push(i as usize);
            }
        }
        let material = &mesh.materials[prim.material];
        let texture = match material.base_color_texture {
            Some(t) => {
                let decoded = textures[t].get_or_insert_with(|| match mesh.textures[t].rgba() {
                    Ok(rgba) => Some(rgba),
                    Err(e) => {
                        warnings.push(format!("mesh {:?}: model colours without texture {}: {e:#}", mesh.id, mesh.textures[t].name));
                        None
                    }
                });
                decoded.as_deref().map(|rgba| (&mesh.textures[t], rgba))
            }
            None => None,
        };
        for v in used.iter().map(|&i| &prim.vertices[i]) {
            model.positions.push(rotation * Vec3::from_array(v.position) * 1000.0);
            model.normals.push((rotation * Vec3::from_array(v.normal)).normalize_or_zero());
            let texel = texture.map(|(t, rgba)| {
                let (x, y) = (texel_index(v.uv[0], t.width), texel_index(v.uv[1], t.height));
                let i = 4 * (y * t.width as usize + x);
                let channel = |c: usize| if t.srgb { srgb_to_linear(rgba[i + c]) } else { rgba[i + c] as f32 / 255.0 };
                [channel(0), channel(1), channel(2)]
            });
            let [r, g, b] = texel.unwrap_or([1.0; 3]);
            let f = material.base_color_factor;
            model.colors.push([linear_to_srgb(r * f[0]), linear_to_srgb(g * f[1]), linear_to_srgb(b * f[2])]);
        }
        let new = |i: u32| index_of[i as usize].expect("every index was given a new one above");
        model.triangles.extend(prim.indices.chunks_exact(3).map(|t| [new(t[0]), new(t[1]), new(t[2])]));
    }
    if model.triangles.is_empty() {
        bail!("mesh {:?} has no triangles to write as a BOP model", mesh.id);
    }
    Ok(model)
}

/// The texel a UV coordinate falls in, the texture repeated (glTF's default wrap).
fn texel_index(uv: f32, size: u32) -> usize {
    let wrapped = uv - uv.floor();
    ((wrapped * size as f32) as usize).min(size as usize - 1)
}

impl Model {
    /// Its `models_info.json` entry, from the vertices as written (f32 millimetres).
    pub(super) fn info(&self) -> Result<ModelInfo> {
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for p in &self.positions {
            (lo, hi) = (lo.min(*p), hi.max(*p));
        }
        // The farthest pair of vertices lies on the convex hull.
        let points: Vec<glam_hull::Vec3A> = self.positions.iter().map(|p| glam_hull::Vec3A::from_array(p.to_array())).collect();
        let hull =
            quickhull::ConvexTriangleMesh::try_from_points(&points, None).map_err(|e| anyhow::anyhow!("convex hull of a model: {e:?}"))?;
        let corners: Vec<DVec3> = hull.vertices().iter().map(|v| DVec3::new(v.x as f64, v.y as f64, v.z as f64)).collect();
        let mut diameter: f64 = 0.0;
        for (i, a) in corners.iter().enumerate() {
            for b in &corners[i + 1..] {
                diameter = diameter.max(a.distance(*b));
            }
        }
        let (lo, size) = (lo.as_dvec3(), (hi - lo).as_dvec3());
        Ok(ModelInfo { diameter, min_x: lo.x, min_y: lo.y, min_z: lo.z, size_x: size.x, size_y: size.y, size_z: size.z })
    }

    /// Binary little-endian PLY: float x y z nx ny nz, uchar red green blue; triangles as
    /// `list uchar int vertex_indices` (what the BOP toolkit's `load_ply` reads). The header is
    /// ASCII: other characters of `comment` become `?`.
    pub(super) fn ply(&self, comment: &str) -> Vec<u8> {
        let comment: String = comment.chars().map(|c| if c.is_ascii() && !c.is_ascii_control() { c } else { '?' }).collect();
        let header = format!(
            "ply\nformat binary_little_endian 1.0\ncomment {comment}\nelement vertex {}\nproperty float x\nproperty float y\n\
             property float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n\
             property uchar green\nproperty uchar blue\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
            self.positions.len(),
            self.triangles.len()
        );
        let mut out = header.into_bytes();
        out.reserve(self.positions.len() * 27 + self.triangles.len() * 13);
        for ((p, n), c) in self.positions.iter().zip(&self.normals).zip(&self.colors) {
            for v in p.to_array().iter().chain(&n.to_array()) {
                out.extend_from_slice(&v.to_le_bytes());
            }
            out.extend_from_slice(c);
        }
        for t in &self.triangles {
            out.push(3);
            for i in t {
                out.extend_from_slice(&(*i as i32).to_le_bytes());
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_model_is_in_millimetres_with_z_up_and_the_box_centre_at_the_origin() {
        let dir = tempfile::tempdir().unwrap();
        crate::assets::procedural_shoe::write(dir.path()).unwrap();
        let mesh = crate::assets::load_mesh(&dir.path().join("shoe.obj"), &Default::default()).unwrap();
        let model = model_of(&mesh, &mut Vec::new()).unwrap();
        let info = model.info().unwrap();
        // Canonical (w, h, d) along x, y, z becomes BOP (w, d, h) along x, y, z.
        let size = mesh.box_size * 1000.0;
        assert!((info.size_x - size.x).abs() < 0.01 && (info.size_y - size.z).abs() < 0.01 && (info.size_z - size.y).abs() < 0.01);
        assert!((info.min_z + size.y / 2.0).abs() < 0.01, "the origin is the box centre");
        assert!(info.diameter <= size.length() + 0.01 && info.diameter > size.max_element(), "within the box's diagonal");
        let ply = model.ply("tést");
        let end = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        assert_eq!(ply.len() - end, model.positions.len() * 27 + model.triangles.len() * 13);
        assert!(ply[..end].is_ascii() && ply.windows(12).any(|w| w == b"comment t?st"), "an ASCII header");

        // A vertex no triangle uses is left out (the canonical box is the triangles').
        let mut stray = mesh.clone();
        let mut far = stray.primitives[0].vertices[0];
        far.position = [9.0, 9.0, 9.0];
        stray.primitives[0].vertices.push(far);
        let without = model_of(&stray, &mut Vec::new()).unwrap();
        assert_eq!(without.positions.len(), model.positions.len());
        assert_eq!(without.info().unwrap(), info);

        // A texture that cannot be read: the base colour factor alone, and a warning.
        let mut lost = mesh.clone();
        let textured = lost.materials.iter().position(|m| m.base_color_texture.is_some()).expect("the shoe is textured");
        lost.materials = vec![lost.materials[textured].clone()];
        lost.primitives.iter_mut().for_each(|p| p.material = 0);
        let textured = 0;
        let t = lost.materials[textured].base_color_texture.unwrap();
        lost.textures[t].source = crate::assets::TextureSource::File("/nonexistent/shoe.png".into());
        let mut warnings = Vec::new();
        let plain = model_of(&lost, &mut warnings).unwrap();
        assert!(warnings.len() == 1 && warnings[0].contains("without texture"), "{warnings:?}");
        let f = lost.materials[textured].base_color_factor;
        let want = [linear_to_srgb(f[0]), linear_to_srgb(f[1]), linear_to_srgb(f[2])];
        assert!(plain.colors.iter().all(|c| *c == want), "one material: every vertex takes its factor");
        assert_ne!(plain.colors, model.colors);
    }

    #[test]
    fn uvs_wrap_into_the_texture() {
        assert_eq!(texel_index(0.0, 4), 0);
        assert_eq!(texel_index(0.99, 4), 3);
        assert_eq!(texel_index(1.25, 4), 1);
        assert_eq!(texel_index(-0.25, 4), 3);
    }
}
