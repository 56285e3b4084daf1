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
    let (mut decoded_objects, mut heat_cells, mut displacement_cells, mut ambiguous_cells) = (0, 0, 0, 0);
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
        // Every cell of the heatmap and the displacements, against the targets recomputed
        // here from the boxes projected here (not the crate's keypoints): the Gaussian of
        // every object with visible pixels, the displacements to the vertices of the object
        // whose Gaussian is largest at the cell (cells where two are equal are ambiguous and
        // counted apart, and must be few).
        let k4 = intrinsics(&fr.labels);
        let objects: Vec<(f64, Vec<[f64; 2]>)> = fr.labels["objects"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|o| o["pixels"].as_u64().unwrap() > 0)
            .map(|o| {
                let kp: Vec<[f64; 2]> = box_keypoints(o).iter().map(|p| project(k4, *p)).map(|[u, v]| [u / 16.0, v / 16.0]).collect();
                let span = |a: usize| {
                    kp.iter().map(|q| q[a]).fold(f64::NEG_INFINITY, f64::max) - kp.iter().map(|q| q[a]).fold(f64::INFINITY, f64::min)
                };
                ((sigma_scale * span(0).max(span(1))).max(sigma_min), kp)
            })
            .collect();
        for row in 0..30 {
            for col in 0..40 {
                let cell = row * 40 + col;
                let p = [col as f64, row as f64];
                let mut g: Vec<(f64, usize)> = objects
                    .iter()
                    .enumerate()
                    .map(|(i, (sigma, kp))| ((-((p[0] - kp[0][0]).powi(2) + (p[1] - kp[0][1]).powi(2)) / (2.0 * sigma * sigma)).exp(), i))
                    .collect();
                g.sort_by(|a, b| b.0.total_cmp(&a.0));
                let expected = g.first().map_or(0.0, |g| g.0);
                assert!(
                    (heat[cell] as f64 - expected).abs() < 1e-5,
                    "{}: heatmap {} at cell ({col}, {row}), {expected} expected",
                    fr.dir.display(),
                    heat[cell]
                );
                heat_cells += 1;
                let offsets_at: Vec<f64> = offsets[cell * 16..cell * 16 + 16].iter().map(|&v| v as f64).collect();
                match g.as_slice() {
                    [] => assert!(offsets_at.iter().all(|&v| v == 0.0), "displacements where no object is"),
                    [(a, _), (b, _), ..] if a == b => ambiguous_cells += 1,
                    [(_, i), ..] => {
                        for kpi in 1..9 {
                            let [x, y] = objects[*i].1[kpi];
                            let (dx, dy) = (offsets_at[2 * (kpi - 1)] * 30.0 + p[0], offsets_at[2 * (kpi - 1) + 1] * 30.0 + p[1]);
                            assert!(
                                (dx - x).abs() < 1e-4 && (dy - y).abs() < 1e-4,
                                "vertex {kpi} at cell ({col}, {row}): ({dx}, {dy}) not ({x}, {y})"
                            );
                        }
                        displacement_cells += 1;
                    }
                }
            }
        }
        let k = Intrinsics { fx: k4[0], fy: k4[1], cx: k4[2], cy: k4[3] };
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
    assert!(ambiguous_cells * 100 <= heat_cells, "{ambiguous_cells} of {heat_cells} cells ambiguous");
    assert!(displacement_cells * 10 >= heat_cells * 9, "displacements checked at only {displacement_cells} of {heat_cells} cells");
    eprintln!("{decoded_objects} objects decoded; heatmap checked at {heat_cells} cells, displacements at {displacement_cells} ({ambiguous_cells} ambiguous)");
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
    // Every decodable object is in the report, and found.
    for id in &want {
        let obj = r["objects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|o| o["id"].as_u64() == Some(*id))
            .unwrap_or_else(|| panic!("object {id} not in the report"));
        let p = &obj["prediction"];
        assert!(f(&p["iou_oracle"]) > 0.99, "{obj}");
        assert!(f(&p["iou_plane"]) > 0.99, "plane scale: {obj}");
    }
    assert_eq!(r["summary"]["model"]["false_positives"], 0);
}
