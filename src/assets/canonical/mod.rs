//! Bringing a mesh into the canonical object frame: which source axis is up, which is
//! front, what the metric scale is. Decided by, in order: the config's per-mesh settings, a
//! sidecar `<stem>.arsynth.toml` beside the mesh, the source's convention (glTF +y up, Google
//! Scanned Objects +z up), a guess: up from the support (`support.rs`), front from the
//! height and width profiles (`front.rs`). Units are taken as metres.

mod front;
mod support;

use super::{MeshAsset, RawMesh};
use crate::config::MeshOverrides;
use crate::conventions::Axis;
use anyhow::{bail, Context, Result};
use glam::{DMat3, DVec3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use support::Surface;

/// The sidecar file of a mesh: `<stem>.arsynth.toml` beside it.
pub(crate) fn sidecar_path(mesh: &Path) -> PathBuf {
    let stem = mesh.file_stem().and_then(|s| s.to_str()).unwrap_or("mesh");
    mesh.with_file_name(format!("{stem}.arsynth.toml"))
}

/// The mesh's sidecar settings, if it has a sidecar.
pub(crate) fn find_sidecar(mesh: &Path) -> Result<Option<MeshOverrides>> {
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
pub(crate) struct CanonicalFrame {
    pub up: Axis,
    pub front: Axis,
    pub scale: f64,
    /// Where each choice came from: "config", "sidecar", the source's convention, or
    /// "guess (…)" with the guess's reason.
    pub up_from: String,
    pub front_from: String,
    pub scale_from: String,
    /// Source-frame offset removed so the box centre sits on the origin (after rotation and scale).
    pub centre_offset: [f64; 3],
}

pub(super) fn canonicalize(raw: RawMesh, path: &Path, overrides: &MeshOverrides, sidecar: Option<&MeshOverrides>) -> Result<MeshAsset> {
    let settings = overrides.or(sidecar);
    let surface = Surface::of(&raw);
    let mut notes = Vec::new();
    let (up, up_from) = decide_up(&raw, &surface, path, overrides, &settings, &mut notes)?;
    let (front, front_from) = match settings.front {
        Some(a) => (a, origin(overrides.front.is_some()).to_string()),
        None => {
            let guess = front::guess_front(&surface, up);
            notes.extend(guess.warning);
            (guess.front, guess.reason)
        }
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
    warnings.extend(notes.into_iter().map(|n| format!("mesh {}: {n}", path.display())));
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
    let centre_of_mass = rot * surface.centre_of_mass * scale - centre;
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
        centre_of_mass,
        resting: Vec::new(),
        detail: Vec::new(),
        weight: 1.0,
        foot: settings.foot,
        mirrored: false,
    })
}

fn origin(from_config: bool) -> &'static str {
    if from_config {
        "config"
    } else {
        "sidecar"
    }
}

/// Up, and where it came from: the config or sidecar, else the source's own convention, else
/// the support guess. A setting that contradicts the source's convention is refused unless it
/// says `override_source = true`: a glTF or GSO file stored another way is rare, a typo is not.
fn decide_up(
    raw: &RawMesh,
    surface: &Surface,
    path: &Path,
    overrides: &MeshOverrides,
    settings: &MeshOverrides,
    notes: &mut Vec<String>,
) -> Result<(Axis, String)> {
    let source = source_up(raw, path);
    if let Some(up) = settings.up {
        let from_config = overrides.up.is_some();
        if let Some((convention, what)) = source.filter(|(c, _)| *c != up) {
            if settings.override_source != Some(true) {
                let place = if from_config {
                    format!("the config's [[meshes]] entry for {}", path.display())
                } else {
                    format!("sidecar {}", sidecar_path(path).display())
                };
                bail!(
                    "{place} sets up = \"{}\", but {} is a {what}, so up is {}; remove `up` there, or add `override_source = true` if this file really is stored with {} up",
                    up.name(),
                    path.display(),
                    convention.name(),
                    up.name()
                );
            }
        }
        return Ok((up, origin(from_config).to_string()));
    }
    if let Some((convention, what)) = source {
        if convention == Axis::PosZ && surface.lo.z.abs() > 0.01 * surface.extent().max_element() {
            notes.push(format!("a {what} whose lowest point is at z = {:.4}, not 0", surface.lo.z));
        }
        return Ok((convention, what.to_string()));
    }
    let guess = support::guess_up(surface).with_context(|| format!("mesh {}: finding which way is up", path.display()))?;
    notes.extend(guess.warning);
    Ok((guess.up, guess.reason))
}

/// What the file's format or layout says about up: glTF's specification, or the Google
/// Scanned Objects layout (`model.obj` beside `model.config` / `metadata.pbtxt`, or in a
/// `meshes/` folder below them), whose scans are z-up with the sole on z = 0.
fn source_up(raw: &RawMesh, path: &Path) -> Option<(Axis, &'static str)> {
    if let Some(up) = raw.up_known {
        return Some((up, "glTF file (+y up by its specification)"));
    }
    is_gso_model(path).then_some((Axis::PosZ, "Google Scanned Objects model (z-up, sole on z = 0)"))
}

/// Whether `path` is the mesh of a Google Scanned Objects model folder.
pub(crate) fn is_gso_model(path: &Path) -> bool {
    let Some(dir) = path.parent() else { return false };
    let marked = |d: &Path| d.join("model.config").is_file() || d.join("metadata.pbtxt").is_file();
    path.file_name().is_some_and(|n| n == "model.obj")
        && (marked(dir) || (dir.file_name().is_some_and(|n| n == "meshes") && dir.parent().is_some_and(marked)))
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
        // GSO folders all call their mesh model.obj (in `meshes/` as shipped): the model's
        // folder names it.
        let mut dir = path.parent();
        if dir.and_then(|d| d.file_name()).is_some_and(|n| n == "meshes") {
            dir = dir.and_then(Path::parent);
        }
        dir.and_then(|d| d.file_name()).and_then(|s| s.to_str()).unwrap_or("model").to_string()
    } else {
        id
    }
}

/// Plausible real lengths for a category (metres).
pub(crate) fn category_length_prior(category: &str) -> Option<(f64, f64)> {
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
            files: vec![],
        }
    }

    #[test]
    fn guesses_z_up_and_toe_front() {
        let raw = wedge();
        let surface = Surface::of(&raw);
        assert_eq!(support::guess_up(&surface).unwrap().up, Axis::PosZ);
        assert_eq!(front::guess_front(&surface, Axis::PosZ).front, Axis::PosY);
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

    fn raw_of(positions: &[DVec3], triangles: &[[u32; 3]]) -> RawMesh {
        let vertices =
            positions.iter().map(|p| Vertex { position: p.as_vec3().to_array(), normal: [0.0, 1.0, 0.0], uv: [0.0; 2] }).collect();
        RawMesh {
            primitives: vec![Primitive {
                vertices,
                indices: triangles.iter().flatten().copied().collect(),
                material: 0,
                variant_materials: vec![],
                double_sided: false,
            }],
            materials: vec![Material::plain("m", [1.0; 4], 0.5)],
            textures: vec![],
            variants: vec![],
            warnings: vec![],
            up_known: None,
            winding_from_geometry: true,
            files: vec![],
        }
    }

    /// The 24 rotations that map axes onto axes.
    fn axis_rotations() -> Vec<DMat3> {
        let mut out = Vec::new();
        for perm in [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]] {
            for signs in 0..8 {
                let col = |k: usize| {
                    let mut v = DVec3::ZERO;
                    v[perm[k]] = if signs & (1 << k) == 0 { 1.0 } else { -1.0 };
                    v
                };
                let m = DMat3::from_cols(col(0), col(1), col(2));
                if m.determinant() > 0.0 {
                    out.push(m);
                }
            }
        }
        out
    }

    #[test]
    fn every_shoe_kind_in_every_orientation_comes_back_to_one_canonical_mesh() {
        use crate::assets::shoe_kinds::{shape, ShoeKind};
        let rotations = axis_rotations();
        assert_eq!(rotations.len(), 24);
        for kind in ShoeKind::ALL {
            let (positions, triangles) = shape(kind);
            let mut reference: Option<Vec<Vec3>> = None;
            for r in &rotations {
                let turned: Vec<DVec3> = positions.iter().map(|p| *r * *p).collect();
                let asset = canonicalize(raw_of(&turned, &triangles), Path::new("kind.obj"), &MeshOverrides::default(), None)
                    .unwrap_or_else(|e| panic!("{kind:?} turned by {r:?}: {e:#}"));
                let (up, front) = (asset.frame.up.vector(), asset.frame.front.vector());
                assert_eq!((up, front), (*r * DVec3::Y, *r * DVec3::Z), "{kind:?} turned by {r:?}: {:?}", asset.frame);
                let canonical: Vec<Vec3> = asset.positions().collect();
                match &reference {
                    None => reference = Some(canonical),
                    Some(first) => {
                        let worst = first.iter().zip(&canonical).map(|(a, b)| (*a - *b).abs().max_element()).fold(0.0f32, f32::max);
                        assert!(worst < 1e-6, "{kind:?} turned by {r:?}: canonical mesh differs by {worst}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_tall_boot_defeats_a_flat_face_count_but_not_the_support() {
        use crate::assets::shoe_kinds::{shape, ShoeKind};
        let (positions, triangles) = shape(ShoeKind::TallBoot);
        let surface = Surface::of(&raw_of(&positions, &triangles));
        let flat_area = |d: DVec3| surface.triangles.iter().filter(|t| t.normal.dot(d) > 0.97).map(|t| t.area).sum::<f64>();
        assert!(flat_area(DVec3::X) > flat_area(DVec3::NEG_Y), "the shaft's flat side outweighs the sole");
        assert_eq!(support::guess_up(&surface).unwrap().up, Axis::PosY);
    }

    #[test]
    fn a_sphere_has_no_side_to_rest_on() {
        let (mut positions, mut triangles) = (Vec::new(), Vec::new());
        let (rings, segments) = (24u32, 48u32);
        for i in 0..=rings {
            let theta = std::f64::consts::PI * i as f64 / rings as f64;
            for j in 0..segments {
                let phi = std::f64::consts::TAU * j as f64 / segments as f64;
                positions.push(DVec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()) * 0.1);
            }
        }
        for i in 0..rings {
            for j in 0..segments {
                let (a, b) = (i * segments + j, i * segments + (j + 1) % segments);
                triangles.push([a, b, b + segments]);
                triangles.push([a, b + segments, a + segments]);
            }
        }
        let err = canonicalize(raw_of(&positions, &triangles), Path::new("ball.obj"), &MeshOverrides::default(), None).unwrap_err();
        let text = format!("{err:#}");
        assert!(text.contains("ball.obj") && text.contains("no side it can rest on") && text.contains("`up`"), "{text}");
    }

    #[test]
    fn a_setting_against_the_source_convention_is_refused_unless_it_says_so() {
        let mut raw = wedge();
        raw.up_known = Some(Axis::PosY);
        let o = MeshOverrides { up: Some(Axis::PosZ), ..Default::default() };
        let err = format!("{:#}", canonicalize(raw, Path::new("w.gltf"), &o, None).unwrap_err());
        assert!(err.contains("w.gltf") && err.contains("+y up by its specification") && err.contains("override_source"), "{err}");
        let mut raw = wedge();
        raw.up_known = Some(Axis::PosY);
        let o = MeshOverrides { up: Some(Axis::PosZ), override_source: Some(true), ..Default::default() };
        assert_eq!(canonicalize(raw, Path::new("w.gltf"), &o, None).unwrap().frame.up, Axis::PosZ);
    }
}
