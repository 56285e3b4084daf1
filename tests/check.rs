//! `arsynth check` run as a user would: a clean dataset passes with zero violations and an
//! exact EPnP round trip; planted errors are each flagged with the right reason; bad
//! input fails clearly.

mod common;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One clean dataset (with MobilePose targets) shared by the tests of this file.
fn dataset() -> &'static (tempfile::TempDir, PathBuf) {
    static DATA: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    DATA.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let cfg = config_text(
            r#"
            seed = 11
            [sequences]
            per_scene = 2
            frames = 5
            objects = [2, 3]
            "#,
        );
        generate(dir.path(), &cfg, &out, &["--targets", "mobilepose"]);
        (dir, out)
    })
}

fn check(dataset: &Path, extra: &[&str]) -> (std::process::Output, Value) {
    let report = dataset.join("check");
    let mut args = vec!["check", dataset.to_str().unwrap(), "--quiet", "--report", report.to_str().unwrap()];
    args.extend_from_slice(extra);
    let out = arsynth(&args);
    let json = std::fs::read(report.join("report.json")).map(|b| serde_json::from_slice(&b).unwrap()).unwrap_or(Value::Null);
    (out, json)
}

/// Every flag's reason, object and frame, but `file_changed`: a planted error changes a file,
/// which the dataset's records catch too (asserted where it matters).
fn reasons(report: &Value) -> Vec<(String, Option<u64>, String)> {
    all_reasons(report).into_iter().filter(|(r, _, _)| r != "file_changed").collect()
}

fn all_reasons(report: &Value) -> Vec<(String, Option<u64>, String)> {
    report["flags"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| (f["reason"].as_str().unwrap().to_string(), f["object"].as_u64(), f["frame"].as_str().unwrap().to_string()))
        .collect()
}

fn first_labels(root: &Path) -> PathBuf {
    files_under(root).into_iter().find(|p| p.to_string_lossy().ends_with("000000.labels.json")).unwrap()
}

/// A copy of the clean dataset to plant errors in, and the labels of its first frame.
fn planted_copy() -> (tempfile::TempDir, PathBuf) {
    let (_, clean) = dataset();
    let dir = tempfile::tempdir().unwrap();
    copy_tree(clean, dir.path());
    let labels = first_labels(dir.path());
    (dir, labels)
}

fn edit_labels(path: &Path, f: impl FnOnce(&mut Value)) {
    let mut v: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(path, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
}

#[test]
fn a_generated_dataset_passes_every_check() {
    let (_, out) = dataset();
    let (o, report) = check(out, &[]);
    assert_ok(&o);
    let s = &report["summary"];
    assert_eq!(s["violations"], 0, "{:#?}", report["flags"]);
    assert_eq!(s["frames"], 10);
    assert!(s["objects"].as_u64().unwrap() >= 20);
    // Noiseless keypoints: the round trip is exact but for floating point (the unit test's 1e-6).
    assert!(s["epnp_round_trip_min_iou"].as_f64().unwrap() > 1.0 - 1e-6, "{}", s["epnp_round_trip_min_iou"]);
    // Every object got its checks, and they passed.
    for obj in report["objects"].as_array().unwrap() {
        let c = &obj["consistency"];
        assert_eq!(c["outside_hull"], 0);
        assert!(c["nocs_pass"].as_f64().unwrap() >= 0.99);
        assert!(c["epnp_iou"].as_f64().unwrap() > 1.0 - 1e-6, "{obj}");
    }
    let html = std::fs::read_to_string(out.join("check/report.html")).unwrap();
    assert!(html.contains("no self-consistency violations"));
    assert!(html.contains("thumbs/00.png"));
    assert!(out.join("check/thumbs/00.png").exists());
}

#[test]
fn two_swapped_vertices_are_flagged() {
    let (dir, labels) = planted_copy();
    let mut id = 0;
    edit_labels(&labels, |v| {
        let o = &mut v["objects"][0];
        id = o["id"].as_u64().unwrap();
        for key in ["keypoints_3d", "keypoints_2d", "keypoints_normalized"] {
            o[key].as_array_mut().unwrap().swap(1, 8);
        }
    });
    let (o, report) = check(dir.path(), &[]);
    assert!(!o.status.success(), "a planted error must fail the check");
    assert!(stderr(&o).contains("keypoints_vs_pose"), "{}", stderr(&o));
    let flags = reasons(&report);
    assert!(flags.iter().any(|(r, obj, f)| r == "keypoints_vs_pose" && *obj == Some(id) && f.ends_with("000000.labels.json")), "{flags:?}");
    // Only that object of that frame, and the labels file is known to have changed.
    assert!(flags.iter().all(|(_, obj, f)| *obj == Some(id) && f.ends_with("000000.labels.json") && f.contains("seq000")), "{flags:?}");
    let changed: Vec<_> = all_reasons(&report).into_iter().filter(|(r, _, _)| r == "file_changed").collect();
    assert!(changed.len() == 1 && changed[0].2.ends_with("seq000/000000.labels.json"), "{changed:?}");
}

#[test]
fn a_box_shifted_by_five_centimetres_is_flagged() {
    let (dir, labels) = planted_copy();
    let mut id = 0;
    // Shift the box and everything derived from it consistently: only the pixels can tell.
    edit_labels(&labels, |v| {
        let k = v["camera"]["intrinsics"].clone();
        let (fx, fy, cx, cy) = (f(&k[0][0]), f(&k[1][1]), f(&k[0][2]), f(&k[1][2]));
        let (w, h) = (f(&v["image"]["width"]), f(&v["image"]["height"]));
        let pose = v["camera"]["world_from_camera"].clone();
        let o = &mut v["objects"][0];
        id = o["id"].as_u64().unwrap();
        let shift = [0.05, 0.0, 0.0];
        let t = vec3(&o["translation"]);
        o["translation"] = serde_json::json!([t[0] + shift[0], t[1] + shift[1], t[2] + shift[2]]);
        let kp: Vec<[f64; 3]> = o["keypoints_3d"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                let p = vec3(p);
                [p[0] + shift[0], p[1] + shift[1], p[2] + shift[2]]
            })
            .collect();
        let kp2: Vec<[f64; 2]> = kp.iter().map(|p| [cx + fx * p[0] / -p[2], cy - fy * p[1] / -p[2]]).collect();
        o["keypoints_normalized"] = serde_json::json!(kp.iter().zip(&kp2).map(|(p, q)| [q[0] / w, q[1] / h, -p[2]]).collect::<Vec<_>>());
        o["keypoints_3d"] = serde_json::json!(kp);
        o["keypoints_2d"] = serde_json::json!(kp2);
        let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for q in &kp2[1..] {
            (u0, v0, u1, v1) = (u0.min(q[0]), v0.min(q[1]), u1.max(q[0]), v1.max(q[1]));
        }
        o["bbox_projected"] = serde_json::json!([u0, v0, u1, v1]);
        // World translation moves by R_wc · shift.
        let r: Vec<[f64; 3]> = (0..3).map(|i| [f(&pose[i][0]), f(&pose[i][1]), f(&pose[i][2])]).collect();
        let wt = vec3(&o["world_translation"]);
        let d = mul(&[r[0], r[1], r[2]], shift);
        o["world_translation"] = serde_json::json!([wt[0] + d[0], wt[1] + d[1], wt[2] + d[2]]);
    });
    let (o, report) = check(dir.path(), &[]);
    assert!(!o.status.success());
    let flags = reasons(&report);
    assert!(flags.iter().any(|(r, obj, _)| r == "nocs_reprojection" && *obj == Some(id)), "{flags:?}");
    assert!(!flags.iter().any(|(r, _, _)| r == "keypoints_vs_pose" || r == "world_vs_camera"), "the shift was consistent: {flags:?}");
}

#[test]
fn a_mask_from_another_frame_is_flagged() {
    let (dir, labels) = planted_copy();
    let seq = labels.parent().unwrap();
    std::fs::copy(seq.join("000004.mask.png"), seq.join("000000.mask.png")).unwrap();
    let (o, report) = check(dir.path(), &[]);
    assert!(!o.status.success());
    let flags = reasons(&report);
    assert!(flags.iter().any(|(r, _, f)| r == "mask_vs_labels" && f.ends_with("000000.labels.json")), "{flags:?}");
    assert!(flags.iter().all(|(_, _, f)| f.ends_with("000000.labels.json")), "{flags:?}");
}

#[test]
fn missing_and_corrupt_files_are_flagged_with_their_names() {
    let (dir, labels) = planted_copy();
    let seq = labels.parent().unwrap();
    std::fs::remove_file(seq.join("000001.nocs.exr")).unwrap();
    std::fs::write(seq.join("000002.depth.exr"), b"not an exr").unwrap();
    std::fs::write(seq.join("000003.labels.json"), b"{ \"image\": ").unwrap();
    let (o, report) = check(dir.path(), &[]);
    assert!(!o.status.success());
    let flags = report["flags"].as_array().unwrap();
    let has = |reason: &str, needle: &str| flags.iter().any(|f| f["reason"] == reason && f["detail"].as_str().unwrap().contains(needle));
    assert!(has("missing_file", "000001.nocs.exr"), "{flags:#?}");
    assert!(has("bad_file", "000002.depth.exr"), "{flags:#?}");
    assert!(has("bad_file", "000003.labels.json"), "{flags:#?}");
}

#[test]
fn bad_datasets_and_models_fail_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope");
    let o = arsynth(&["check", missing.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("no such dataset folder"), "{}", stderr(&o));
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = arsynth(&["check", empty.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("no arsynth dataset in"), "{}", stderr(&o));
    assert!(!empty.join("check").exists(), "nothing is written into a folder that is not a dataset");

    let (_, clean) = dataset();
    let bogus = dir.path().join("model.tflite");
    std::fs::write(&bogus, b"garbage that is not a flatbuffer").unwrap();
    let report = dir.path().join("r");
    let o = arsynth(&["check", clean.to_str().unwrap(), "--model", bogus.to_str().unwrap(), "--report", report.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("model.tflite") && stderr(&o).contains("not a TFLite flatbuffer"), "{}", stderr(&o));
    let odd = dir.path().join("model.pt");
    std::fs::write(&odd, b"x").unwrap();
    let o = arsynth(&["check", clean.to_str().unwrap(), "--model", odd.to_str().unwrap(), "--report", report.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("expected a .tflite"), "{}", stderr(&o));
    // Nothing was checked, so no report was written.
    assert!(!report.join("report.json").exists());
}

/// The reference model's official test vectors: tract with the float16 weights folded
/// must reproduce the TFLite runtime within 0.01 px and 0.001 score.

#[test]
#[ignore = "needs ../shared"]
fn check_with_the_reference_model_reports_ap_and_2d_error() {
    let shared = shared();
    let (_, clean) = dataset();
    let dir = tempfile::tempdir().unwrap();
    let report_dir = dir.path().join("report");
    let model = shared.join("models/object_detection_3d_sneakers.tflite");
    let o = arsynth(&[
        "check",
        clean.to_str().unwrap(),
        "--quiet",
        "--model",
        model.to_str().unwrap(),
        "--report",
        report_dir.to_str().unwrap(),
    ]);
    assert_ok(&o);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("AP@0.5 3D IoU"), "{stdout}");
    let report: Value = serde_json::from_slice(&std::fs::read(report_dir.join("report.json")).unwrap()).unwrap();
    let m = &report["summary"]["model"];
    assert_eq!(m["evaluated"], m["detected"]);
    assert!(m["evaluated"].as_u64().unwrap() > 10);
    let ap = &m["ap_oracle_scale"];
    assert_eq!(ap["curve"].as_array().unwrap().len(), 21);
    // AP at threshold 0 counts any overlap; it can only fall as the threshold rises.
    let curve: Vec<f64> = ap["curve"].as_array().unwrap().iter().map(|p| f(&p[1])).collect();
    assert!(curve.windows(2).all(|w| w[1] <= w[0] + 1e-12), "{curve:?}");
    assert!(curve[0] > 0.5, "the model should at least overlap most shoes: {curve:?}");
    let err = f(&m["mean_error_2d"]);
    assert!(err > 0.0 && err < 0.2 && f(&m["mean_error_2d_symmetric"]) <= err);
    for obj in report["objects"].as_array().unwrap() {
        let p = &obj["prediction"];
        assert_eq!(p["keypoints_2d"].as_array().unwrap().len(), 9);
        assert!((0.0..=1.0).contains(&f(&p["score"])));
    }
    // By distance and by on-screen size: every evaluated object in one bucket of each, the
    // bucket's recovered share from the objects' own IoUs, its distance from its labels.
    for key in ["by_distance", "by_box_area"] {
        let buckets = m[key].as_array().unwrap();
        let total: u64 = buckets.iter().map(|b| b["evaluated"].as_u64().unwrap()).sum();
        assert_eq!(total, m["evaluated"].as_u64().unwrap(), "{key}");
    }
    let objects = report["objects"].as_array().unwrap();
    for b in m["by_distance"].as_array().unwrap() {
        let lo = f(&b["range"][0]);
        let hi = b["range"][1].as_f64().unwrap_or(f64::INFINITY);
        let inside: Vec<&Value> = objects
            .iter()
            .filter(|o| {
                let labels = json(&clean.join(o["frame"].as_str().unwrap()));
                let label = labels["objects"].as_array().unwrap().iter().find(|l| l["id"] == o["id"]).unwrap().clone();
                let d = vec3(&label["translation"]).iter().map(|c| c * c).sum::<f64>().sqrt();
                assert!((d - f(&o["distance_m"])).abs() < 1e-9);
                d >= lo && d < hi
            })
            .collect();
        assert_eq!(inside.len() as u64, b["evaluated"].as_u64().unwrap(), "{b}");
        let recovered = inside.iter().filter(|o| f(&o["prediction"]["iou_oracle"]) >= 0.5).count();
        let share = recovered as f64 / inside.len().max(1) as f64;
        assert!((share - f(&b["recovered_at_50"])).abs() < 1e-12, "{b}: {share}");
    }
    let html = std::fs::read_to_string(report_dir.join("report.html")).unwrap();
    assert!(html.contains("<svg") && html.contains("AP@0.5") && html.contains("By camera distance"));
}

#[test]
fn a_folder_that_is_not_a_dataset_is_said_so_and_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    // A home directory: stray files, even a labels file from somewhere.
    let home = dir.path().join("home");
    write(&home.join("notes.txt"), "hello");
    write(&home.join("old/000000.labels.json"), "{}");
    let o = arsynth(&["check", home.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("no arsynth dataset in"), "{}", stderr(&o));
    assert!(!home.join("check").exists());
    // A Synthetic-2D dataset is named as one.
    write(&home.join("manifest.json"), r#"{"format_version": 2, "tool": "arsynth 0.1.0", "cutouts": "c"}"#);
    let o = arsynth(&["check", home.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("Synthetic-2D"), "{}", stderr(&o));
    // A dataset of another format is named as one, not read as this one.
    write(&home.join("manifest.json"), r#"{"tool": "arsynth", "sequences": []}"#);
    let o = arsynth(&["check", home.to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("dataset format 1"), "{}", stderr(&o));
}

#[test]
fn a_dataset_that_cannot_hold_the_report_gets_it_elsewhere() {
    let (_, clean) = dataset();
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("ds");
    copy_tree(clean, &copy);
    // DATASET/check cannot be made (as on read-only storage): a file is in its way.
    write(&copy.join("check"), "not a folder");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_arsynth"))
        .args(["check", copy.to_str().unwrap(), "--quiet"])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_ok(&o);
    assert!(stderr(&o).contains("cannot go into the dataset"), "{}", stderr(&o));
    assert!(dir.path().join("arsynth-check-ds/report.json").exists(), "the report is in the current folder instead");
    // A dataset still being made (journals, no manifest yet) is checked from its journals.
    std::fs::remove_file(copy.join("manifest.json")).unwrap();
    let o = arsynth(&["check", copy.to_str().unwrap(), "--quiet", "--report", dir.path().join("r2").to_str().unwrap()]);
    assert_ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("checked 10 frames"), "{}", String::from_utf8_lossy(&o.stdout));
}
