//! Objectron export of a finished dataset: per sequence an annotation `Sequence`
//! (`objectron/annotations/<scene>/<sequence>.pbdata`) and, over all frames, sharded
//! TFRecord files of `tf.train.Example` with Objectron's feature names
//! (`objectron/tfrecords/records-SSSSS-of-NNNNN.tfrecord`) and, as an option, one
//! `tf.train.SequenceExample` per sequence (`objectron/sequences/…`). Everything is read back
//! from the dataset's own files, so the export holds exactly what the labels and images hold.

use super::manifest::{ObjectronSummary, SequenceInfo};
use super::{read_3d_manifest, read_labels, refuse_existing, staged_export, update_manifest};
use crate::config::ObjectronExportConfig;
use crate::conventions::{mat4_from_rows, mat4_to_rows, Intrinsics, AR_PROJECTION_FAR, AR_PROJECTION_NEAR, BOX_VERTEX_SIGNS};
use crate::formats::objectron::{
    AnnotatedKeyPoint, ArCamera, FrameAnnotation, KeyPoint, NormalizedPoint2D, Object, ObjectAnnotation, ObjectMethod, ObjectType, Point3D,
    Sequence, TrackingState,
};
use crate::formats::tf_example::{Example, Feature, SequenceExample};
use crate::formats::tfrecord::TfRecordWriter;
use crate::io::dataset_files::DatasetFiles;
use crate::io::fs::write_atomic;
use crate::io::layout::{
    objectron_annotation, objectron_records, objectron_records_dir, objectron_sequence_records, sequence_path, FrameFiles, OBJECTRON_DIR,
};
use crate::products::labels::FrameLabels;
use anyhow::{bail, Context, Result};
use prost::Message;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The parts of `manifest.json` the export needs.
#[derive(Deserialize)]
struct ManifestView {
    sequences: Vec<SequenceInfo>,
    meshes: Vec<MeshCategory>,
    objectron: Option<ObjectronSummary>,
}

#[derive(Deserialize)]
struct MeshCategory {
    id: String,
    category: String,
}

/// Exports a dataset folder written by `generate` (its manifest says what it holds). An
/// earlier export there is replaced only when `overwrite`.
pub(crate) fn export_dataset(
    dataset: &Path,
    settings: &ObjectronExportConfig,
    overwrite: bool,
    progress: bool,
) -> Result<ObjectronSummary> {
    let m: ManifestView = read_3d_manifest(dataset, "export-objectron")?;
    refuse_existing(dataset, OBJECTRON_DIR, "an Objectron export", m.objectron.is_some(), overwrite)?;
    let categories = m.meshes.into_iter().map(|c| (c.id, c.category)).collect();
    let summary = export(dataset, &m.sequences, &categories, settings, progress)?;
    update_manifest(dataset, |m| m.objectron = Some(summary.clone()))?;
    Ok(summary)
}

/// `categories`: mesh id → category. Staged, then moved into place over any earlier export.
pub(crate) fn export(
    dataset: &Path,
    sequences: &[SequenceInfo],
    categories: &BTreeMap<String, String>,
    settings: &ObjectronExportConfig,
    progress: bool,
) -> Result<ObjectronSummary> {
    if settings.shard_frames == 0 {
        bail!("frames per TFRecord shard must be at least 1");
    }
    let bar = crate::progress::bar(progress, sequences.iter().map(|s| s.frames).sum(), "Objectron export", "frames");
    let files = DatasetFiles::open(dataset)?;
    let summary = staged_export(dataset, OBJECTRON_DIR, |root| write_export(&files, root, sequences, categories, settings, &bar));
    bar.finish_and_clear();
    summary
}

/// Shards of whole sequences: a new one starts when the next sequence would take the current
/// one past `shard_frames` (a longer sequence has a shard of its own). Per sequence, its shard.
fn sequence_shards(sequences: &[SequenceInfo], shard_frames: usize) -> (Vec<usize>, usize) {
    let (mut shard, mut frames) = (0, 0);
    let mut of = Vec::with_capacity(sequences.len());
    for s in sequences {
        if frames > 0 && frames + s.frames > shard_frames {
            (shard, frames) = (shard + 1, 0);
        }
        frames += s.frames;
        of.push(shard);
    }
    (of, shard + 1)
}

/// The export, named as in the dataset, below `root`.
fn write_export(
    files: &DatasetFiles,
    root: &Path,
    sequences: &[SequenceInfo],
    categories: &BTreeMap<String, String>,
    settings: &ObjectronExportConfig,
    bar: &indicatif::ProgressBar,
) -> Result<ObjectronSummary> {
    let shard_frames = settings.shard_frames;
    let total: usize = sequences.iter().map(|s| s.frames).sum();
    let shards = total.div_ceil(shard_frames).max(1);
    let (sequence_shard, sequence_shard_count) = sequence_shards(sequences, shard_frames);
    let records_dir = root.join(objectron_records_dir());
    std::fs::create_dir_all(&records_dir).with_context(|| format!("creating {}", records_dir.display()))?;
    let mut summary = ObjectronSummary { sequences: sequences.len(), frames: 0, ..Default::default() };
    let mut writer: Option<TfRecordWriter> = None;
    let mut sequence_writer: Option<(usize, TfRecordWriter)> = None;
    for (seq, &seq_shard) in sequences.iter().zip(&sequence_shard) {
        let dir = sequence_path(&seq.scene, &seq.sequence);
        let mut annotation = Sequence { objects: sequence_objects(seq, categories)?, frame_annotations: Vec::new() };
        let mut frames = Vec::new();
        for index in 0..seq.frames {
            let (labels, image, mask) = read_frame(files, &dir, index)?;
            let cam = camera(&labels);
            annotation.frame_annotations.push(frame_annotation(&labels, cam.clone()));
            if summary.frames.is_multiple_of(shard_frames) {
                if let Some(w) = writer.take() {
                    w.finish()?;
                }
                let name = objectron_records(summary.frames / shard_frames, shards);
                writer = Some(TfRecordWriter::create(&root.join(&name))?);
                summary.tfrecords.push(name);
            }
            let relative = format!("{}/{}/{}", seq.scene, seq.sequence, labels.image.file);
            let features = frame_features(&labels, cam, image, mask, &relative);
            let example = Example::from_features(features);
            writer.as_mut().expect("a shard is open").write(&example.encode_to_vec())?;
            if settings.sequence_examples {
                // The same features (the image too) go on into the sequence's record.
                frames.push(example.features.expect("made from features").feature);
            }
            summary.frames += 1;
            bar.inc(1);
        }
        if settings.sequence_examples {
            if sequence_writer.as_ref().is_none_or(|(s, _)| *s != seq_shard) {
                if let Some((_, w)) = sequence_writer.take() {
                    w.finish()?;
                }
                let name = objectron_sequence_records(seq_shard, sequence_shard_count);
                std::fs::create_dir_all(root.join(&name).parent().expect("has a parent"))
                    .with_context(|| format!("creating the folder of {name}"))?;
                sequence_writer = Some((seq_shard, TfRecordWriter::create(&root.join(&name))?));
                summary.sequence_records.push(name);
            }
            let record = sequence_example(seq, frames);
            sequence_writer.as_mut().expect("a shard is open").1.write(&record.encode_to_vec())?;
        }
        let name = objectron_annotation(&seq.scene, &seq.sequence);
        let path = root.join(&name);
        std::fs::create_dir_all(path.parent().expect("has a parent"))
            .with_context(|| format!("creating the folder of {}", path.display()))?;
        write_atomic(&path, &annotation.encode_to_vec())?;
        summary.annotations.push(name);
    }
    if let Some(w) = writer.take() {
        w.finish()?;
    }
    if let Some((_, w)) = sequence_writer.take() {
        w.finish()?;
    }
    Ok(summary)
}

/// A frame's labels, its RGB file and its mask file, as written.
fn read_frame(files: &DatasetFiles, dir: &str, index: usize) -> Result<(FrameLabels, Vec<u8>, Vec<u8>)> {
    // The labels and mask names do not depend on the RGB format; the image is named in the labels.
    let names = FrameFiles::new(index);
    let labels = read_labels(files, dir, &names)?;
    let image = files.read(&format!("{dir}/{}", labels.image.file))?;
    let mask = files.read(&format!("{dir}/{}", names.mask))?;
    Ok((labels, image, mask))
}

/// A sequence as Objectron's video records hold it: context `sequence_id` (scene/sequence)
/// and `count` (frames), and each frame feature as a feature list in frame order.
fn sequence_example(seq: &SequenceInfo, frames: Vec<BTreeMap<String, Feature>>) -> SequenceExample {
    let context = BTreeMap::from([
        ("sequence_id".to_string(), Feature::bytes(vec![sequence_path(&seq.scene, &seq.sequence).into_bytes()])),
        ("count".to_string(), Feature::ints(vec![frames.len() as i64])),
    ]);
    SequenceExample::from_frames(context, frames)
}

fn rows3(m: &[[f64; 3]; 3]) -> Vec<f32> {
    m.iter().flatten().map(|&v| v as f32).collect()
}

fn rows4(m: &[[f64; 4]; 4]) -> Vec<f32> {
    m.iter().flatten().map(|&v| v as f32).collect()
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Objects in the world frame, with Objectron's 9 unit-box keypoints.
fn sequence_objects(seq: &SequenceInfo, categories: &BTreeMap<String, String>) -> Result<Vec<Object>> {
    let mut unit = vec![KeyPoint { x: 0.0, y: 0.0, z: 0.0, ..Default::default() }];
    unit.extend(BOX_VERTEX_SIGNS.iter().map(|s| KeyPoint {
        x: 0.5 * s[0] as f32,
        y: 0.5 * s[1] as f32,
        z: 0.5 * s[2] as f32,
        ..Default::default()
    }));
    seq.objects
        .iter()
        .map(|o| {
            let category =
                categories.get(&o.mesh).with_context(|| format!("sequence {}: mesh {:?} is not in the manifest", seq.sequence, o.mesh))?;
            Ok(Object {
                id: o.id as i32,
                category: category.clone(),
                r#type: ObjectType::BoundingBox as i32,
                rotation: rows3(&o.world_rotation),
                translation: f32s(&o.world_translation),
                scale: f32s(&o.scale),
                keypoints: unit.clone(),
                method: ObjectMethod::Augmentation as i32,
            })
        })
        .collect()
}

/// ARKit's camera record for a labelled frame (pose and intrinsics of the stored image).
fn camera(labels: &FrameLabels) -> ArCamera {
    let (w, h) = (labels.image.width, labels.image.height);
    let k = Intrinsics::from_matrix(&labels.camera.intrinsics);
    let world_from_camera = mat4_from_rows(&labels.camera.world_from_camera);
    ArCamera {
        tracking_state: Some(TrackingState::Normal as i32),
        transform: rows4(&labels.camera.world_from_camera),
        image_resolution_width: Some(w as i32),
        image_resolution_height: Some(h as i32),
        intrinsics: rows3(&labels.camera.intrinsics),
        projection_matrix: rows4(&mat4_to_rows(&k.gl_projection(w, h, AR_PROJECTION_NEAR, AR_PROJECTION_FAR))),
        view_matrix: rows4(&mat4_to_rows(&world_from_camera.inverse())),
    }
}

fn frame_annotation(labels: &FrameLabels, camera: ArCamera) -> FrameAnnotation {
    let annotations = labels
        .objects
        .iter()
        .map(|o| ObjectAnnotation {
            object_id: o.id as i32,
            keypoints: o
                .keypoints_3d
                .iter()
                .zip(&o.keypoints_normalized)
                .enumerate()
                .map(|(i, (p, n))| AnnotatedKeyPoint {
                    id: i as i32,
                    point_3d: Some(Point3D { x: p[0] as f32, y: p[1] as f32, z: p[2] as f32 }),
                    point_2d: Some(NormalizedPoint2D { x: n[0] as f32, y: n[1] as f32, depth: n[2] as f32 }),
                    hidden: false,
                })
                .collect(),
            visibility: o.visibility as f32,
            rotation: rows3(&o.rotation),
            translation: f32s(&o.translation),
            scale: f32s(&o.scale),
        })
        .collect();
    FrameAnnotation {
        frame_id: labels.frame.index as i32,
        annotations,
        camera: Some(camera),
        timestamp: labels.frame.timestamp,
        plane_center: labels.plane.as_ref().map(|p| f32s(&p.center)).unwrap_or_default(),
        plane_normal: labels.plane.as_ref().map(|p| f32s(&p.normal)).unwrap_or_default(),
    }
}

/// One frame's features, named as Objectron's `FEATURE_MAP` reads them (its `features.py`);
/// per-instance features are concatenated in label order. `image/alpha` is the frame's
/// 16-bit instance mask PNG (values are `object/id`).
fn frame_features(labels: &FrameLabels, cam: ArCamera, image: Vec<u8>, mask: Vec<u8>, filename: &str) -> BTreeMap<String, Feature> {
    let objects = &labels.objects;
    let format = if labels.image.file.ends_with(".png") { "png" } else { "jpeg" };
    let mut f = BTreeMap::new();
    let mut put = |k: &str, v: Feature| {
        f.insert(k.to_string(), v);
    };
    put("image/encoded", Feature::bytes(vec![image]));
    put("image/format", Feature::bytes(vec![format.as_bytes().to_vec()]));
    put("image/filename", Feature::bytes(vec![filename.as_bytes().to_vec()]));
    put("image/width", Feature::ints(vec![labels.image.width as i64]));
    put("image/height", Feature::ints(vec![labels.image.height as i64]));
    put("image/channels", Feature::ints(vec![3]));
    put("image/colorspace", Feature::bytes(vec![b"RGB".to_vec()]));
    put("image/alpha", Feature::bytes(vec![mask]));
    // Microseconds since the capture started; the frame's index in its sequence.
    put("image/timestamp", Feature::ints(vec![(labels.frame.timestamp * 1e6).round() as i64]));
    put("image/id", Feature::ints(vec![labels.frame.index as i64]));
    put("instance_num", Feature::ints(vec![objects.len() as i64]));
    put("point_num", Feature::ints(objects.iter().map(|o| o.keypoints_3d.len() as i64).collect()));
    put("point_2d", Feature::floats(objects.iter().flat_map(|o| o.keypoints_normalized.iter().flatten().map(|&v| v as f32)).collect()));
    put("point_3d", Feature::floats(objects.iter().flat_map(|o| o.keypoints_3d.iter().flatten().map(|&v| v as f32)).collect()));
    put("object/id", Feature::ints(objects.iter().map(|o| o.id as i64).collect()));
    put("object/name", Feature::bytes(objects.iter().map(|o| o.category.as_bytes().to_vec()).collect()));
    put("object/translation", Feature::floats(objects.iter().flat_map(|o| f32s(&o.translation)).collect()));
    put("object/orientation", Feature::floats(objects.iter().flat_map(|o| rows3(&o.rotation)).collect()));
    put("object/scale", Feature::floats(objects.iter().flat_map(|o| f32s(&o.scale)).collect()));
    put("object/visibility", Feature::floats(objects.iter().map(|o| o.visibility as f32).collect()));
    put("camera/intrinsics", Feature::floats(cam.intrinsics));
    put("camera/extrinsics", Feature::floats(cam.transform));
    put("camera/projection", Feature::floats(cam.projection_matrix));
    put("camera/view", Feature::floats(cam.view_matrix));
    if let Some(o) = &labels.camera.orientation {
        put("camera/orientation", Feature::bytes(vec![o.as_bytes().to_vec()]));
    }
    let plane = labels.plane.as_ref();
    put("plane/center", Feature::floats(plane.map(|p| f32s(&p.center)).unwrap_or_default()));
    put("plane/normal", Feature::floats(plane.map(|p| f32s(&p.normal)).unwrap_or_default()));
    f
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conventions::mat3_from_rows;
    use crate::output::manifest::PlacedInfo;

    #[test]
    fn unit_keypoints_scaled_and_posed_give_the_world_box() {
        // Objectron: world box = rotation · scale · keypoint + translation.
        let seq = SequenceInfo {
            scene: "s".into(),
            sequence: "q".into(),
            frames: 0,
            scene_frames: vec![],
            objects: vec![PlacedInfo {
                id: 3,
                mesh: "m".into(),
                variant: None,
                world_rotation: [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]],
                world_translation: [1.0, -1.3, 0.5],
                scale: [0.1, 0.08, 0.28],
                material: Default::default(),
                pair: None,
            }],
            camera_distance_m: None,
        };
        let cats = BTreeMap::from([("m".to_string(), "shoe".to_string())]);
        let objs = sequence_objects(&seq, &cats).unwrap();
        let o = &objs[0];
        let b = crate::conventions::OrientedBox {
            rotation: mat3_from_rows(&seq.objects[0].world_rotation),
            translation: glam::DVec3::from_array(seq.objects[0].world_translation),
            scale: glam::DVec3::from_array(seq.objects[0].scale),
        };
        let r = mat3_from_rows(&std::array::from_fn(|i| std::array::from_fn(|j| o.rotation[i * 3 + j] as f64)));
        for (kp, expect) in o.keypoints.iter().zip(b.keypoints()) {
            let local = glam::DVec3::new(kp.x as f64, kp.y as f64, kp.z as f64) * b.scale;
            let world = r * local + glam::DVec3::new(o.translation[0] as f64, o.translation[1] as f64, o.translation[2] as f64);
            assert!((world - expect).length() < 1e-6);
        }
        assert!(sequence_objects(&seq, &BTreeMap::new()).is_err());
    }
}
