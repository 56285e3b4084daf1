//! Each labelled object drawn alone, for BOP's `mask/` (the full silhouette in the image) and
//! `px_count_all` / `bbox_obj` (the silhouette with its part beyond the image edge, as the BOP
//! toolkit counts it on a canvas three times the image's size: here the eight image-sized tiles
//! around the image, those the object's projected box reaches). The object is drawn by the
//! renderer `generate` used, with the same pose, intrinsics and image size, so the silhouette
//! holds every pixel the frame's mask gives the object: the frame's main pass drew the same
//! triangles with others in front.

use crate::assets::{Material, MeshAsset};
use crate::config::BackendChoice;
use crate::conventions::{mat3_from_rows, mat4_from_rows, Intrinsics};
use crate::lighting::Lighting;
use crate::products::labels::{FrameLabels, ObjectLabel};
use crate::render::{AdapterReport, DrawInstance, FrameRequest, GpuContext, MeshHandle, Renderer};
use anyhow::Result;
use glam::{DMat4, DVec3, Vec3};
use std::collections::HashMap;

/// The tiles around the image, in image widths and heights: with the image, the BOP toolkit's
/// canvas of three times its size.
const TILES: [(i64, i64); 8] = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)];

/// An object's silhouette, drawn alone.
pub(super) struct Silhouette {
    /// Per image pixel, row-major.
    pub inside: Vec<bool>,
    /// Its pixels in the image.
    pub inside_pixels: u64,
    /// Its pixels in the image and beyond it (within a canvas of 3× the image's size).
    pub all_pixels: u64,
    /// [x_min, y_min, x_max, y_max] of every pixel of it, image coordinates (may lie outside).
    pub bounds: Option<[i64; 4]>,
}

impl Silhouette {
    /// Adds the pixels of `visible` (the frame's mask of the object) that it lacks, and says how
    /// many: none when drawn by the adapter that drew the frame, a few along the edge from
    /// another (rasterizers differ in sub-pixel precision). More than a few, or than 1 % of the
    /// visible pixels, means the mesh or its pose is not what the frame drew: `Err` with the count.
    pub(super) fn include(&mut self, visible: &[bool], width: u32) -> Result<u64, u64> {
        let missing: Vec<usize> = visible.iter().zip(&self.inside).enumerate().filter(|(_, (&v, &s))| v && !s).map(|(i, _)| i).collect();
        let shown = visible.iter().filter(|&&v| v).count() as f64;
        if missing.len() as f64 > 2.0 + 0.01 * shown {
            return Err(missing.len() as u64);
        }
        for &i in &missing {
            self.inside[i] = true;
            grow(&mut self.bounds, (i % width as usize) as i64, (i / width as usize) as i64);
        }
        self.inside_pixels += missing.len() as u64;
        self.all_pixels += missing.len() as u64;
        Ok(missing.len() as u64)
    }
}

/// One renderer per image size (and one per canvas size, made when an object is cut by the
/// image edge), each with the meshes uploaded as drawn.
pub(super) struct Silhouettes {
    backend: BackendChoice,
    lod_max_error_px: f32,
    /// The meshes with one plain material: a silhouette needs only their triangles.
    plain: Vec<MeshAsset>,
    renderers: HashMap<(u32, u32), (Renderer, HashMap<usize, MeshHandle>)>,
    /// The adapter the first renderer got (for the manifest).
    pub adapter: Option<AdapterReport>,
}

impl Silhouettes {
    /// `lod_max_error_px`: the dataset's `render.lod_max_error_px`, so each object is drawn at
    /// the level of detail its frame drew it at.
    pub(super) fn new(backend: BackendChoice, lod_max_error_px: f32, meshes: &[MeshAsset]) -> Silhouettes {
        let plain = meshes.iter().map(geometry_only).collect();
        Silhouettes { backend, lod_max_error_px, plain, renderers: HashMap::new(), adapter: None }
    }

    /// `object` of `frame` (drawn from mesh `mesh`) alone.
    pub(super) fn of(&mut self, frame: &FrameLabels, object: &ObjectLabel, mesh: usize) -> Result<Silhouette> {
        let (w, h) = (frame.image.width, frame.image.height);
        let k = Intrinsics::from_matrix(&frame.camera.intrinsics);
        let world_from_camera = mat4_from_rows(&frame.camera.world_from_camera);
        // As the plan poses it: the canonical frame at the box centre (a scale of one; the
        // export refuses others).
        let world_from_object =
            DMat4::from_translation(DVec3::from_array(object.world_translation)) * DMat4::from_mat3(mat3_from_rows(&object.world_rotation));
        let ids = self.draw((w, h), k, world_from_camera, world_from_object, mesh)?;
        let mut s = Silhouette { inside: ids.iter().map(|&i| i != 0).collect(), inside_pixels: 0, all_pixels: 0, bounds: None };
        for (i, _) in s.inside.iter().enumerate().filter(|(_, &on)| on) {
            s.inside_pixels += 1;
            grow(&mut s.bounds, (i % w as usize) as i64, (i / w as usize) as i64);
        }
        s.all_pixels = s.inside_pixels;
        if object.truncated {
            for (tx, ty) in tiles_reached(object, w, h) {
                // The tile's pixel (x, y) is the image's (x + tx·w, y + ty·h).
                let (dx, dy) = (tx * w as i64, ty * h as i64);
                let tile = Intrinsics { cx: k.cx - dx as f64, cy: k.cy - dy as f64, ..k };
                let ids = self.draw((w, h), tile, world_from_camera, world_from_object, mesh)?;
                for (i, _) in ids.iter().enumerate().filter(|(_, &id)| id != 0) {
                    s.all_pixels += 1;
                    grow(&mut s.bounds, (i % w as usize) as i64 + dx, (i / w as usize) as i64 + dy);
                }
            }
        }
        Ok(s)
    }

    /// The id image of mesh `mesh` drawn alone at `size`.
    fn draw(
        &mut self,
        size: (u32, u32),
        k: Intrinsics,
        world_from_camera: DMat4,
        world_from_object: DMat4,
        mesh: usize,
    ) -> Result<Vec<u16>> {
        if !self.renderers.contains_key(&size) {
            let ctx = GpuContext::new(self.backend)?;
            self.adapter.get_or_insert_with(|| ctx.adapter.clone());
            self.renderers.insert(size, (Renderer::new(ctx, size.0, size.1, 1, 64, false)?, HashMap::new()));
        }
        let (renderer, handles) = self.renderers.get_mut(&size).expect("made above");
        let plain = &self.plain[mesh];
        let handle = *handles.entry(mesh).or_insert_with(|| renderer.add_mesh(plain, &[0]).handle);
        let out = renderer.render(&FrameRequest {
            intrinsics: k,
            world_from_camera,
            lighting: unlit(),
            instances: &[DrawInstance { mesh: handle, variant: None, world_from_object, id: 1, material: Default::default() }],
            environment: None,
            shadow_catcher: None,
            lod_max_error_px: self.lod_max_error_px,
            holdouts: &[],
            composite: None,
        })?;
        Ok(out.ids)
    }
}

/// The tiles around a `w × h` image that `object`'s silhouette may reach: those its projected
/// box overlaps, or all eight when part of the box is behind the camera (its projection then
/// bounds nothing).
fn tiles_reached(object: &ObjectLabel, w: u32, h: u32) -> Vec<(i64, i64)> {
    if object.keypoints_3d.iter().any(|p| p[2] >= 0.0) {
        return TILES.to_vec();
    }
    let [u0, v0, u1, v1] = object.bbox_projected;
    let overlaps = |lo: f64, hi: f64, t: i64, size: u32| hi >= (t * size as i64) as f64 && lo < ((t + 1) * size as i64) as f64;
    TILES.iter().copied().filter(|&(tx, ty)| overlaps(u0, u1, tx, w) && overlaps(v0, v1, ty, h)).collect()
}

/// `bounds` ([x_min, y_min, x_max, y_max]) grown to hold pixel (x, y).
pub(super) fn grow(bounds: &mut Option<[i64; 4]>, x: i64, y: i64) {
    let b = bounds.get_or_insert([x, y, x, y]);
    *b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
}

/// `mesh`'s triangles (and which need both faces drawn) with one plain material and no
/// textures: nothing to decode, the same pixels covered.
fn geometry_only(mesh: &MeshAsset) -> MeshAsset {
    let mut plain = MeshAsset {
        materials: vec![Material::plain("silhouette", [1.0; 4], 1.0)],
        textures: Vec::new(),
        variants: Vec::new(),
        resting: Vec::new(),
        ..mesh.clone()
    };
    for p in &mut plain.primitives {
        p.material = 0;
        p.variant_materials.clear();
    }
    plain
}

fn unlit() -> Lighting {
    Lighting {
        direction: Vec3::NEG_Y,
        directional: Vec3::ZERO,
        irradiance_sh: [Vec3::ZERO; 9],
        environment_scale: 0.0,
        shadows: false,
        shadow_strength: 0.0,
        shadow_softness: 0.0,
        environment_rotation: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn silhouette(inside: &[bool]) -> Silhouette {
        let n = inside.iter().filter(|&&v| v).count() as u64;
        Silhouette { inside: inside.to_vec(), inside_pixels: n, all_pixels: n + 5, bounds: Some([1, 0, 2, 0]) }
    }

    #[test]
    fn an_edge_pixel_another_rasterizer_missed_is_added_and_counted() {
        // 4×1: the silhouette covers x = 1, 2; the frame's mask also x = 3.
        let mut s = silhouette(&[false, true, true, false]);
        assert_eq!(s.include(&[false, true, true, true], 4), Ok(1));
        assert_eq!(s.inside, [false, true, true, true]);
        assert_eq!((s.inside_pixels, s.all_pixels, s.bounds), (3, 8, Some([1, 0, 3, 0])));
        assert_eq!(s.include(&[false, true, false, false], 4), Ok(0), "a visible part inside it adds nothing");
    }

    fn object(bbox_projected: [f64; 4], z: f64) -> ObjectLabel {
        serde_json::from_value(serde_json::json!({
            "id": 1, "category": "shoe", "mesh": "shoe", "variant": null,
            "rotation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "translation": [0.0, 0.0, -1.0], "scale": [0.1, 0.1, 0.3],
            "world_rotation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "world_translation": [0.0, 0.0, 0.0],
            "keypoints_3d": [[0.0, 0.0, -1.0], [0.0, 0.0, z]], "keypoints_2d": [], "keypoints_normalized": [],
            "bbox_mask": [0.0, 0.0, 1.0, 1.0], "bbox_projected": bbox_projected, "pixels": 1, "visibility": 1.0, "truncated": true
        }))
        .unwrap()
    }

    #[test]
    fn only_the_tiles_the_projected_box_reaches_are_drawn() {
        // 100×100: a box reaching 20 px left of the image and 20 px below it.
        let mut reached = tiles_reached(&object([-20.0, 10.0, 50.0, 120.0], -1.5), 100, 100);
        reached.sort();
        assert_eq!(reached, [(-1, 0), (-1, 1), (0, 1)]);
        assert!(tiles_reached(&object([10.0, 10.0, 50.0, 50.0], -1.5), 100, 100).is_empty(), "inside the image: no tile");
        assert_eq!(tiles_reached(&object([10.0, 10.0, 50.0, 50.0], 0.2), 100, 100).len(), 8, "behind the camera: every tile");
    }

    #[test]
    fn a_mask_far_from_the_silhouette_is_refused() {
        let mut s = silhouette(&(0..20).map(|i| i < 10).collect::<Vec<_>>());
        let elsewhere: Vec<bool> = (0..20).map(|i| i >= 10).collect();
        assert_eq!(s.include(&elsewhere, 20), Err(10));
    }
}
