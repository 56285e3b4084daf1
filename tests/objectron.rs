//! Objectron interop end to end: export read back by Python's protobuf runtime and the
//! `tfrecord` package, a Python-written geometry.pbdata imported and generated from, and
//! malformed session files.

mod common;
use arsynth::formats::objectron::{ArCamera, ArFrame, ArPlaneAnchor, PlaneAlignment, Vec3f};
use arsynth::formats::pbdata::encode_pbdata;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

const PIP: &str = "pip install protobuf grpcio-tools tfrecord numpy";

fn tool(name: &str) -> PathBuf {
    root().join("tools/objectron").join(name)
}

fn proto_dir() -> PathBuf {
    shared().join("formats/objectron")
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}

fn rows(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().flat_map(floats).collect()
}

/// Float32 storage: equal to 1e-6, relative for values beyond 1.
fn assert_close(what: &str, got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= 1e-6 * w.abs().max(1.0), "{what}[{i}]: {g} vs {w}");
    }
}

fn labels_in(out: &Path) -> Vec<(PathBuf, Value)> {
    let mut v: Vec<PathBuf> = files_under(out).into_iter().filter(|p| p.to_string_lossy().ends_with(".labels.json")).collect();
    v.sort();
    v.into_iter()
        .map(|p| {
            let j = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            (p, j)
        })
        .collect()
}

#[test]
#[ignore = "needs ../shared and python3 with protobuf, grpcio-tools, tfrecord, numpy"]
fn export_round_trips_through_python_protobuf_and_tfrecord() {
    let protos = proto_dir();
    require_python("google.protobuf, grpc_tools, tfrecord, numpy", PIP);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config_text(&format!(
        r#"
        seed = 5
        [sequences]
        per_scene = 3
        frames = 7
        stride = 4
        objects = [8, 10]
        {CROWDED}
        [output.objectron]
        shard_frames = 8
        sequence_examples = true
        "#
    ));
    generate(dir.path(), &cfg, &out, &["--objectron"]);
    assert_occluded_and_truncated(&out);
    let parsed_dir = dir.path().join("parsed");
    python(&tool("read_export.py"), &[out.to_str().unwrap(), parsed_dir.to_str().unwrap(), "--proto-dir", protos.to_str().unwrap()]);
    let parsed: Value = serde_json::from_str(&std::fs::read_to_string(parsed_dir.join("parsed.json")).unwrap()).unwrap();

    let labels = labels_in(&out);
    assert_eq!(labels.len(), 21);
    assert_eq!(parsed["records_crc_checked"], 21 + 3, "every record's framing and CRCs verified in Python");
    let shards = |key: &str| -> Vec<String> {
        let names: std::collections::BTreeSet<&str> =
            parsed[key].as_array().unwrap().iter().map(|e| e["shard"].as_str().unwrap()).collect();
        names.into_iter().map(String::from).collect()
    };
    assert_eq!(
        shards("examples"),
        ["records-00000-of-00003.tfrecord", "records-00001-of-00003.tfrecord", "records-00002-of-00003.tfrecord"]
    );
    // Whole sequences of 7 frames, at most 8 frames a shard: one sequence each.
    assert_eq!(
        shards("sequence_examples"),
        ["records-00000-of-00003.tfrecord", "records-00001-of-00003.tfrecord", "records-00002-of-00003.tfrecord"]
    );
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["objectron"]["frames"], 21);
    assert_eq!(manifest["objectron"]["sequence_records"].as_array().unwrap().len(), 3);
    check_sequence_examples(&parsed, &labels);

    for (i, (path, l)) in labels.iter().enumerate() {
        let seq_key = format!("{}/{}", l["frame"]["scene"].as_str().unwrap(), l["frame"]["sequence"].as_str().unwrap());
        let seq = &parsed["sequences"][&seq_key];
        let index = l["frame"]["index"].as_u64().unwrap() as usize;
        let fa = &seq["frames"][index];
        let what = format!("{seq_key} frame {index}");
        check_frame_annotation(&what, l, fa, index);
        for (o, a) in l["objects"].as_array().unwrap().iter().zip(fa["annotations"].as_array().unwrap()) {
            check_object_annotation(&what, l, &fa["camera"], o, a);
            check_sequence_object(&what, seq, o);
        }
        // The i-th example is this frame (sequence order, frame order).
        check_example(&what, &parsed["examples"][i], l, &fa["camera"], &seq_key, (&parsed_dir, i), path.parent().unwrap());
    }

    // An export is never replaced unasked; asked, it is deterministic (the same bytes as
    // generate's), and a different one leaves nothing of the one before.
    let dataset = out.to_str().unwrap();
    let before: Vec<Vec<u8>> = files_under(&out.join("objectron")).iter().map(|p| std::fs::read(p).unwrap()).collect();
    let refused = arsynth(&["export-objectron", dataset]);
    assert!(!refused.status.success() && stderr(&refused).contains("--overwrite"), "{}", stderr(&refused));
    let again = ["export-objectron", dataset, "--shard-frames", "8", "--sequence-examples", "--overwrite"];
    assert_ok(&arsynth(&again));
    let after: Vec<Vec<u8>> = files_under(&out.join("objectron")).iter().map(|p| std::fs::read(p).unwrap()).collect();
    assert!(before == after, "export-objectron reproduces generate's export byte for byte");
    assert_ok(&arsynth(&["export-objectron", dataset, "--shard-frames", "100", "--overwrite"]));
    let names: Vec<String> =
        files_under(&out.join("objectron")).iter().map(|p| p.strip_prefix(&out).unwrap().display().to_string()).collect();
    assert!(
        names.iter().filter(|n| n.ends_with(".tfrecord")).eq(["objectron/tfrecords/records-00000-of-00001.tfrecord"].iter()),
        "{names:?}"
    );
    assert!(!out.join(".arsynth/staging").exists(), "the staging folder is gone");
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["objectron"]["tfrecords"], serde_json::json!(["objectron/tfrecords/records-00000-of-00001.tfrecord"]));
}

/// Each sequence's SequenceExample against its frames' labels and Examples (read back by
/// the `tfrecord` package's sequence loader).
fn check_sequence_examples(parsed: &Value, labels: &[(PathBuf, Value)]) {
    let records = parsed["sequence_examples"].as_array().unwrap();
    assert_eq!(records.len(), 3);
    let mut frame = 0;
    for r in records {
        let n = r["count"].as_u64().unwrap() as usize;
        let l = &labels[frame].1;
        let key = format!("{}/{}", l["frame"]["scene"].as_str().unwrap(), l["frame"]["sequence"].as_str().unwrap());
        assert_eq!(r["sequence_id"], key.as_str());
        assert_eq!(r["image/id"], serde_json::json!((0..n).collect::<Vec<_>>()), "{key}");
        for i in 0..n {
            let (l, ex) = (&labels[frame + i].1, &parsed["examples"][frame + i]);
            assert_eq!(r["image/timestamp"][i], ex["image/timestamp"][0], "{key} frame {i}");
            assert_eq!(r["point_2d"][i], ex["point_2d"], "{key} frame {i}");
            assert_eq!(l["frame"]["index"].as_u64(), Some(i as u64));
            // The frame's image: the JPEG beside its labels, by its CRC-32C.
            let (labels_path, rgb) = (&labels[frame + i].0, l["image"]["file"].as_str().unwrap());
            let jpeg = std::fs::read(labels_path.parent().unwrap().join(rgb)).unwrap();
            assert_eq!(
                r["image/encoded_crc"][i].as_u64(),
                Some(crc32c::crc32c(&jpeg) as u64),
                "{key} frame {i}: image/encoded is not the frame's JPEG"
            );
        }
        frame += n;
    }
    assert_eq!(frame, labels.len());
}

/// A frame's annotation against its labels: id, timestamp, camera, plane, one annotation per object.
fn check_frame_annotation(what: &str, l: &Value, fa: &Value, index: usize) {
    assert_eq!(fa["frame_id"].as_u64().unwrap() as usize, index);
    assert!((f(&fa["timestamp"]) - f(&l["frame"]["timestamp"])).abs() < 1e-12);
    let cam = &fa["camera"];
    assert_close(&format!("{what} transform"), &floats(&cam["transform"]), &rows(&l["camera"]["world_from_camera"]));
    assert_close(&format!("{what} intrinsics"), &floats(&cam["intrinsics"]), &rows(&l["camera"]["intrinsics"]));
    let (w, h) = (l["image"]["width"].as_u64().unwrap(), l["image"]["height"].as_u64().unwrap());
    assert_eq!((cam["width"].as_u64().unwrap(), cam["height"].as_u64().unwrap()), (w, h));
    assert_close(&format!("{what} plane centre"), &floats(&fa["plane_center"]), &floats(&l["plane"]["center"]));
    assert_close(&format!("{what} plane normal"), &floats(&fa["plane_normal"]), &floats(&l["plane"]["normal"]));
    assert_eq!(
        fa["annotations"].as_array().unwrap().len(),
        l["objects"].as_array().unwrap().len(),
        "{what}: one annotation per labelled object"
    );
}

/// One object's annotation against its label; each world keypoint, through the exported view
/// and GL projection matrices (computed here independently), lands on its normalized point.
fn check_object_annotation(what: &str, l: &Value, cam: &Value, o: &Value, a: &Value) {
    let (view, proj) = (floats(&cam["view_matrix"]), floats(&cam["projection_matrix"]));
    assert_eq!(a["object_id"], o["id"]);
    assert_close(&format!("{what} rotation"), &floats(&a["rotation"]), &rows(&o["rotation"]));
    assert_close(&format!("{what} translation"), &floats(&a["translation"]), &floats(&o["translation"]));
    assert_close(&format!("{what} scale"), &floats(&a["scale"]), &floats(&o["scale"]));
    assert!((f(&a["visibility"]) - f(&o["visibility"])).abs() < 1e-6);
    assert_eq!(a["keypoints"].as_array().unwrap().len(), 9, "{what}: the centre and 8 vertices");
    for (k, kp) in a["keypoints"].as_array().unwrap().iter().enumerate() {
        assert_eq!(kp["id"].as_u64().unwrap() as usize, k);
        assert_close(&format!("{what} point_3d {k}"), &floats(&kp["point_3d"]), &floats(&o["keypoints_3d"][k]));
        assert_close(&format!("{what} point_2d {k}"), &floats(&kp["point_2d"]), &floats(&o["keypoints_normalized"][k]));
        let world = {
            let wfc = rows(&l["camera"]["world_from_camera"]);
            let p = floats(&o["keypoints_3d"][k]);
            [0, 1, 2].map(|r| wfc[r * 4] * p[0] + wfc[r * 4 + 1] * p[1] + wfc[r * 4 + 2] * p[2] + wfc[r * 4 + 3])
        };
        let cam_p: Vec<f64> =
            (0..4).map(|r| view[r * 4] * world[0] + view[r * 4 + 1] * world[1] + view[r * 4 + 2] * world[2] + view[r * 4 + 3]).collect();
        let clip: Vec<f64> = (0..4).map(|r| (0..4).map(|c| proj[r * 4 + c] * cam_p[c]).sum()).collect();
        let (u, v) = ((clip[0] / clip[3] + 1.0) / 2.0, (1.0 - clip[1] / clip[3]) / 2.0);
        let n = floats(&o["keypoints_normalized"][k]);
        assert!(
            (u - n[0]).abs() < 1e-5 && (v - n[1]).abs() < 1e-5 && (-cam_p[2] - n[2]).abs() < 1e-5,
            "{what} kp {k}: ({u}, {v}) vs {n:?}"
        );
    }
}

/// The sequence's world box: rotation · scale · unit keypoint + translation is the label's world box.
fn check_sequence_object(what: &str, seq: &Value, o: &Value) {
    let obj = seq["objects"].as_array().unwrap().iter().find(|s| s["id"] == o["id"]).expect("object in the sequence");
    assert_eq!(obj["category"], o["category"]);
    assert_eq!((obj["type"].as_i64(), obj["method"].as_i64()), (Some(1), Some(2)), "BOUNDING_BOX, AUGMENTATION");
    let (r, t, s) = (floats(&obj["rotation"]), floats(&obj["translation"]), floats(&obj["scale"]));
    let world_labels = box_keypoints(&serde_json::json!({
        "rotation": o["world_rotation"], "translation": o["world_translation"], "scale": o["scale"]
    }));
    assert_eq!(obj["keypoints"].as_array().unwrap().len(), 9, "{what}: the centre and 8 vertices");
    for (k, kp) in obj["keypoints"].as_array().unwrap().iter().enumerate() {
        let u = floats(kp);
        let local = [u[0] * s[0], u[1] * s[1], u[2] * s[2]];
        let world: Vec<f64> = (0..3).map(|i| r[i * 3] * local[0] + r[i * 3 + 1] * local[1] + r[i * 3 + 2] * local[2] + t[i]).collect();
        assert_close(&format!("{what} world box kp {k}"), &world, &world_labels[k]);
    }
}

/// The frame's tf.Example against its labels, its JPEG and its mask (`parsed`: the reader's
/// folder and the example's index).
fn check_example(what: &str, ex: &Value, l: &Value, cam: &Value, seq_key: &str, (parsed_dir, i): (&Path, usize), frame_dir: &Path) {
    let objects = l["objects"].as_array().unwrap();
    let index = l["frame"]["index"].as_u64().unwrap() as usize;
    let rgb = l["image"]["file"].as_str().unwrap();
    assert_eq!(ex["image/filename"], format!("{seq_key}/{rgb}"));
    // Objectron's names: the microsecond timestamp and the frame's number in its sequence.
    let micros = (l["frame"]["timestamp"].as_f64().unwrap() * 1e6).round() as i64;
    assert_eq!(ex["image/timestamp"][0].as_i64(), Some(micros), "{what}");
    assert_eq!(ex["image/id"][0].as_u64(), Some(index as u64), "{what}");
    assert_eq!(ex["image/colorspace"], "RGB");
    assert!(ex.get("timestamp_mcsec").is_none(), "{what}: the old name is gone");
    assert_eq!(ex.get("camera/orientation"), l["camera"].get("orientation"), "{what}");
    let image = std::fs::read(parsed_dir.join(format!("images/{i:06}.image"))).unwrap();
    assert!(image == std::fs::read(frame_dir.join(rgb)).unwrap(), "{what}: image/encoded is the frame's JPEG byte for byte");
    let alpha = std::fs::read(parsed_dir.join(format!("images/{i:06}.alpha"))).unwrap();
    assert!(alpha == std::fs::read(frame_dir.join(format!("{index:06}.mask.png"))).unwrap(), "{what}: image/alpha is the mask PNG");
    assert_eq!(ex["image/width"][0], l["image"]["width"]);
    assert_eq!(ex["image/height"][0], l["image"]["height"]);
    assert_eq!(ex["instance_num"][0].as_u64(), Some(objects.len() as u64));
    let cat = |key: &str| -> Vec<f64> { objects.iter().flat_map(|o| rows(&o[key])).collect() };
    let per_object = floats(&ex["point_2d"]).len() / objects.len().max(1);
    assert_eq!(per_object, 9 * 3, "{what}: 9 keypoints (u, v, depth) per object");
    assert_close(&format!("{what} point_2d"), &floats(&ex["point_2d"]), &cat("keypoints_normalized"));
    assert_close(&format!("{what} point_3d"), &floats(&ex["point_3d"]), &cat("keypoints_3d"));
    assert_close(&format!("{what} object/orientation"), &floats(&ex["object/orientation"]), &cat("rotation"));
    let flat = |key: &str| -> Vec<f64> { objects.iter().flat_map(|o| floats(&o[key])).collect() };
    assert_close(&format!("{what} object/translation"), &floats(&ex["object/translation"]), &flat("translation"));
    assert_close(&format!("{what} object/scale"), &floats(&ex["object/scale"]), &flat("scale"));
    assert_eq!(ex["point_num"], serde_json::json!(vec![9; objects.len()]));
    assert_eq!(ex["object/name"], serde_json::json!(objects.iter().map(|o| o["category"].clone()).collect::<Vec<_>>()));
    assert_eq!(ex["object/id"], serde_json::json!(objects.iter().map(|o| o["id"].clone()).collect::<Vec<_>>()));
    assert_close(&format!("{what} camera/intrinsics"), &floats(&ex["camera/intrinsics"]), &rows(&l["camera"]["intrinsics"]));
    assert_close(&format!("{what} camera/extrinsics"), &floats(&ex["camera/extrinsics"]), &rows(&l["camera"]["world_from_camera"]));
    assert_eq!(ex["camera/view"], cam["view_matrix"]);
    assert_eq!(ex["camera/projection"], cam["projection_matrix"]);
}

#[test]
#[ignore = "needs ../shared and python3 with protobuf, grpcio-tools, tfrecord, numpy"]
fn a_python_written_session_imports_generates_and_passes_check() {
    let shared = shared();
    require_python("google.protobuf, grpc_tools, tfrecord, numpy", PIP);
    let trajectory = shared.join("assets/trajectories/arkit-pyojinkim/ARKit_camera_pose.txt");
    let dir = tempfile::tempdir().unwrap();
    let (rendered, geometry) = (dir.path().join("rendered"), dir.path().join("geometry.pbdata"));
    session_from_python(&shared, &trajectory, &rendered, &geometry);
    let scene = dir.path().join("scenes/session");
    let r = arsynth(&[
        "import-objectron",
        "--geometry",
        geometry.to_str().unwrap(),
        "--frames",
        rendered.join("frames").to_str().unwrap(),
        "--out",
        scene.to_str().unwrap(),
        "--every",
        "2",
    ]);
    assert_ok(&r);
    let said = String::from_utf8_lossy(&r.stdout);
    assert!(said.contains("8 of 16 records") && said.contains("Clockwise") && said.contains("1 horizontal"), "{said}");
    check_imported_scene(&scene, &rendered);

    let out = dir.path().join("out");
    let cfg = format!(
        r#"
            seed = 3
            [sequences]
            per_scene = 1
            objects = [2, 3]

            [[scenes]]
            path = "{}"

            [[meshes]]
            path = "{}"
            "#,
        scene.display(),
        root().join("meshes/procedural-shoe/shoe.obj").display()
    );
    generate(dir.path(), &cfg, &out, &["--objectron"]);
    assert_eq!(frames(&out).len(), 8);
    check_nocs_and_depth(&out);
    assert_ok(&arsynth(&["check", out.to_str().unwrap(), "--quiet"]));
    assert!(out.join("objectron/annotations/session/seq000.pbdata").exists());
    // The capture was portrait (its frames are turned from the sensor's): the labels and
    // Objectron's camera/orientation say so.
    let parsed_dir = dir.path().join("parsed");
    let protos = proto_dir();
    python(&tool("read_export.py"), &[out.to_str().unwrap(), parsed_dir.to_str().unwrap(), "--proto-dir", protos.to_str().unwrap()]);
    let parsed: Value = serde_json::from_str(&std::fs::read_to_string(parsed_dir.join("parsed.json")).unwrap()).unwrap();
    let examples = parsed["examples"].as_array().unwrap();
    assert_eq!(examples.len(), 8);
    assert!(examples.iter().all(|e| e["camera/orientation"] == "portrait"), "{:?}", examples[0].get("camera/orientation"));
    assert!(frames(&out).iter().all(|f| f.labels["camera"]["orientation"] == "portrait"));
}

/// A 16-frame session along the ARKit trajectory: its "video" (portrait frames rendered by
/// make-assets) into `rendered`, its geometry.pbdata written by the Python tool.
fn session_from_python(shared: &Path, trajectory: &Path, rendered: &Path, geometry: &Path) {
    assert_ok(&arsynth(&[
        "make-assets",
        "--scene-only",
        "--trajectory",
        trajectory.to_str().unwrap(),
        "--frames",
        "16",
        "--scene-dir",
        rendered.to_str().unwrap(),
    ]));
    python(
        &tool("make_session.py"),
        &[
            "--trajectory",
            trajectory.to_str().unwrap(),
            "--frames",
            "16",
            "--out",
            geometry.to_str().unwrap(),
            "--proto-dir",
            shared.join("formats/objectron").to_str().unwrap(),
        ],
    );
}

/// The import turned the 1920×1440 landscape sensor session into the portrait frames: the
/// same intrinsics and poses make-assets rendered them with, SH in RGB triples, the planes.
fn check_imported_scene(scene: &Path, rendered: &Path) {
    let imported: Value = serde_json::from_str(&std::fs::read_to_string(scene.join("scene.json")).unwrap()).unwrap();
    let original: Value = serde_json::from_str(&std::fs::read_to_string(rendered.join("scene.json")).unwrap()).unwrap();
    for (j, fr) in imported["frames"].as_array().unwrap().iter().enumerate() {
        let o = &original["frames"][2 * j];
        assert_eq!(fr["image"], format!("frames/{:06}.jpg", 2 * j));
        let (a, b) = (rows(&fr["intrinsics"]), rows(&o["intrinsics"]));
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-3), "frame {j}: K {a:?} vs {b:?}");
        let (a, b) = (rows(&fr["world_from_camera"]), rows(&o["world_from_camera"]));
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5), "frame {j}: pose {a:?} vs {b:?}");
        let sh = floats(&fr["light"]["spherical_harmonics"]);
        assert_eq!(sh.len(), 27);
        // Stored as RGB triples per coefficient (ARKit's file holds 9 red, 9 green, 9 blue):
        // the DC term is the bluish ambient's, the first linear term the warm sun's.
        assert!(sh[0] < sh[1] && sh[1] < sh[2], "DC term blue > green > red: {sh:?}");
        assert!(sh[3] > sh[4] && sh[4] > sh[5], "sun term red > green > blue: {sh:?}");
    }
    let planes = imported["planes"].as_array().unwrap();
    assert_eq!(planes.len(), 2);
    let floor = &planes[0];
    assert_eq!(floor["alignment"], "horizontal");
    assert!((rows(&floor["world_from_plane"])[7] + 1.3).abs() < 1e-6, "the floor at the session's floor height");
    assert!((f(&floor["extent"][0]) - 3.6).abs() < 1e-5, "the plane's last (largest) extent is kept");
}

// ---------------------------------------------------------------- malformed sessions

const SENSOR: (i32, i32) = (1920, 1440);

fn camera(i: usize) -> ArCamera {
    let x = 0.02 * i as f32;
    ArCamera {
        transform: vec![1.0, 0.0, 0.0, x, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        image_resolution_width: Some(SENSOR.0),
        image_resolution_height: Some(SENSOR.1),
        intrinsics: vec![1500.0, 0.0, 960.0, 0.0, 1500.0, 720.0, 0.0, 0.0, 1.0],
        ..Default::default()
    }
}

fn floor() -> ArPlaneAnchor {
    ArPlaneAnchor {
        identifier: Some("floor".into()),
        transform: vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.2, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 1.0],
        alignment: Some(PlaneAlignment::Horizontal as i32),
        center: Some(Vec3f::new(0.0, 0.0, 0.0)),
        extent: Some(Vec3f::new(2.0, 0.0, 2.0)),
        ..Default::default()
    }
}

fn session(n: usize) -> Vec<ArFrame> {
    (0..n)
        .map(|i| ArFrame {
            timestamp: Some(100.0 + i as f64 / 30.0),
            camera: Some(camera(i)),
            plane_anchor: vec![floor()],
            ..Default::default()
        })
        .collect()
}

/// Landscape frames at a quarter of the sensor size (no turn).
fn frames_dir(dir: &Path, n: usize) -> PathBuf {
    let d = dir.join("frames");
    std::fs::create_dir_all(&d).unwrap();
    for i in 0..n {
        image::RgbImage::from_pixel(480, 360, image::Rgb([90, 80, 70])).save(d.join(format!("{i:06}.png"))).unwrap();
    }
    d
}

fn import(dir: &Path, bytes: &[u8], frames: &Path) -> std::process::Output {
    let g = dir.join("geometry.pbdata");
    std::fs::write(&g, bytes).unwrap();
    arsynth(&[
        "import-objectron",
        "--geometry",
        g.to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
        "--out",
        dir.join("scene").to_str().unwrap(),
    ])
}

fn scene_frames(dir: &Path) -> usize {
    let v: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("scene/scene.json")).unwrap()).unwrap();
    v["frames"].as_array().unwrap().len()
}

#[test]
fn truncated_and_overlong_records_keep_the_whole_frames_before_them() {
    let dir = tempfile::tempdir().unwrap();
    let frames = frames_dir(dir.path(), 6);
    let bytes = encode_pbdata(&session(6));
    // Truncated last record.
    let r = import(dir.path(), &bytes[..bytes.len() - 10], &frames);
    assert_ok(&r);
    let err = stderr(&r);
    assert!(err.contains("record 5") && err.contains("truncated"), "{err}");
    assert_eq!(scene_frames(dir.path()), 5);
    // The scene is usable: sizes scaled from 1920×1440 to 480×360, no turn.
    let v: Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("scene/scene.json")).unwrap()).unwrap();
    assert_eq!(rows(&v["frames"][0]["intrinsics"]), vec![375.0, 0.0, 240.0, 0.0, 375.0, 180.0, 0.0, 0.0, 1.0]);

    // A length prefix past the end of the file after record 2.
    let mut cut = encode_pbdata(&session(3));
    cut.extend_from_slice(&1_000_000u32.to_le_bytes());
    cut.extend_from_slice(&[0u8; 40]);
    let r = import(dir.path(), &cut, &frames);
    assert_ok(&r);
    let err = stderr(&r);
    assert!(err.contains("record 3") && err.contains("1000000"), "{err}");
    assert_eq!(scene_frames(dir.path()), 3);
}

#[test]
fn frames_without_camera_or_with_nan_poses_are_skipped_by_index() {
    let dir = tempfile::tempdir().unwrap();
    let frames = frames_dir(dir.path(), 5);
    let mut s = session(5);
    s[1].camera = None;
    s[3].camera.as_mut().unwrap().transform[3] = f32::NAN;
    let r = import(dir.path(), &encode_pbdata(&s), &frames);
    assert_ok(&r);
    let err = stderr(&r);
    assert!(err.contains("frame 1: no camera"), "{err}");
    assert!(err.contains("frame 3: camera transform"), "{err}");
    assert_eq!(scene_frames(dir.path()), 3);
    let v: Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("scene/scene.json")).unwrap()).unwrap();
    let names: Vec<&str> = v["frames"].as_array().unwrap().iter().map(|f| f["image"].as_str().unwrap()).collect();
    assert_eq!(names, ["frames/000000.png", "frames/000002.png", "frames/000004.png"], "record i keeps image i");
}

#[test]
fn unpadded_frame_numbers_pair_with_records_by_number() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("frames");
    std::fs::create_dir_all(&d).unwrap();
    // ffmpeg's %d: 0.png … 11.png, which sort 0, 1, 10, 11, 2, … by name.
    for i in 0..12 {
        image::RgbImage::from_pixel(480, 360, image::Rgb([i as u8 * 20, 80, 70])).save(d.join(format!("{i}.png"))).unwrap();
    }
    assert_ok(&import(dir.path(), &encode_pbdata(&session(12)), &d));
    let v: Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("scene/scene.json")).unwrap()).unwrap();
    for (i, fr) in v["frames"].as_array().unwrap().iter().enumerate() {
        let img = image::open(dir.path().join("scene").join(fr["image"].as_str().unwrap())).unwrap().to_rgb8();
        assert_eq!(img.get_pixel(0, 0)[0], i as u8 * 20, "record {i} got another frame's image");
    }
}

#[test]
fn a_frames_folder_shorter_than_the_stream_is_named_with_the_dropped_frames() {
    let dir = tempfile::tempdir().unwrap();
    let frames = frames_dir(dir.path(), 4);
    let r = import(dir.path(), &encode_pbdata(&session(7)), &frames);
    assert_ok(&r);
    let err = stderr(&r);
    assert!(err.contains("4 images") && err.contains("frames 4..6"), "{err}");
    assert_eq!(scene_frames(dir.path()), 4);
}

#[test]
fn sessions_that_cannot_become_scenes_fail_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let frames = frames_dir(dir.path(), 3);
    // No horizontal plane: only a wall.
    let mut s = session(3);
    for f in &mut s {
        f.plane_anchor[0].alignment = Some(PlaneAlignment::Vertical as i32);
    }
    let r = import(dir.path(), &encode_pbdata(&s), &frames);
    assert!(!r.status.success());
    let err = stderr(&r);
    assert!(err.contains("geometry.pbdata") && err.contains("no horizontal plane"), "{err}");
    assert!(!dir.path().join("scene/scene.json").exists(), "nothing half-written");

    // Frames of the wrong shape for the camera.
    let odd = dir.path().join("odd");
    std::fs::create_dir_all(&odd).unwrap();
    image::RgbImage::new(500, 500).save(odd.join("000000.png")).unwrap();
    let err = stderr(&import(dir.path(), &encode_pbdata(&session(1)), &odd));
    assert!(err.contains("500×500") && err.contains("1920×1440"), "{err}");

    // An empty frames folder, an empty file, garbage.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let err = stderr(&import(dir.path(), &encode_pbdata(&session(1)), &empty));
    assert!(err.contains("no .jpg or .png images") && err.contains("ffmpeg"), "{err}");
    let err = stderr(&import(dir.path(), b"", &frames));
    assert!(err.contains("geometry.pbdata") && err.contains("empty"), "{err}");
    let err = stderr(&import(dir.path(), b"\xff\xff\xff\xff garbage", &frames));
    assert!(err.contains("no readable ARFrame"), "{err}");
}

/// An unfinished dataset (no manifest) is refused; an export that fails part way (a frame's
/// image gone) names the file and leaves the export before it untouched, with nothing staged.
#[test]
fn failed_or_unfinished_exports_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config_text(
        r#"
        seed = 2
        [sequences]
        per_scene = 2
        frames = 2
        objects = [1, 2]
        "#,
    );
    generate(dir.path(), &cfg, &out, &["--objectron"]);
    let rgb = files_under(&out).into_iter().rev().find(|p| p.to_string_lossy().ends_with(".rgb.jpg")).unwrap();
    assert_damaged_and_unfinished_refused(&out, "objectron", &rgb, "export-objectron", &["--sequence-examples"]);
}
