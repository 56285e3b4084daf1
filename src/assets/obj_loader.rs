//! Wavefront OBJ + MTL through tobj. MTL diffuse maps a base colour (sRGB) texture,
//! `norm`/`map_Bump` a normal map; shininess becomes roughness.

use super::{compute_normals, keep_texture, probe_texture, Material, Primitive, RawMesh, Texture, TextureSource, Vertex};
use anyhow::{Context, Result};
use std::collections::HashMap;
use std::path::Path;

pub(super) fn load(path: &Path) -> Result<RawMesh> {
    let options = tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true };
    let base = path.parent().unwrap_or(Path::new("."));
    // tobj::load_obj, with the material libraries it reads recorded (as it finds them: beside the OBJ).
    let mtl_files = std::cell::RefCell::new(Vec::new());
    let file = std::fs::File::open(path).with_context(|| format!("opening OBJ {}", path.display()))?;
    let (models, mtl) = tobj::load_obj_buf(&mut std::io::BufReader::new(file), &options, |mtl: &Path| {
        let full = base.join(mtl);
        mtl_files.borrow_mut().push(full.clone());
        tobj::load_mtl(full)
    })
    .with_context(|| format!("parsing OBJ {}", path.display()))?;
    let mut files = mtl_files.into_inner();
    let mut warnings = Vec::new();
    let mtl_materials = match mtl {
        Ok(m) => m,
        Err(e) => {
            warnings.push(format!("mesh {}: its MTL could not be loaded ({e}); using a grey material", path.display()));
            Vec::new()
        }
    };
    let mut textures: Vec<Texture> = Vec::new();
    let mut cache: HashMap<(String, bool), Option<usize>> = HashMap::new();
    let mut load_texture = |name: &str, srgb: bool, warnings: &mut Vec<String>| -> Option<usize> {
        *cache.entry((name.to_string(), srgb)).or_insert_with(|| {
            // MTL maps may carry options (`-bm 1 file.png`): the file is the last word.
            let file_name = name.split_whitespace().last().unwrap_or(name);
            let file = base.join(file_name);
            files.push(file.clone());
            let loaded = std::fs::File::open(&file).with_context(|| format!("texture {} cannot be read", file.display())).and_then(|f| {
                probe_texture(&file.display().to_string(), std::io::BufReader::new(f), srgb, TextureSource::File(file.clone()))
            });
            keep_texture(loaded, &mut textures, warnings, path)
        })
    };
    let mut materials: Vec<Material> = mtl_materials
        .iter()
        .map(|m| {
            let d = m.diffuse.unwrap_or([0.8, 0.8, 0.8]);
            let alpha = m.dissolve.unwrap_or(1.0);
            // Blinn-Phong exponent to GGX roughness (Walter et al.'s α = sqrt(2 / (n + 2))).
            let roughness = m.shininess.map(|n| (2.0 / (n.max(0.0) + 2.0)).sqrt().sqrt()).unwrap_or(0.7).clamp(0.05, 1.0);
            let mut mat = Material::plain(&m.name, [d[0], d[1], d[2], alpha], roughness);
            mat.base_color_texture = m.diffuse_texture.as_deref().and_then(|t| load_texture(t, true, &mut warnings));
            mat.normal_texture = m.normal_texture.as_deref().and_then(|t| load_texture(t, false, &mut warnings));
            mat
        })
        .collect();
    let default_material = materials.len();
    materials.push(Material::plain("default", [0.8, 0.8, 0.8, 1.0], 0.7));

    let mut primitives = Vec::new();
    for model in models {
        let m = &model.mesh;
        if m.indices.is_empty() {
            continue;
        }
        let n = m.positions.len() / 3;
        let has_normals = m.normals.len() == m.positions.len();
        let has_uvs = m.texcoords.len() / 2 == n;
        let mut vertices: Vec<Vertex> = (0..n)
            .map(|i| Vertex {
                position: [m.positions[3 * i], m.positions[3 * i + 1], m.positions[3 * i + 2]],
                normal: if has_normals { [m.normals[3 * i], m.normals[3 * i + 1], m.normals[3 * i + 2]] } else { [0.0, 1.0, 0.0] },
                // OBJ's v runs up the image; textures are stored top row first.
                uv: if has_uvs { [m.texcoords[2 * i], 1.0 - m.texcoords[2 * i + 1]] } else { [0.0, 0.0] },
            })
            .collect();
        if !has_normals {
            compute_normals(&mut vertices, &m.indices);
        }
        let material = m.material_id.filter(|&i| i < default_material).unwrap_or(default_material);
        primitives.push(Primitive { vertices, indices: m.indices.clone(), material, variant_materials: vec![], double_sided: true });
    }
    Ok(RawMesh { primitives, materials, textures, variants: vec![], warnings, up_known: None, winding_from_geometry: true, files })
}
