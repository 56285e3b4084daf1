//! MobilePose targets written by `generate --targets mobilepose`, checked against the
//! labels and mask recomputed here, decoded back to the labelled boxes, and served by a
//! one-stage ONNX model through `arsynth check`.

mod common;
use arsynth::conventions::{mat3_from_rows, Intrinsics, OrientedBox};
use arsynth::dataset::{self as mobilepose, DecoderConfig};
use arsynth::geometry::{epnp, iou};
use common::*;
use glam::DVec3;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn npy(path: &Path) -> (Vec<u64>, Vec<f32>) {
    let f = npyz::NpyFile::new(std::io::BufReader::new(std::fs::File::open(path).unwrap())).unwrap();
    let shape = f.shape().to_vec();
    (shape, f.into_vec::<f32>().unwrap())
}

fn label_box(o: &Value) -> OrientedBox {
    OrientedBox {
        rotation: mat3_from_rows(&mat3(&o["rotation"])),
        translation: DVec3::from_array(vec3(&o["translation"])),
        scale: DVec3::from_array(vec3(&o["scale"])),
    }
}

fn dataset(dir: &Path) -> PathBuf {
    let out = dir.join("out");
    let cfg = config_text(
        r#"
        seed = 5
        [sequences]
        per_scene = 1
        frames = 6
        objects = [2, 3]
        "#,
    );
    generate(dir, &cfg, &out, &["--targets", "mobilepose"]);
    out
}

/// Objects the one-stage decoder can find: centre inside the image, not truncated, and no
/// other object's centre inside its peak window.
fn decodable(labels: &Value, window_cells: f64) -> Vec<u64> {
    let objs = labels["objects"].as_array().unwrap();
    let (w, h) = (f(&labels["image"]["width"]), f(&labels["image"]["height"]));
    objs.iter()
        .filter(|o| {
            let c = &o["keypoints_2d"][0];
            let (u, v) = (f(&c[0]), f(&c[1]));
            let apart = objs.iter().all(|q| {
                q["id"] == o["id"] || {
                    let d = &q["keypoints_2d"][0];
                    ((f(&d[0]) - u) / 16.0).abs().max(((f(&d[1]) - v) / 16.0).abs()) > window_cells + 1.0
                }
            });
            o["pixels"].as_u64().unwrap() > 0
                && !o["truncated"].as_bool().unwrap()
                && u >= 0.0
                && v >= 0.0
                && u < w - 16.0
                && v < h - 16.0
                && apart
        })
        .map(|o| o["id"].as_u64().unwrap())
        .collect()
}

#[test]
fn targets_match_the_labels_and_decode_back_to_the_labelled_boxes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dataset(dir.path());
    let mut decoded_objects = 0;
    let mut displacement_cells = 0;
    let manifest = json(&out.join("manifest.json"));
    let targets = &manifest["config"]["output"]["mobilepose"];
    let (sigma_scale, sigma_min) = (f(&targets["sigma_scale"]), f(&targets["sigma_min"]));
    for fr in frames(&out) {
        let stem = fr.labels["image"]["file"].as_str().unwrap().trim_end_matches(".rgb.jpg").to_string();
        let (hs, heat) = npy(&fr.dir.join(format!("{stem}.heatmap.npy")));
        let (os, offsets) = npy(&fr.dir.join(format!("{stem}.offsets.npy")));
        let (ss, shape) = npy(&fr.dir.join(format!("{stem}.shape.npy")));
        assert_eq!(hs, vec![30, 40]);
        assert_eq!(os, vec![30, 40, 16]);
        assert_eq!(ss, vec![120, 160, 4]);
        // Segmentation channel: the covered fraction of each 4×4 block, from the mask.
        for r in 0..120 {
            for c in 0..160 {
                let covered = (0..16).filter(|i| fr.mask[(4 * r + i / 4) * fr.width + 4 * c + i % 4] != 0).count();
                assert_eq!(shape[(r * 160 + c) * 4 + 3], covered as f32 / 16.0);
            }
        }
        let k = intrinsics(&fr.labels);
        let k = Intrinsics { fx: k[0], fy: k[1], cx: k[2], cy: k[3] };
        // At each object's nearest cell the displacements point at its vertices.
        for o in fr.labels["objects"].as_array().unwrap() {
            let c = &o["keypoints_2d"][0];
            let (gx, gy) = (f(&c[0]) / 16.0, f(&c[1]) / 16.0);
            let (col, row) = (gx.round(), gy.round());
            if !(0.0..40.0).contains(&col) || !(0.0..30.0).contains(&row) {
                continue;
            }
            let cell = row as usize * 40 + col as usize;
            let expected = (-((col - gx).powi(2) + (row - gy).powi(2)) / (2.0 * sigma(o, sigma_scale, sigma_min).powi(2))).exp();
            if (heat[cell] as f64 - expected).abs() < 1e-5 {
                displacement_cells += 1;
                for kpi in 1..9 {
                    let v = &o["keypoints_2d"][kpi];
                    let dx = offsets[cell * 16 + 2 * (kpi - 1)] as f64 * 30.0 + col;
                    let dy = offsets[cell * 16 + 2 * (kpi - 1) + 1] as f64 * 30.0 + row;
                    assert!((dx - f(&v[0]) / 16.0).abs() < 1e-4 && (dy - f(&v[1]) / 16.0).abs() < 1e-4);
                }
            }
        }
        let cfg = DecoderConfig::default();
        let heads = mobilepose::Heads { heatmap: &heat, offsets: &offsets, rows: 30, cols: 40 };
        let detections = mobilepose::decode(&heads, 640, 480, &k, &cfg);
        for id in decodable(&fr.labels, cfg.local_max_distance as f64) {
            let o = fr.labels["objects"].as_array().unwrap().iter().find(|o| o["id"] == id).unwrap();
            let truth = label_box(o);
            let c = &o["keypoints_2d"][0];
            let best = detections
                .iter()
                .find(|d| ((d.keypoints_2d[0].x - f(&c[0])).powi(2) + (d.keypoints_2d[0].y - f(&c[1])).powi(2)).sqrt() < 16.0)
                .unwrap_or_else(|| panic!("object {id} of {} was not decoded", fr.dir.display()));
            let est = best.box_up_to_scale.unwrap();
            let est = epnp::scaled(&est, epnp::scale_from_oracle(&est, truth.translation).unwrap());
            let v = iou::iou(&est, &truth);
            assert!(v > 0.99, "decoded box of object {id}: 3D IoU {v}");
            decoded_objects += 1;
        }
    }
    assert!(decoded_objects >= 6, "too few decodable objects to mean anything: {decoded_objects}");
    assert!(displacement_cells >= decoded_objects, "displacements checked at {displacement_cells} cells");
    eprintln!("{decoded_objects} objects decoded, displacements checked at {displacement_cells} peak cells");
}

/// σ of an object's Gaussian with the dataset's target settings, in cells.
fn sigma(o: &Value, sigma_scale: f64, sigma_min: f64) -> f64 {
    let b = &o["bbox_projected"];
    let long = ((f(&b[2]) - f(&b[0])) / 16.0).max((f(&b[3]) - f(&b[1])) / 16.0);
    (sigma_scale * long).max(sigma_min)
}

/// An ONNX model that ignores its image and returns fixed heatmap and displacements.
fn constant_onnx(heat: &[f32], offsets: &[f32]) -> Vec<u8> {
    use prost::Message;
    use tract_onnx::pb::*;
    let dims = |d: &[i64]| TypeProto {
        value: Some(type_proto::Value::TensorType(type_proto::Tensor {
            elem_type: 1,
            shape: Some(TensorShapeProto {
                dim: d
                    .iter()
                    .map(|&v| tensor_shape_proto::Dimension {
                        value: Some(tensor_shape_proto::dimension::Value::DimValue(v)),
                        ..Default::default()
                    })
                    .collect(),
            }),
        })),
        ..Default::default()
    };
    let tensor = |name: &str, d: &[i64], data: &[f32]| TensorProto {
        name: name.into(),
        dims: d.to_vec(),
        data_type: 1,
        float_data: data.to_vec(),
        ..Default::default()
    };
    let node = |op: &str, inputs: &[&str], output: &str, attribute: Vec<AttributeProto>| NodeProto {
        op_type: op.into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.into()],
        name: output.into(),
        attribute,
        ..Default::default()
    };
    let axes = AttributeProto { name: "axes".into(), r#type: 7, ints: vec![1, 2, 3], ..Default::default() };
    let graph = GraphProto {
        name: "constant-mobilepose".into(),
        node: vec![
            node("ReduceMean", &["image"], "mean", vec![axes]),
            node("Mul", &["mean", "zero"], "nothing", vec![]),
            node("Add", &["nothing", "heat_const"], "heatmap", vec![]),
            node("Add", &["nothing", "offsets_const"], "offsets", vec![]),
        ],
        initializer: vec![
            tensor("zero", &[], &[0.0]),
            tensor("heat_const", &[1, 30, 40, 1], heat),
            tensor("offsets_const", &[1, 30, 40, 16], offsets),
        ],
        input: vec![ValueInfoProto { name: "image".into(), r#type: Some(dims(&[1, 480, 640, 3])), ..Default::default() }],
        output: vec![
            ValueInfoProto { name: "heatmap".into(), r#type: Some(dims(&[1, 30, 40, 1])), ..Default::default() },
            ValueInfoProto { name: "offsets".into(), r#type: Some(dims(&[1, 30, 40, 16])), ..Default::default() },
        ],
        ..Default::default()
    };
    ModelProto {
        ir_version: 7,
        opset_import: vec![OperatorSetIdProto { domain: String::new(), version: 13 }],
        graph: Some(graph),
        ..Default::default()
    }
    .encode_to_vec()
}

#[test]
fn a_one_stage_onnx_model_is_decoded_and_scored_by_check() {
    let dir = tempfile::tempdir().unwrap();
    let out = dataset(dir.path());
    // A dataset of one frame, and a "model" that returns that frame's targets.
    let fr = frames(&out).into_iter().max_by_key(|fr| decodable(&fr.labels, 2.0).len()).unwrap();
    let stem = fr.labels["image"]["file"].as_str().unwrap().trim_end_matches(".rgb.jpg").to_string();
    let single = dir.path().join("single/scene/seq");
    std::fs::create_dir_all(&single).unwrap();
    // Frame 0 of the one sequence its manifest lists; the labels name their RGB.
    for kind in ["mask.png", "nocs.exr", "depth.exr", "labels.json"] {
        std::fs::copy(fr.dir.join(format!("{stem}.{kind}")), single.join(format!("000000.{kind}"))).unwrap();
    }
    std::fs::copy(fr.dir.join(format!("{stem}.rgb.jpg")), single.join(format!("{stem}.rgb.jpg"))).unwrap();
    let format = json(&out.join("manifest.json"))["format_version"].clone();
    let manifest =
        serde_json::json!({"format_version": format, "tool": "arsynth", "sequences": [{"scene": "scene", "sequence": "seq", "frames": 1}]});
    std::fs::write(dir.path().join("single/manifest.json"), manifest.to_string()).unwrap();
    let (_, heat) = npy(&fr.dir.join(format!("{stem}.heatmap.npy")));
    let (_, offsets) = npy(&fr.dir.join(format!("{stem}.offsets.npy")));
    let model = dir.path().join("mobilepose.onnx");
    std::fs::write(&model, constant_onnx(&heat, &offsets)).unwrap();

    let report = dir.path().join("report");
    let root = dir.path().join("single");
    let o = arsynth(&[
        "check",
        root.to_str().unwrap(),
        "--quiet",
        "--model",
        model.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--min-pixels",
        "1",
    ]);
    assert_ok(&o);
    let r: Value = serde_json::from_slice(&std::fs::read(report.join("report.json")).unwrap()).unwrap();
    assert!(r["summary"]["model"]["kind"].as_str().unwrap().starts_with("one-stage"));
    let want = decodable(&fr.labels, 2.0);
    assert!(!want.is_empty());
    for obj in r["objects"].as_array().unwrap() {
        if want.contains(&obj["id"].as_u64().unwrap()) {
            let p = &obj["prediction"];
            assert!(f(&p["iou_oracle"]) > 0.99, "{obj}");
            assert!(f(&p["iou_plane"]) > 0.99, "plane scale: {obj}");
        }
    }
    assert_eq!(r["summary"]["model"]["false_positives"], 0);
}
