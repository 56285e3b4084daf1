//! glTF 2.0 (.gltf, .glb): node transforms, metallic-roughness materials with base colour,
//! normal, metallic-roughness and occlusion textures, KHR_materials_variants.

use super::{compute_normals, keep_texture, probe_texture, Material, Primitive, RawMesh, Texture, TextureSource, Vertex};
use crate::conventions::Axis;
use anyhow::{Context, Result};
use glam::{Mat3, Mat4, Vec3};
use std::collections::HashMap;
use std::path::Path;

pub(super) fn load(path: &Path) -> Result<RawMesh> {
    let gltf = gltf::Gltf::open(path).with_context(|| format!("parsing glTF {}", path.display()))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let document = gltf.document;
    let buffers =
        gltf::import_buffers(&document, Some(base), gltf.blob).with_context(|| format!("reading the buffers of {}", path.display()))?;
    let mut warnings = Vec::new();
    let variants: Vec<String> = document.variants().map(|vs| vs.map(|v| v.name().to_string()).collect()).unwrap_or_default();
    let buffer_files = document.buffers().filter_map(|b| match b.source() {
        gltf::buffer::Source::Uri(uri) if !uri.starts_with("data:") => Some(base.join(percent_decode(uri))),
        _ => None,
    });
    let mut images = Images { path, base, buffers: &buffers, textures: Vec::new(), slots: HashMap::new(), files: buffer_files.collect() };
    let mut materials: Vec<Material> = document.materials().map(|m| material(&m, &mut images, &mut warnings)).collect();
    let (textures, files) = (images.textures, images.files);
    let default_material = materials.len();
    materials.push(Material::plain("default", [0.8, 0.8, 0.8, 1.0], 0.6));

    let mut primitives = Vec::new();
    let scene = document.default_scene().or_else(|| document.scenes().next());
    let roots: Vec<gltf::Node> = match scene {
        Some(s) => s.nodes().collect(),
        None => document.nodes().collect(),
    };
    let mut stack: Vec<(gltf::Node, Mat4)> = roots.into_iter().map(|n| (n, Mat4::IDENTITY)).collect();
    while let Some((node, parent)) = stack.pop() {
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    warnings.push(format!(
                        "mesh {}: primitive {} of {:?} is {:?}, not triangles; skipped",
                        path.display(),
                        prim.index(),
                        mesh.name().unwrap_or(""),
                        prim.mode()
                    ));
                    continue;
                }
                primitives.extend(primitive(&prim, world, &buffers, variants.len(), default_material));
            }
        }
        for child in node.children() {
            stack.push((child, world));
        }
    }
    Ok(RawMesh { primitives, materials, textures, variants, warnings, up_known: Some(Axis::PosY), winding_from_geometry: false, files })
}

/// The file's images, probed once per (image, colour space) on first use.
struct Images<'a> {
    path: &'a Path,
    base: &'a Path,
    buffers: &'a [gltf::buffer::Data],
    textures: Vec<Texture>,
    slots: HashMap<(usize, bool), Option<usize>>,
    /// The files read besides the glTF: its buffers, then its images as they are probed.
    files: Vec<std::path::PathBuf>,
}

impl Images<'_> {
    /// The texture index of `tex`; `None` (with a warning) when it cannot be read or decoded.
    fn get(&mut self, tex: gltf::texture::Texture, srgb: bool, warnings: &mut Vec<String>) -> Option<usize> {
        let image = tex.source();
        if let Some(slot) = self.slots.get(&(image.index(), srgb)) {
            return *slot;
        }
        let slot = self.decode(&image, srgb, warnings);
        self.slots.insert((image.index(), srgb), slot);
        slot
    }

    fn decode(&mut self, image: &gltf::Image, srgb: bool, warnings: &mut Vec<String>) -> Option<usize> {
        let probed = match image.source() {
            gltf::image::Source::Uri { uri, .. } => {
                let file = self.base.join(percent_decode(uri));
                self.files.push(file.clone());
                // Only as far as its header: a catalog's textures are decoded when drawn.
                match std::fs::File::open(&file) {
                    Ok(f) => {
                        probe_texture(&file.display().to_string(), std::io::BufReader::new(f), srgb, TextureSource::File(file.clone()))
                    }
                    Err(e) => {
                        warnings.push(format!(
                            "mesh {}: texture {} cannot be read ({e}); rendering with the base colour",
                            self.path.display(),
                            file.display()
                        ));
                        return None;
                    }
                }
            }
            gltf::image::Source::View { view, .. } => {
                let data = &self.buffers[view.buffer().index()];
                let shared = std::sync::Arc::new(data[view.offset()..view.offset() + view.length()].to_vec());
                let name = format!("{} (embedded image {})", self.path.display(), image.index());
                probe_texture(&name, std::io::Cursor::new(shared.as_slice()), srgb, TextureSource::Encoded(std::sync::Arc::clone(&shared)))
            }
        };
        keep_texture(probed, &mut self.textures, warnings, self.path)
    }
}

/// A glTF metallic-roughness material with its textures.
fn material(m: &gltf::Material, images: &mut Images, warnings: &mut Vec<String>) -> Material {
    let pbr = m.pbr_metallic_roughness();
    let mut mat = Material::plain(m.name().unwrap_or("material"), pbr.base_color_factor(), pbr.roughness_factor());
    mat.metallic_factor = pbr.metallic_factor();
    mat.base_color_texture = pbr.base_color_texture().and_then(|t| images.get(t.texture(), true, warnings));
    mat.metallic_roughness_texture = pbr.metallic_roughness_texture().and_then(|t| images.get(t.texture(), false, warnings));
    if let Some(n) = m.normal_texture() {
        mat.normal_scale = n.scale();
        mat.normal_texture = images.get(n.texture(), false, warnings);
    }
    if let Some(o) = m.occlusion_texture() {
        mat.occlusion_strength = o.strength();
        mat.occlusion_texture = images.get(o.texture(), false, warnings);
    }
    mat
}

/// A triangle primitive in the mesh's frame (`world`: its node's transform); `None` without positions.
fn primitive(
    prim: &gltf::Primitive,
    world: Mat4,
    buffers: &[gltf::buffer::Data],
    variants: usize,
    default_material: usize,
) -> Option<Primitive> {
    let normal_m = Mat3::from_mat4(world).inverse().transpose();
    let reader = prim.reader(|b| Some(&buffers[b.index()]));
    let positions: Vec<[f32; 3]> = reader.read_positions()?.collect();
    let normals: Option<Vec<[f32; 3]>> = reader.read_normals().map(|n| n.collect());
    let uvs: Option<Vec<[f32; 2]>> = reader.read_tex_coords(0).map(|t| t.into_f32().collect());
    let mut indices: Vec<u32> = match reader.read_indices() {
        Some(i) => i.into_u32().collect(),
        None => (0..positions.len() as u32).collect(),
    };
    let mut vertices: Vec<Vertex> = positions
        .iter()
        .enumerate()
        .map(|(i, p)| Vertex {
            position: world.transform_point3(Vec3::from_array(*p)).to_array(),
            normal: normals
                .as_ref()
                .map(|n| (normal_m * Vec3::from_array(n[i])).normalize_or(Vec3::Y).to_array())
                .unwrap_or([0.0, 1.0, 0.0]),
            uv: uvs.as_ref().map(|u| u[i]).unwrap_or([0.0, 0.0]),
        })
        .collect();
    if world.determinant() < 0.0 {
        for t in indices.chunks_exact_mut(3) {
            t.swap(1, 2);
        }
    }
    if normals.is_none() {
        compute_normals(&mut vertices, &indices);
    }
    let mut variant_materials = vec![None; variants];
    for mapping in prim.mappings() {
        let mi = mapping.material().index().unwrap_or(default_material);
        for &v in mapping.variants() {
            if let Some(slot) = variant_materials.get_mut(v as usize) {
                *slot = Some(mi);
            }
        }
    }
    Some(Primitive {
        vertices,
        indices,
        material: prim.material().index().unwrap_or(default_material),
        variant_materials,
        double_sided: prim.material().double_sided(),
    })
}

/// glTF URIs are percent-encoded (`My%20Texture.png`).
fn percent_decode(uri: &str) -> String {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            if let Ok(v) = u8::from_str_radix(&uri[i + 1..i + 3], 16) {
                out.push(v);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    #[test]
    fn percent_decoding() {
        assert_eq!(super::percent_decode("My%20Tex.png"), "My Tex.png");
        assert_eq!(super::percent_decode("plain.jpg"), "plain.jpg");
        assert_eq!(super::percent_decode("bad%zz"), "bad%zz");
    }

    /// Packs a .gltf with one external buffer into a .glb (the buffer becomes the BIN chunk).
    fn pack_glb(gltf: &std::path::Path, glb: &std::path::Path) {
        let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(gltf).unwrap()).unwrap();
        let uri = json["buffers"][0]["uri"].as_str().unwrap().to_string();
        let mut bin = std::fs::read(gltf.with_file_name(uri)).unwrap();
        json["buffers"][0].as_object_mut().unwrap().remove("uri");
        let mut text = serde_json::to_vec(&json).unwrap();
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let total = 12 + 8 + text.len() + 8 + bin.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&text);
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&bin);
        std::fs::write(glb, out).unwrap();
    }

    #[test]
    #[ignore = "needs ../shared"]
    fn glb_loads_like_its_gltf() {
        let shared = crate::testing::shared();
        let src = shared.join("assets/meshes/materials-variants-shoe");
        let dir = tempfile::tempdir().unwrap();
        for e in std::fs::read_dir(&src).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "jpg") {
                std::fs::copy(&p, dir.path().join(p.file_name().unwrap())).unwrap();
            }
        }
        let glb = dir.path().join("shoe.glb");
        pack_glb(&src.join("MaterialsVariantsShoe.gltf"), &glb);
        let a = crate::assets::load_mesh(&src.join("MaterialsVariantsShoe.gltf"), &Default::default()).unwrap();
        let b = crate::assets::load_mesh(&glb, &Default::default()).unwrap();
        assert_eq!(a.triangle_count(), b.triangle_count());
        assert_eq!(a.variants, b.variants);
        assert_eq!(a.textures.len(), b.textures.len());
        assert!(b.warnings.is_empty(), "{:?}", b.warnings);
        assert!((a.box_size - b.box_size).length() < 1e-9);
        // The same geometry, vertex for vertex (positions, normals, UVs), the same materials and
        // the same texels.
        assert_eq!(a.primitives.len(), b.primitives.len());
        for (p, q) in a.primitives.iter().zip(&b.primitives) {
            let raw = |v: &[crate::assets::Vertex]| {
                v.iter().flat_map(|v| v.position.into_iter().chain(v.normal).chain(v.uv)).map(f32::to_bits).collect::<Vec<_>>()
            };
            assert!(raw(&p.vertices) == raw(&q.vertices), "vertices differ");
            assert_eq!(
                (&p.indices, p.material, &p.variant_materials, p.double_sided),
                (&q.indices, q.material, &q.variant_materials, q.double_sided)
            );
        }
        assert_eq!(format!("{:?}", a.materials), format!("{:?}", b.materials));
        for (s, t) in a.textures.iter().zip(&b.textures) {
            assert_eq!((s.width, s.height, s.srgb), (t.width, t.height, t.srgb));
            assert!(s.rgba().unwrap() == t.rgba().unwrap(), "texture {} differs", s.name);
        }
    }
}
