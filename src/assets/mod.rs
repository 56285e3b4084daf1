//! Meshes and materials, brought into the canonical object frame of DESIGN.md
//! (+y up out of the sole, +z toward the toe, metres, box centred on the origin).

pub(crate) mod cache;
mod canonical;
pub(crate) mod catalog;
pub(crate) mod detail;
mod gltf_loader;
pub(crate) mod mirror;
mod obj_loader;
pub(crate) mod procedural_shoe;
pub(crate) mod resting;
#[cfg(test)]
pub(crate) mod shoe_kinds;

use crate::config::{Foot, MeshOverrides};
use crate::conventions::Axis;
pub(crate) use canonical::{category_length_prior, find_sidecar, CanonicalFrame};

use anyhow::{bail, Context, Result};
use glam::{DVec3, Vec3};
use std::path::{Path, PathBuf};

/// One vertex as the renderer consumes it.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub uv: [f32; 2],
}

/// A texture of a mesh, `width` × `height` (read from its header when the mesh is loaded);
/// `srgb` says how the renderer must sample it. Files are decoded only when the mesh is
/// uploaded, so a catalog of hundreds of scans holds no pixels until it draws them.
#[derive(Clone, Debug)]
pub(crate) struct Texture {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub srgb: bool,
    pub source: TextureSource,
}

/// Where a texture's pixels are.
#[derive(Clone, Debug)]
pub(crate) enum TextureSource {
    /// Decoded RGBA8 (procedural textures).
    Pixels(std::sync::Arc<Vec<u8>>),
    /// An image file beside the mesh.
    File(PathBuf),
    /// Encoded image bytes embedded in the mesh file (a .glb's buffer view).
    Encoded(std::sync::Arc<Vec<u8>>),
}

impl Texture {
    pub(crate) fn from_pixels(name: &str, width: u32, height: u32, rgba: Vec<u8>, srgb: bool) -> Texture {
        Texture { name: name.to_string(), width, height, srgb, source: TextureSource::Pixels(std::sync::Arc::new(rgba)) }
    }

    /// The sizes of its mip levels, full size first, down to 1×1 (halving, at least 1).
    pub(crate) fn mip_sizes(&self) -> impl Iterator<Item = (u32, u32)> {
        let levels = 32 - self.width.max(self.height).leading_zeros();
        std::iter::successors(Some((self.width, self.height)), |&(w, h)| Some(((w / 2).max(1), (h / 2).max(1)))).take(levels as usize)
    }

    /// RGBA8 bytes of its full mip chain.
    pub(crate) fn mip_chain_bytes(&self) -> u64 {
        self.mip_sizes().map(|(w, h)| u64::from(w) * u64::from(h) * 4).sum()
    }

    /// Its RGBA8 pixels, decoded now; `Err` names the texture and why (a file damaged past
    /// its header, or changed since the mesh was loaded).
    pub(crate) fn rgba(&self) -> Result<Vec<u8>> {
        let decoded = match &self.source {
            TextureSource::Pixels(p) => return Ok(p.as_ref().clone()),
            TextureSource::File(path) => {
                let bytes = std::fs::read(path).with_context(|| format!("reading texture {}", self.name))?;
                image::load_from_memory(&bytes)
            }
            TextureSource::Encoded(bytes) => image::load_from_memory(bytes),
        }
        .with_context(|| format!("decoding texture {}", self.name))?
        .into_rgba8();
        if (decoded.width(), decoded.height()) != (self.width, self.height) {
            bail!(
                "texture {} is {}×{} now, {}×{} when its mesh was loaded",
                self.name,
                decoded.width(),
                decoded.height(),
                self.width,
                self.height
            );
        }
        Ok(decoded.into_raw())
    }
}

/// glTF metallic-roughness material; OBJ materials map onto it.
#[derive(Clone, Debug)]
pub(crate) struct Material {
    pub name: String,
    pub base_color_factor: [f32; 4],
    pub metallic_factor: f32,
    pub roughness_factor: f32,
    pub normal_scale: f32,
    pub occlusion_strength: f32,
    pub base_color_texture: Option<usize>,
    /// G = roughness, B = metallic (glTF).
    pub metallic_roughness_texture: Option<usize>,
    pub normal_texture: Option<usize>,
    /// R = occlusion (glTF).
    pub occlusion_texture: Option<usize>,
}

impl Material {
    /// The textures it samples.
    pub(crate) fn textures(&self) -> impl Iterator<Item = usize> {
        [self.base_color_texture, self.metallic_roughness_texture, self.normal_texture, self.occlusion_texture].into_iter().flatten()
    }

    pub(crate) fn plain(name: &str, base_color: [f32; 4], roughness: f32) -> Self {
        Material {
            name: name.to_string(),
            base_color_factor: base_color,
            metallic_factor: 0.0,
            roughness_factor: roughness,
            normal_scale: 1.0,
            occlusion_strength: 1.0,
            base_color_texture: None,
            metallic_roughness_texture: None,
            normal_texture: None,
            occlusion_texture: None,
        }
    }
}

/// Random material variation of one object (multipliers; 1 = as authored).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct MaterialJitter {
    pub tint: [f32; 3],
    pub roughness: f32,
    pub specular: f32,
}

impl Default for MaterialJitter {
    fn default() -> Self {
        MaterialJitter { tint: [1.0; 3], roughness: 1.0, specular: 1.0 }
    }
}

/// A triangle list with one material (and, with KHR_materials_variants, one per variant).
#[derive(Clone, Debug)]
pub(crate) struct Primitive {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
    pub material: usize,
    /// `variant_materials[v]` = material for variant v, where the primitive maps it.
    pub variant_materials: Vec<Option<usize>>,
    /// Back faces must be drawn (open or inconsistently wound surface, or glTF `doubleSided`).
    /// Otherwise triangles are counter-clockwise seen from outside and back faces are culled.
    pub double_sided: bool,
}

impl Primitive {
    /// The material drawn for `variant` (its own, where the variant does not map one).
    pub(crate) fn material_for(&self, variant: Option<usize>) -> usize {
        material_for(self.material, &self.variant_materials, variant)
    }
}

/// The one rule for which material a primitive draws with under a KHR_materials_variants
/// variant, shared by the renderer's draw ranges and the upload that decodes only what is drawn.
pub(crate) fn material_for(material: usize, variant_materials: &[Option<usize>], variant: Option<usize>) -> usize {
    variant.and_then(|v| variant_materials.get(v).copied().flatten()).unwrap_or(material)
}

/// A mesh in its canonical object frame with its tight box.
#[derive(Clone, Debug)]
pub(crate) struct MeshAsset {
    /// Stable identifier written into labels (the file stem, or the config's `id`).
    pub id: String,
    pub path: PathBuf,
    pub category: String,
    pub primitives: Vec<Primitive>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    /// Names of the KHR_materials_variants variants (empty: none).
    pub variants: Vec<String>,
    /// Size of the tight box (w, h, d) along the canonical x, y, z.
    pub box_size: DVec3,
    pub frame: CanonicalFrame,
    /// Attribution text from a SOURCE.txt / LICENSE beside the mesh, if any.
    pub attribution: Option<String>,
    pub warnings: Vec<String>,
    /// How front faces were decided (for the manifest).
    pub winding: String,
    /// Of the solid (or of the surface, when open), canonical frame.
    pub centre_of_mass: DVec3,
    /// The stable ways it can lie on a plane, most likely first (empty for the floor).
    pub resting: Vec<resting::RestingPose>,
    /// Its simplified copies, finest first, with their measured errors (`detail`); empty for
    /// a mesh too small to gain from one, or one made in code.
    pub detail: Vec<detail::DetailLevel>,
    /// How often it is drawn relative to the job's other meshes (its `[[meshes]]` weight).
    pub weight: f64,
    /// Which foot it is for, where its sidecar or the config says (`mirror` turns it).
    pub foot: Option<Foot>,
    /// The mirror image of the mesh its files hold (`mirror`).
    pub mirrored: bool,
}

impl MeshAsset {
    /// Double-sided scenery made in code (what `make-assets` renders its scenes from): its
    /// `parts` (primitives, materials, textures) as modelled, +y up and +z front, no levels
    /// of detail, no resting poses.
    pub(crate) fn scenery(
        id: &str,
        category: &str,
        parts: (Vec<Primitive>, Vec<Material>, Vec<Texture>),
        box_size: DVec3,
        centre_of_mass: DVec3,
    ) -> MeshAsset {
        let (primitives, materials, textures) = parts;
        let procedural = || "procedural".to_string();
        MeshAsset {
            detail: Vec::new(),
            id: id.into(),
            path: procedural().into(),
            category: category.into(),
            primitives,
            materials,
            textures,
            variants: vec![],
            box_size,
            frame: CanonicalFrame {
                up: Axis::PosY,
                front: Axis::PosZ,
                scale: 1.0,
                up_from: procedural(),
                front_from: procedural(),
                scale_from: procedural(),
                centre_offset: [0.0; 3],
            },
            attribution: None,
            warnings: vec![],
            winding: "procedural (double-sided)".into(),
            centre_of_mass,
            resting: vec![],
            weight: 1.0,
            foot: None,
            mirrored: false,
        }
    }

    /// The materials instances drawn with `variants` use (sorted, no repeats).
    pub(crate) fn materials_drawn(&self, variants: impl IntoIterator<Item = Option<usize>> + Clone) -> Vec<usize> {
        let mut used: Vec<usize> = self.primitives.iter().flat_map(|p| variants.clone().into_iter().map(|v| p.material_for(v))).collect();
        used.sort_unstable();
        used.dedup();
        used
    }

    /// The textures `materials` sample (sorted, no repeats).
    pub(crate) fn textures_of(&self, materials: &[usize]) -> Vec<usize> {
        let mut used: Vec<usize> = materials.iter().flat_map(|&m| self.materials[m].textures()).collect();
        used.sort_unstable();
        used.dedup();
        used
    }

    /// What uploading `materials` puts on the GPU: vertices and indices, every level of
    /// detail's too (32 and 4 bytes each, as uploaded), and the textures those materials sample with their full mip chains.
    pub(crate) fn gpu_bytes(&self, materials: &[usize]) -> u64 {
        let geometry: u64 = self.primitives.iter().map(|p| (p.vertices.len() * 32 + p.indices.len() * 4) as u64).sum::<u64>()
            + self.detail.iter().flat_map(|l| &l.indices).map(|i| i.len() as u64 * 4).sum::<u64>();
        geometry + self.textures_of(materials).iter().map(|&t| self.textures[t].mip_chain_bytes()).sum::<u64>()
    }

    pub(crate) fn triangle_count(&self) -> usize {
        self.primitives.iter().map(|p| p.indices.len() / 3).sum()
    }

    /// All vertex positions (canonical frame), for projection-based bounds.
    pub(crate) fn positions(&self) -> impl Iterator<Item = Vec3> + '_ {
        self.primitives.iter().flat_map(|p| p.vertices.iter().map(|v| Vec3::from_array(v.position)))
    }

    /// A coarse copy of the surface for casting shadows (soft shadows need no detail): vertex
    /// clustering on a grid of `cells` along the longest side. Each cell's vertices merge into
    /// their mean; triangles that collapse are dropped. Positions and triangle indices.
    pub(crate) fn shadow_proxy(&self, cells: u32) -> (Vec<Vec3>, Vec<u32>) {
        let (lo, hi) = self.positions().fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(p), hi.max(p)));
        let size = (hi - lo).max_element().max(1e-9) / cells.max(1) as f32;
        let mut cell_of: std::collections::HashMap<[i32; 3], u32> = std::collections::HashMap::new();
        let mut sums: Vec<(Vec3, u32)> = Vec::new();
        let mut indices = Vec::new();
        for p in &self.primitives {
            let ids: Vec<u32> = p
                .vertices
                .iter()
                .map(|v| {
                    let q = Vec3::from_array(v.position);
                    let key = ((q - lo) / size).floor().as_ivec3().to_array();
                    let id = *cell_of.entry(key).or_insert_with(|| {
                        sums.push((Vec3::ZERO, 0));
                        sums.len() as u32 - 1
                    });
                    sums[id as usize].0 += q;
                    sums[id as usize].1 += 1;
                    id
                })
                .collect();
            for t in p.indices.chunks_exact(3) {
                let [a, b, c] = [ids[t[0] as usize], ids[t[1] as usize], ids[t[2] as usize]];
                if a != b && b != c && a != c {
                    indices.extend_from_slice(&[a, b, c]);
                }
            }
        }
        (sums.into_iter().map(|(s, n)| s / n as f32).collect(), indices)
    }
}

/// Raw geometry from a loader, in source coordinates, before the canonical transform.
pub(crate) struct RawMesh {
    pub primitives: Vec<Primitive>,
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    pub variants: Vec<String>,
    pub warnings: Vec<String>,
    /// glTF says +y is up; OBJ says nothing.
    pub up_known: Option<Axis>,
    /// OBJ has no double-sided flag: find the winding from the geometry.
    pub winding_from_geometry: bool,
    /// Every file the loader read, or tried to, besides the mesh file: buffers, material
    /// libraries, textures (whether a cached summary still holds).
    pub files: Vec<PathBuf>,
}

/// Loads a glTF (.gltf/.glb) or OBJ mesh and moves it into the canonical frame, with its
/// resting poses. `overrides` (from the config) win over a sidecar, which wins over the guess.
pub(crate) fn load_mesh(path: &Path, overrides: &MeshOverrides) -> Result<MeshAsset> {
    load_mesh_with(path, overrides, true)
}

/// `load_mesh`, finding the resting poses only when `find_resting` (a convex hull per mesh:
/// a job that places everything upright leaves it out), and its levels of detail.
pub(crate) fn load_mesh_with(path: &Path, overrides: &MeshOverrides, find_resting: bool) -> Result<MeshAsset> {
    let (mut asset, _) = load_geometry(path, overrides)?;
    let (levels, resting) = rayon::join(|| detail::detail_levels(&asset), || find_resting.then(|| resting_of(&asset)));
    asset.detail = levels;
    if let Some(found) = resting {
        keep_resting(&mut asset, found);
    }
    Ok(asset)
}

/// A mesh in its canonical frame, without its levels of detail or resting poses (derived
/// from this, and cached: `catalog`), with every file it was read from: the mesh file, what
/// the loader read beside it, its sidecar and attribution files (those that exist or not).
pub(crate) fn load_geometry(path: &Path, overrides: &MeshOverrides) -> Result<(MeshAsset, Vec<PathBuf>)> {
    // The loaders' own errors for a missing file lose the system's reason ("open file failed").
    std::fs::metadata(path).with_context(|| format!("mesh {}", path.display()))?;
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    let raw = match ext.as_str() {
        "gltf" | "glb" => gltf_loader::load(path),
        "obj" => obj_loader::load(path),
        _ => bail!("mesh {}: unsupported extension {:?} (expected .gltf, .glb or .obj)", path.display(), ext),
    }
    .with_context(|| format!("loading mesh {}", path.display()))?;
    let triangles: usize = raw.primitives.iter().map(|p| p.indices.len() / 3).sum();
    if triangles == 0 {
        bail!("mesh {} has no triangles", path.display());
    }
    for p in &raw.primitives {
        if p.vertices.iter().any(|v| !v.position.iter().all(|c| c.is_finite())) {
            bail!("mesh {} has non-finite vertex positions", path.display());
        }
        if let Some(bad) = p.indices.iter().find(|&&i| i as usize >= p.vertices.len()) {
            bail!("mesh {}: index {bad} is past its {} vertices", path.display(), p.vertices.len());
        }
    }
    let mut raw = raw;
    let mut files = vec![path.to_path_buf()];
    files.append(&mut raw.files);
    let winding = if raw.winding_from_geometry {
        let w = analyze_winding(&raw.primitives);
        for p in &mut raw.primitives {
            p.double_sided = w == Winding::Open;
            if w == Winding::Inward {
                for t in p.indices.chunks_exact_mut(3) {
                    t.swap(1, 2);
                }
            }
        }
        match w {
            Winding::Outward => "closed, counter-clockwise outward (back faces culled)",
            Winding::Inward => "closed, clockwise outward: flipped (back faces culled)",
            Winding::Open => "open or inconsistent (drawn double-sided)",
        }
        .to_string()
    } else {
        "glTF doubleSided flags".to_string()
    };
    let sidecar = find_sidecar(path)?;
    files.push(canonical::sidecar_path(path));
    let mut asset = canonical::canonicalize(raw, path, overrides, sidecar.as_ref())
        .with_context(|| format!("mesh {}: its canonical frame", path.display()))?;
    asset.winding = winding;
    asset.attribution = read_attribution(path);
    files.extend(ATTRIBUTION_FILES.iter().filter_map(|name| Some(path.parent()?.join(name))));
    Ok((asset, files))
}

/// The mesh's resting poses, from the vertices its triangles use (stray ones would lift the
/// mesh off the plane).
pub(crate) fn resting_of(asset: &MeshAsset) -> Result<Vec<resting::RestingPose>> {
    let used = asset.primitives.iter().flat_map(|p| p.indices.iter().map(|&i| Vec3::from_array(p.vertices[i as usize].position)));
    resting::resting_poses(used, asset.centre_of_mass)
}

/// Keeps the resting poses found, or says why the mesh is only placed upright.
pub(crate) fn keep_resting(asset: &mut MeshAsset, found: Result<Vec<resting::RestingPose>>) {
    let path = asset.path.display();
    match found {
        Ok(poses) if !poses.is_empty() => asset.resting = poses,
        Ok(_) => asset.warnings.push(format!("mesh {path}: no resting pose found; it is only placed upright")),
        Err(e) => asset.warnings.push(format!("mesh {path}: its resting poses cannot be found ({e:#}); it is only placed upright")),
    }
}

/// The files beside a mesh its attribution is read from, in order.
const ATTRIBUTION_FILES: [&str; 3] = ["SOURCE.txt", "LICENSE", "LICENSE.txt"];

/// Attribution from SOURCE.txt (or LICENSE) beside the mesh: third-party assets carry one.
fn read_attribution(path: &Path) -> Option<String> {
    let dir = path.parent()?;
    for name in ATTRIBUTION_FILES {
        if let Ok(text) = std::fs::read_to_string(dir.join(name)) {
            return Some(text.trim().to_string());
        }
    }
    None
}

/// A texture from its encoded bytes, read as far as its header (format, size) without
/// decoding the pixels; `Err` carries the reason for the caller's warning.
pub(crate) fn probe_texture(
    name: &str,
    encoded: impl std::io::BufRead + std::io::Seek,
    srgb: bool,
    source: TextureSource,
) -> Result<Texture> {
    let reader = image::ImageReader::new(encoded).with_guessed_format().with_context(|| format!("reading texture {name}"))?;
    if reader.format().is_none() {
        bail!("texture {name} is not an image this build reads (PNG, JPEG, WebP)");
    }
    let (width, height) = reader.into_dimensions().with_context(|| format!("decoding texture {name}"))?;
    if width == 0 || height == 0 {
        bail!("texture {name} has zero size");
    }
    Ok(Texture { name: name.to_string(), width, height, srgb, source })
}

/// How a mesh's triangles are wound, found from its welded edges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Winding {
    /// Closed, consistent, counter-clockwise seen from outside.
    Outward,
    /// Closed and consistent, but clockwise seen from outside.
    Inward,
    /// Open or inconsistent: draw both sides.
    Open,
}

/// Welds vertices by position and checks that every edge is shared by exactly two triangles
/// that run it in opposite directions (a closed, consistently wound surface); the sign of
/// the enclosed volume then says whether the winding faces out.
pub(crate) fn analyze_winding(primitives: &[Primitive]) -> Winding {
    use std::collections::HashMap;
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for v in primitives.iter().flat_map(|p| &p.vertices) {
        lo = lo.min(Vec3::from_array(v.position));
        hi = hi.max(Vec3::from_array(v.position));
    }
    let cell = ((hi - lo).max_element() * 1e-6).max(f32::MIN_POSITIVE);
    let mut ids: HashMap<[i64; 3], u32> = HashMap::new();
    let mut key = |p: [f32; 3]| -> u32 {
        let k = p.map(|c| (c / cell).round() as i64);
        let n = ids.len() as u32;
        *ids.entry(k).or_insert(n)
    };
    let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
    let mut volume = 0.0f64;
    for p in primitives {
        let welded: Vec<u32> = p.vertices.iter().map(|v| key(v.position)).collect();
        for t in p.indices.chunks_exact(3) {
            let w = [welded[t[0] as usize], welded[t[1] as usize], welded[t[2] as usize]];
            if w[0] == w[1] || w[1] == w[2] || w[0] == w[2] {
                continue; // degenerate after welding
            }
            for (a, b) in [(w[0], w[1]), (w[1], w[2]), (w[2], w[0])] {
                let (key, dir) = if a < b { ((a, b), 1) } else { ((b, a), -1) };
                let e = edges.entry(key).or_insert(0);
                // Two uses in opposite directions sum to 0; track uses in the high bits.
                *e += dir + 1000;
            }
            let v = |i: u32| glam::DVec3::from_array(p.vertices[t[i as usize] as usize].position.map(f64::from));
            volume += v(0).dot(v(1).cross(v(2))) / 6.0;
        }
    }
    let closed = !edges.is_empty() && edges.values().all(|&e| e == 2000);
    match (closed, volume > 0.0) {
        (true, true) => Winding::Outward,
        (true, false) => Winding::Inward,
        _ => Winding::Open,
    }
}

/// Keeps a decoded texture (its index) or turns the failure into the mesh's warning:
/// a mesh with a broken texture still renders, with its base colour.
pub(crate) fn keep_texture(loaded: Result<Texture>, textures: &mut Vec<Texture>, warnings: &mut Vec<String>, mesh: &Path) -> Option<usize> {
    match loaded {
        Ok(t) => {
            textures.push(t);
            Some(textures.len() - 1)
        }
        Err(e) => {
            warnings.push(format!("mesh {}: {e:#}; rendering with the base colour", mesh.display()));
            None
        }
    }
}

/// Smooth per-vertex normals (area weighted) for meshes that carry none.
pub(crate) fn compute_normals(vertices: &mut [Vertex], indices: &[u32]) {
    let mut acc = vec![Vec3::ZERO; vertices.len()];
    for t in indices.chunks_exact(3) {
        let [a, b, c] = [t[0] as usize, t[1] as usize, t[2] as usize];
        let pa = Vec3::from_array(vertices[a].position);
        let n = (Vec3::from_array(vertices[b].position) - pa).cross(Vec3::from_array(vertices[c].position) - pa);
        for i in [a, b, c] {
            acc[i] += n;
        }
    }
    for (v, n) in vertices.iter_mut().zip(acc) {
        v.normal = n.normalize_or(Vec3::Y).to_array();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uploads_cover_the_materials_and_textures_of_the_drawn_variants_only() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("meshes/procedural-shoe/shoe.obj");
        let mut mesh = load_mesh_with(&path, &MeshOverrides::default(), false).unwrap();
        mesh.textures = vec![
            Texture::from_pixels("a", 64, 32, vec![0; 64 * 32 * 4], true),
            Texture::from_pixels("b", 16, 16, vec![0; 16 * 16 * 4], false),
        ];
        let mut second = Material::plain("second", [1.0; 4], 0.5);
        (second.base_color_texture, second.normal_texture) = (Some(1), Some(0));
        let mut first = Material::plain("first", [1.0; 4], 0.5);
        first.base_color_texture = Some(0);
        mesh.materials = vec![first, second];
        for p in &mut mesh.primitives {
            p.material = 0;
            p.variant_materials = vec![None, Some(1)];
        }
        assert_eq!(mesh.materials_drawn([None]), vec![0]);
        assert_eq!(mesh.materials_drawn([Some(0)]), vec![0], "variant 0 maps nothing: the primitive's own");
        assert_eq!(mesh.materials_drawn([Some(1)]), vec![1]);
        assert_eq!(mesh.materials_drawn([Some(1), None, Some(1)]), vec![0, 1]);
        assert_eq!(mesh.textures_of(&[1]), vec![0, 1]);
        assert_eq!(mesh.textures_of(&[0]), vec![0]);
        // 64×32 down to 1×1: 2048 + 512 + 128 + 32 + 8 + 2 + 1 texels; 16×16: 256 + 64 + 16 + 4 + 1.
        assert_eq!(mesh.textures[0].mip_sizes().last(), Some((1, 1)));
        let geometry = mesh.gpu_bytes(&[]);
        assert_eq!(mesh.gpu_bytes(&[0]) - geometry, 4 * 2731);
        assert_eq!(mesh.gpu_bytes(&[1]) - geometry, 4 * (2731 + 341));
        let vertices: usize = mesh.primitives.iter().map(|p| p.vertices.len()).sum();
        let levels: usize = mesh.detail.iter().map(|l| l.triangles() * 12).sum();
        assert!(levels > 0, "the bundled shoe has levels of detail");
        assert_eq!(geometry as usize, vertices * std::mem::size_of::<Vertex>() + mesh.triangle_count() * 12 + levels);
    }
}
