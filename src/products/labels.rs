//! Per-frame labels (the `labels.json` contract of DESIGN.md), computed from the placed
//! boxes, the camera and the rendered id mask.

use super::context::FrameContext;
use crate::assets::catalog::MeshSummary;
use crate::conventions::{mat3_to_rows, mat4_to_rows, normalized_point, Intrinsics};
use crate::plan::placement::PlacedObject;
use crate::plan::FrameSpec;
use crate::render::{RenderOutput, RenderedObject};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FrameLabels {
    pub image: ImageInfo,
    pub frame: FrameInfo,
    pub camera: CameraInfo,
    pub plane: Option<PlaneInfo>,
    pub objects: Vec<ObjectLabel>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ImageInfo {
    pub width: u32,
    pub height: u32,
    pub file: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FrameInfo {
    pub scene: String,
    pub sequence: String,
    pub index: usize,
    /// Index of the frame in the source scene.
    pub scene_frame: usize,
    pub timestamp: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CameraInfo {
    pub intrinsics: [[f64; 3]; 3],
    pub world_from_camera: [[f64; 4]; 4],
    /// `portrait` or `landscape`, where the scene's capture records it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<String>,
}

/// The supporting plane in the camera frame, as Objectron stores it.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PlaneInfo {
    pub id: String,
    pub center: [f64; 3],
    pub normal: [f64; 3],
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ObjectLabel {
    pub id: u16,
    pub category: String,
    pub mesh: String,
    pub variant: Option<String>,
    /// Camera frame.
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
    pub scale: [f64; 3],
    pub world_rotation: [[f64; 3]; 3],
    pub world_translation: [f64; 3],
    pub keypoints_3d: Vec<[f64; 3]>,
    pub keypoints_2d: Vec<[f64; 2]>,
    pub keypoints_normalized: Vec<[f64; 3]>,
    /// [u0, v0, u1, v1] in pixel edges: the mask covers pixels u0 ≤ u < u1, v0 ≤ v < v1.
    pub bbox_mask: [f64; 4],
    /// Bounds of the 8 projected box vertices (not clipped to the image).
    pub bbox_projected: [f64; 4],
    /// Visible mask pixels.
    pub pixels: u32,
    /// Visible pixels / pixels the object covers in the image when drawn alone.
    pub visibility: f64,
    /// Part of the object lies outside the image (or behind the camera).
    pub truncated: bool,
    /// It lies on a resting pose (on a side, upside down, leaning), so its box's bottom face
    /// is not on the plane. Written only when true.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub resting: bool,
    /// Which foot the shoe is for, where its mesh's sidecar or the config says (a mirror image
    /// is the other foot). Written only when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub foot: Option<crate::config::Foot>,
    /// Its mesh is the mirror image of the scan it names (`placement.pairs`). Written only when true.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
    /// The id of the other shoe of its pair. Written only for a pair's shoes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pair: Option<u16>,
}

impl ObjectLabel {
    /// From the camera to its box centre, metres.
    pub fn camera_distance(&self) -> f64 {
        glam::DVec3::from_array(self.translation).length()
    }

    /// Width and height of its mask's bounding box, pixels.
    pub fn mask_box_size(&self) -> (f64, f64) {
        let [x0, y0, x1, y1] = self.bbox_mask;
        ((x1 - x0).max(0.0), (y1 - y0).max(0.0))
    }

    /// Its mask's bounding box as a share of its `image`.
    pub fn mask_box_share(&self, image: &ImageInfo) -> f64 {
        let (w, h) = self.mask_box_size();
        w * h / (f64::from(image.width) * f64::from(image.height)).max(1.0)
    }
}

/// Per-id mask statistics: pixel count and pixel bounds.
#[derive(Clone, Copy, Debug)]
struct MaskStats {
    pixels: u32,
    min: [u32; 2],
    max: [u32; 2],
}

fn mask_stats(ids: &[u16], width: u32, max_id: usize) -> Vec<Option<MaskStats>> {
    let mut stats: Vec<Option<MaskStats>> = vec![None; max_id + 1];
    for (row, line) in ids.chunks_exact(width as usize).enumerate() {
        for (col, &id) in line.iter().enumerate() {
            if id == 0 || id as usize > max_id {
                continue;
            }
            let (x, y) = (col as u32, row as u32);
            let s = stats[id as usize].get_or_insert(MaskStats { pixels: 0, min: [x, y], max: [x, y] });
            s.pixels += 1;
            s.min = [s.min[0].min(x), s.min[1].min(y)];
            s.max = [s.max[0].max(x), s.max[1].max(y)];
        }
    }
    stats
}

/// The frame's labels from what was rendered (`render`) for its spec, naming `image_file`.
pub(crate) fn frame_labels(ctx: &FrameContext, spec: &FrameSpec, render: &RenderOutput, image_file: String) -> FrameLabels {
    let scene = ctx.scene;
    let k: Intrinsics = spec.intrinsics;
    let camera_from_world = spec.world_from_camera.inverse();
    let placed = &ctx.sequence.objects;
    let max_id = placed.iter().map(|o| o.id as usize).max().unwrap_or(0);
    let stats = mask_stats(&render.ids, render.width, max_id);
    let objects = placed
        .iter()
        .filter_map(|obj| {
            let rendered = render.objects.iter().find(|r| r.id == obj.id)?;
            object_label(obj, rendered, &ctx.meshes[obj.mesh], &stats, &camera_from_world, &k, (render.width, render.height))
        })
        .collect();
    let plane = placed.first().map(|o| {
        let p = &scene.planes[o.plane];
        let rot = DMat3::from_mat4(camera_from_world);
        PlaneInfo {
            id: p.id.clone(),
            center: camera_from_world.transform_point3(p.world_point(o.plane_xz)).to_array(),
            normal: (rot * p.normal()).to_array(),
        }
    });
    FrameLabels {
        image: ImageInfo { width: render.width, height: render.height, file: image_file },
        frame: FrameInfo {
            scene: scene.name.clone(),
            sequence: ctx.sequence.name.clone(),
            index: spec.frame.index,
            scene_frame: spec.frame.scene_frame,
            timestamp: scene.frames[spec.frame.scene_frame].timestamp,
        },
        camera: CameraInfo {
            intrinsics: k.to_matrix(),
            world_from_camera: mat4_to_rows(&spec.world_from_camera),
            orientation: scene.orientation.map(|o| o.name().to_string()),
        },
        plane,
        objects,
    }
}

/// One object's label; `None` when it is entirely out of view.
fn object_label(
    obj: &PlacedObject,
    rendered: &RenderedObject,
    mesh: &MeshSummary,
    stats: &[Option<MaskStats>],
    camera_from_world: &glam::DMat4,
    k: &Intrinsics,
    (width, height): (u32, u32),
) -> Option<ObjectLabel> {
    let s = stats.get(obj.id as usize).copied().flatten();
    let pixels = s.map(|s| s.pixels).unwrap_or(0);
    let solo = rendered.solo_pixels.unwrap_or(pixels);
    if solo == 0 {
        return None;
    }
    let cam_box = obj.world_box.transformed(camera_from_world);
    let kp3: Vec<DVec3> = cam_box.keypoints().to_vec();
    // Every vertex projected, whatever the sign of Z; one behind the camera makes the
    // object truncated.
    let kp2: Vec<[f64; 2]> = kp3.iter().map(|p| k.project_any(*p).to_array()).collect();
    let behind = kp3.iter().any(|p| p.z >= 0.0);
    let (mut u0, mut v0, mut u1, mut v1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in &kp2[1..] {
        u0 = u0.min(p[0]);
        v0 = v0.min(p[1]);
        u1 = u1.max(p[0]);
        v1 = v1.max(p[1]);
    }
    let bbox_mask = s.map(|s| [s.min[0] as f64, s.min[1] as f64, s.max[0] as f64 + 1.0, s.max[1] as f64 + 1.0]).unwrap_or([0.0; 4]);
    let outside = |[a, b, c, d]: [f64; 4]| a < 0.0 || b < 0.0 || c > width as f64 || d > height as f64;
    Some(ObjectLabel {
        id: obj.id,
        category: mesh.category.clone(),
        mesh: mesh.id.clone(),
        variant: obj.variant.map(|v| mesh.variants[v].clone()),
        rotation: mat3_to_rows(&cam_box.rotation),
        translation: cam_box.translation.to_array(),
        scale: cam_box.scale.to_array(),
        world_rotation: mat3_to_rows(&obj.world_box.rotation),
        world_translation: obj.world_box.translation.to_array(),
        keypoints_normalized: kp3
            .iter()
            .zip(&kp2)
            .map(|(p, uv)| normalized_point(glam::DVec2::from_array(*uv), -p.z, width, height))
            .collect(),
        keypoints_3d: kp3.iter().map(|p| p.to_array()).collect(),
        keypoints_2d: kp2,
        bbox_mask,
        bbox_projected: [u0, v0, u1, v1],
        pixels,
        visibility: (pixels as f64 / solo as f64).min(1.0),
        truncated: behind || rendered.mesh_bounds.is_none_or(outside),
        resting: obj.lying != crate::plan::placement::Lying::Upright,
        foot: mesh.foot,
        mirrored: mesh.mirrored,
        pair: obj.pair,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mask_stats_bounds() {
        let ids = [0, 1, 1, 0, 0, 2, 0, 1, 0];
        let s = mask_stats(&ids, 3, 2);
        let one = s[1].unwrap();
        assert_eq!(one.pixels, 3);
        assert_eq!((one.min, one.max), ([1, 0], [2, 2]));
        assert_eq!(s[2].unwrap().pixels, 1);
        assert!(s[0].is_none());
    }
}
