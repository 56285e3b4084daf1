//! BOP export of a finished dataset, in the BOP-scenewise layout of the BOP toolkit's
//! `docs/bop_datasets_format.md`, under `bop/` (a BOP dataset root):
//!
//! - `camera.json`, `dataset_info.json` (objects, scenes, conventions), `models/obj_OOOOOO.ply`
//!   (each mesh in millimetres, z up, origin at its box centre, vertex normals and colours)
//!   and `models/models_info.json`;
//! - `train_pbr/SSSSSS/` per arsynth sequence, in manifest order: `scene_camera.json`,
//!   `scene_gt.json`, `scene_gt_info.json`, `scene_gt_coco.json`, `rgb/` (the frame's own
//!   file), `depth/` (16-bit, mm = value × `depth_scale`), `mask/` (each object drawn alone) and
//!   `mask_visib/` (its pixels in the frame's mask).
//!
//! Object ids are the manifest's mesh order plus one, stable for the dataset. Poses are
//! rigid in BOP, so instances must keep their mesh's size (`placement.size = "mesh"`).

mod models;
mod silhouettes;

use super::manifest::{BopSummary, Manifest, MeshInfo, SequenceInfo};
use super::{read_3d_manifest, read_labels, refuse_existing, staged_export, update_manifest};
use crate::conventions::{mat3_from_rows, mat4_from_rows, BOP_MODEL_FROM_CANONICAL, OPENCV_FROM_CAMERA};
use crate::formats::coco;
use crate::io::codec::{depth_from, encode_grey8, encode_mask, mask_from};
use crate::io::dataset_files::DatasetFiles;
use crate::io::fs::write_atomic;
use crate::io::layout::{bop_image, bop_mask, bop_model, bop_scene, sequence_path, FrameFiles, BOP_DIR, BOP_SPLIT};
use crate::products::labels::{FrameLabels, ObjectLabel};
use anyhow::{bail, Context, Result};
use glam::{DMat3, DVec3};
use models::ModelInfo;
use serde::Serialize;
use silhouettes::{Silhouette, Silhouettes};
use std::collections::BTreeMap;
use std::path::Path;

/// Depth PNG units: a value of 1 is 0.1 mm, so 16 bits reach 6.5535 m (what most BOP
/// datasets use); farther depth is written as 0, no measurement.
pub(crate) const DEPTH_SCALE: f64 = 0.1;

/// Exports a dataset folder written by `generate`; an earlier export there is replaced only
/// when `overwrite`.
pub(crate) fn export_dataset(dataset: &Path, overwrite: bool, progress: bool) -> Result<BopSummary> {
    let m: Manifest = read_3d_manifest(dataset, "export-bop")?;
    refuse_existing(dataset, BOP_DIR, "a BOP export", m.bop.is_some(), overwrite)?;
    let summary = export(dataset, &m, progress)?;
    update_manifest(dataset, |m| m.bop = Some(summary.clone()))?;
    Ok(summary)
}

/// Staged, then moved into place over any earlier export. Inputs are checked before any
/// frame is read: the meshes load as the dataset recorded them, every instance keeps its
/// mesh's size. `progress` shows a bar on stderr (where it is a terminal).
pub(crate) fn export(dataset: &Path, manifest: &Manifest, progress: bool) -> Result<BopSummary> {
    let meshes = models::load_meshes(&manifest.config, Path::new(&manifest.input_root), &manifest.meshes)?;
    for seq in &manifest.sequences {
        for o in &seq.objects {
            let mesh = mesh_index(&manifest.meshes, &o.mesh)?;
            let scale = o.scale[0] / manifest.meshes[mesh].box_size[0];
            if (scale - 1.0).abs() > 1e-9 {
                bail!(
                    "{}/{}: object {} is drawn at {scale:.4} times its mesh's size; BOP poses are rigid with one model per \
                     object id, so a BOP export needs placement.size = \"mesh\"",
                    seq.scene,
                    seq.sequence,
                    o.id
                );
            }
        }
    }
    let files = DatasetFiles::open(dataset)?;
    staged_export(dataset, BOP_DIR, |root| {
        let bop = root.join(BOP_DIR);
        let mut summary = write_models(&bop, &meshes)?;
        let mut silhouettes = Silhouettes::new(manifest.config.render.backend, manifest.config.render.lod_max_error_px, &meshes);
        let bar = crate::progress::bar(progress, manifest.sequences.iter().map(|s| s.frames).sum(), "BOP export", "frames");
        let mut camera: Option<Camera> = None;
        for (scene_id, seq) in manifest.sequences.iter().enumerate() {
            let first = write_scene(&files, &bop, scene_id, seq, &manifest.meshes, &mut silhouettes, &mut summary)?;
            bar.inc(seq.frames as u64);
            if let (Some(a), Some(b)) = (&camera, &first) {
                if (a.width, a.height) != (b.width, b.height) && summary.warnings.iter().all(|w| !w.contains("camera.json")) {
                    summary.warnings.push(format!(
                        "scenes differ in image size ({}×{} and {}×{}): camera.json holds the first frame's; each image's own size \
                         and cam_K are in its scene",
                        a.width, a.height, b.width, b.height
                    ));
                }
            }
            camera = camera.or(first);
        }
        bar.finish_and_clear();
        let camera = camera.context("the dataset has no frames to export")?;
        write_json(&bop.join("camera.json"), &camera)?;
        write_json(&bop.join("dataset_info.json"), &dataset_info(manifest))?;
        summary.scenes = manifest.sequences.len();
        summary.adapter = silhouettes.adapter.take();
        Ok(summary)
    })
}

fn mesh_index(meshes: &[MeshInfo], id: &str) -> Result<usize> {
    meshes.iter().position(|m| m.id == id).with_context(|| format!("mesh {id:?} is not in the manifest's meshes"))
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let json = serde_json::to_vec_pretty(value).with_context(|| format!("serializing {}", path.display()))?;
    write_atomic(path, &json)
}

fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
}

/// `models/`: one PLY per mesh and `models_info.json`.
fn write_models(bop: &Path, meshes: &[crate::assets::MeshAsset]) -> Result<BopSummary> {
    create_dir(&bop.join("models"))?;
    let mut infos: BTreeMap<u32, ModelInfo> = BTreeMap::new();
    let mut summary = BopSummary::default();
    for (i, mesh) in meshes.iter().enumerate() {
        let obj_id = i as u32 + 1;
        let model = models::model_of(mesh, &mut summary.warnings)?;
        infos.insert(obj_id, model.info()?);
        let name = bop_model(obj_id);
        write_atomic(&bop.join(&name), &model.ply(&format!("arsynth mesh {}", mesh.id)))?;
        summary.models.push(format!("{BOP_DIR}/{name}"));
    }
    write_json(&bop.join("models/models_info.json"), &infos)?;
    Ok(summary)
}

/// `camera.json`: the first frame's camera (per-image cameras are in `scene_camera.json`).
#[derive(Serialize)]
struct Camera {
    cx: f64,
    cy: f64,
    fx: f64,
    fy: f64,
    width: u32,
    height: u32,
    depth_scale: f64,
}

#[derive(Serialize)]
#[allow(non_snake_case)]
struct SceneCamera {
    cam_K: [f64; 9],
    depth_scale: f64,
    cam_R_w2c: [f64; 9],
    cam_t_w2c: [f64; 3],
}

#[derive(Serialize)]
#[allow(non_snake_case)]
struct Gt {
    cam_R_m2c: [f64; 9],
    cam_t_m2c: [f64; 3],
    obj_id: u32,
}

/// Boxes are [x, y, width, height] with width = x_max − x_min, as the BOP toolkit's
/// `calc_2d_bbox` gives them; [−1, −1, −1, −1] when nothing of the object is visible.
#[derive(Serialize)]
struct GtInfo {
    bbox_obj: [i64; 4],
    bbox_visib: [i64; 4],
    px_count_all: u64,
    px_count_valid: u64,
    px_count_visib: u64,
    visib_fract: f64,
}

/// What a scene's frames add to its four JSON files.
#[derive(Default)]
struct SceneFiles {
    camera: BTreeMap<usize, SceneCamera>,
    gt: BTreeMap<usize, Vec<Gt>>,
    info: BTreeMap<usize, Vec<GtInfo>>,
    coco_images: Vec<coco::Image>,
    coco_annotations: Vec<coco::Annotation>,
}

/// One arsynth sequence as BOP scene `scene_id`; the camera of its first frame.
fn write_scene(
    files: &DatasetFiles,
    bop: &Path,
    scene_id: usize,
    seq: &SequenceInfo,
    meshes: &[MeshInfo],
    silhouettes: &mut Silhouettes,
    summary: &mut BopSummary,
) -> Result<Option<Camera>> {
    let scene = bop.join(bop_scene(scene_id));
    for folder in ["rgb", "depth", "mask", "mask_visib"] {
        create_dir(&scene.join(folder))?;
    }
    let source = sequence_path(&seq.scene, &seq.sequence);
    let mut writer =
        SceneWriter { dataset: files, source: &source, scene: &scene, meshes, silhouettes, files: SceneFiles::default(), summary };
    let mut camera = None;
    for image_id in 0..seq.frames {
        let labels = writer.image(image_id)?;
        let k = labels.camera.intrinsics;
        camera.get_or_insert(Camera {
            fx: k[0][0],
            fy: k[1][1],
            cx: k[0][2],
            cy: k[1][2],
            width: labels.image.width,
            height: labels.image.height,
            depth_scale: DEPTH_SCALE,
        });
    }
    let files = writer.files;
    write_json(&scene.join("scene_camera.json"), &files.camera)?;
    write_json(&scene.join("scene_gt.json"), &files.gt)?;
    write_json(&scene.join("scene_gt_info.json"), &files.info)?;
    let coco = coco::Dataset {
        info: serde_json::json!({ "description": format!("arsynth {}/{} as BOP scene {scene_id:06}", seq.scene, seq.sequence) }),
        images: files.coco_images,
        annotations: files.coco_annotations,
        categories: meshes
            .iter()
            .enumerate()
            .map(|(i, m)| coco::Category { id: i as u32 + 1, name: m.id.clone(), supercategory: m.category.clone() })
            .collect(),
    };
    write_json(&scene.join("scene_gt_coco.json"), &coco)?;
    Ok(camera)
}

/// Row-major 3×3, flattened (BOP's `cam_K`, `cam_R_*`).
fn flat(m: &DMat3) -> [f64; 9] {
    m.transpose().to_cols_array()
}

/// Writes one BOP scene's images from one arsynth sequence's frames (`source`).
struct SceneWriter<'a> {
    /// The dataset's files, read checked against its records, and the sequence's folder there.
    dataset: &'a DatasetFiles,
    source: &'a str,
    scene: &'a Path,
    meshes: &'a [MeshInfo],
    silhouettes: &'a mut Silhouettes,
    files: SceneFiles,
    summary: &'a mut BopSummary,
}

/// What one frame's instances are read against: its labels, mask and depth (BOP's units).
struct FrameData<'a> {
    image_id: usize,
    labels: &'a FrameLabels,
    labels_path: &'a Path,
    ids: &'a [u16],
    depth: &'a [u16],
}

impl SceneWriter<'_> {
    /// Frame `image_id`: its RGB file copied, its depth converted, its camera; its labels.
    fn image(&mut self, image_id: usize) -> Result<FrameLabels> {
        let frame = FrameFiles::new(image_id);
        let labels_path = self.dataset.path(&format!("{}/{}", self.source, frame.labels));
        let labels = read_labels(self.dataset, self.source, &frame)?;
        let (w, h) = (labels.image.width, labels.image.height);
        let extension = Path::new(&labels.image.file).extension().and_then(|e| e.to_str()).unwrap_or("jpg").to_string();
        if extension != "jpg" && self.summary.warnings.iter().all(|w| !w.contains("rgb_ext")) {
            self.summary
                .warnings
                .push(format!("the frames are {extension}: the BOP toolkit's dataset_params expects .jpg in {BOP_SPLIT} (set rgb_ext)"));
        }
        let read = |name: &str| self.dataset.read(&format!("{}/{name}", self.source));
        let bytes = read(&labels.image.file)?;
        write_atomic(&self.scene.join("rgb").join(bop_image(image_id, &extension)), &bytes)?;
        let (mw, mh, ids) = mask_from(&read(&frame.mask)?).with_context(|| format!("reading the mask of {}", labels_path.display()))?;
        let (dw, dh, depth_m) =
            depth_from(&read(&frame.depth)?).with_context(|| format!("reading the depth of {}", labels_path.display()))?;
        if (mw, mh) != (w, h) || (dw as u32, dh as u32) != (w, h) {
            bail!("{}: its mask or depth is not {w}×{h} as its labels say", labels_path.display());
        }
        let depth = depth_png_values(&depth_m, &mut self.summary.depth_beyond_range);
        write_atomic(&self.scene.join("depth").join(bop_image(image_id, "png")), &encode_mask(&depth, w, h)?)?;

        let camera_from_world = mat4_from_rows(&labels.camera.world_from_camera).inverse();
        let camera = SceneCamera {
            cam_K: flat(&mat3_from_rows(&labels.camera.intrinsics)),
            depth_scale: DEPTH_SCALE,
            cam_R_w2c: flat(&(OPENCV_FROM_CAMERA * DMat3::from_mat4(camera_from_world))),
            cam_t_w2c: (OPENCV_FROM_CAMERA * camera_from_world.w_axis.truncate() * 1000.0).to_array(),
        };
        self.files.camera.insert(image_id, camera);
        let file_name = format!("rgb/{}", bop_image(image_id, &extension));
        self.files.coco_images.push(coco::Image { id: image_id as u64, file_name, width: w, height: h });
        let frame = FrameData { image_id, labels: &labels, labels_path: &labels_path, ids: &ids, depth: &depth };
        let (mut gts, mut infos) = (Vec::new(), Vec::new());
        for (gt_id, object) in labels.objects.iter().enumerate() {
            let (gt, info) = self.instance(&frame, gt_id, object)?;
            gts.push(gt);
            infos.push(info);
        }
        self.files.gt.insert(image_id, gts);
        self.files.info.insert(image_id, infos);
        self.summary.images += 1;
        Ok(labels)
    }

    /// Ground-truth instance `gt_id` of a frame: its masks, COCO annotation, pose and info.
    fn instance(&mut self, frame: &FrameData, gt_id: usize, object: &ObjectLabel) -> Result<(Gt, GtInfo)> {
        let (w, h) = (frame.labels.image.width, frame.labels.image.height);
        let mesh = mesh_index(self.meshes, &object.mesh)?;
        let obj_id = mesh as u32 + 1;
        let mut solo = self.silhouettes.of(frame.labels, object, mesh)?;
        let visible: Vec<bool> = frame.ids.iter().map(|&i| i == object.id).collect();
        match solo.include(&visible, w) {
            Ok(added) => self.summary.silhouette_pixels_added += added,
            Err(missing) => bail!(
                "{}: object {} has {missing} pixels in the frame's mask outside its silhouette drawn alone; the mesh is not \
                 the one the frame drew",
                frame.labels_path.display(),
                object.id
            ),
        }
        let to_png = |m: &[bool]| encode_grey8(&m.iter().map(|&v| if v { 255 } else { 0 }).collect::<Vec<u8>>(), w, h);
        write_atomic(&self.scene.join("mask").join(bop_mask(frame.image_id, gt_id)), &to_png(&solo.inside)?)?;
        write_atomic(&self.scene.join("mask_visib").join(bop_mask(frame.image_id, gt_id)), &to_png(&visible)?)?;
        let whole = [0.0, 0.0, w as f64, h as f64];
        if let Some((segmentation, area, bbox)) = coco::annotation(frame.ids, w as usize, h as usize, object.id, whole) {
            let id = self.files.coco_annotations.len() as u64;
            let image_id = frame.image_id as u64;
            self.files.coco_annotations.push(coco::Annotation { id, image_id, category_id: obj_id, segmentation, area, bbox, iscrowd: 0 });
        }
        self.summary.instances += 1;
        Ok((pose(object, obj_id), gt_info(&solo, &visible, frame.depth, w)))
    }
}

/// Depth in BOP's units (`DEPTH_SCALE` mm), rounded; 0 where nothing was drawn and where the
/// depth is beyond 16 bits (counted in `beyond`).
fn depth_png_values(depth_m: &[f32], beyond: &mut u64) -> Vec<u16> {
    depth_m
        .iter()
        .map(|&z| {
            let v = (z as f64 * 1000.0 / DEPTH_SCALE).round();
            if v > u16::MAX as f64 {
                *beyond += 1;
                0
            } else {
                v.max(0.0) as u16
            }
        })
        .collect()
}

/// `object`'s pose as BOP stores it: model (BOP's frame) to OpenCV camera, millimetres.
fn pose(object: &ObjectLabel, obj_id: u32) -> Gt {
    let camera_from_canonical = mat3_from_rows(&object.rotation);
    let r = OPENCV_FROM_CAMERA * camera_from_canonical * BOP_MODEL_FROM_CANONICAL.transpose();
    let t = OPENCV_FROM_CAMERA * DVec3::from_array(object.translation) * 1000.0;
    Gt { cam_R_m2c: flat(&r), cam_t_m2c: t.to_array(), obj_id }
}

/// `scene_gt_info.json`'s entry of one instance.
fn gt_info(solo: &Silhouette, visible: &[bool], depth: &[u16], width: u32) -> GtInfo {
    let mut visib_bounds: Option<[i64; 4]> = None;
    let mut px_count_visib = 0;
    for (i, _) in visible.iter().enumerate().filter(|(_, &v)| v) {
        px_count_visib += 1;
        silhouettes::grow(&mut visib_bounds, (i % width as usize) as i64, (i / width as usize) as i64);
    }
    let px_count_valid = solo.inside.iter().zip(depth).filter(|(&s, &d)| s && d > 0).count() as u64;
    let bbox = |b: Option<[i64; 4]>| match b {
        Some([x0, y0, x1, y1]) if px_count_visib > 0 => [x0, y0, x1 - x0, y1 - y0],
        _ => [-1; 4],
    };
    GtInfo {
        bbox_obj: bbox(solo.bounds),
        bbox_visib: bbox(visib_bounds),
        px_count_all: solo.all_pixels,
        px_count_valid,
        px_count_visib,
        visib_fract: if solo.all_pixels > 0 { px_count_visib as f64 / solo.all_pixels as f64 } else { 0.0 },
    }
}

/// `dataset_info.json`: what each object id and scene id stands for, and the conventions.
fn dataset_info(m: &Manifest) -> serde_json::Value {
    serde_json::json!({
        "tool": m.tool,
        "version": m.version,
        "split": BOP_SPLIT,
        "units": "millimetres (models, translations); depth in mm = depth image value × depth_scale",
        "camera_frame": "OpenCV: x right, y down, z forward",
        "model_frame": "z up (the canonical frame's y), y back (its -z: the toe points to -y), origin at the box centre",
        "depth_scale": DEPTH_SCALE,
        "objects": m.meshes.iter().enumerate().map(|(i, mesh)| serde_json::json!({
            "obj_id": i + 1,
            "mesh": mesh.id,
            "category": mesh.category,
            "model": bop_model(i as u32 + 1),
            "source": mesh.path,
        })).collect::<Vec<_>>(),
        "scenes": m.sequences.iter().enumerate().map(|(i, s)| serde_json::json!({
            "scene_id": i,
            "folder": bop_scene(i),
            "scene": s.scene,
            "sequence": s.sequence,
            "images": s.frames,
        })).collect::<Vec<_>>(),
    })
}
