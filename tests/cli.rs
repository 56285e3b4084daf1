//! The CLI as a user runs it: bundled defaults, preview sheets, the benchmark's report.

mod common;
use common::*;

#[test]
fn generate_on_bundled_defaults_writes_a_complete_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let r = arsynth(&["generate", "--quiet", "--out", out.to_str().unwrap(), "--seed", "1"]);
    assert_ok(&r);
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(stdout.contains("frames/s") && stdout.contains("adapter"), "{stdout}");
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let frames = manifest["counts"]["frames"].as_u64().unwrap();
    assert_eq!(frames, 48, "2 sequences × 24 frames by default");
    for ext in ["rgb.jpg", "mask.png", "nocs.exr", "depth.exr", "labels.json"] {
        assert!(out.join(format!("procedural-floor/seq000/000000.{ext}")).exists(), "{ext}");
        assert!(out.join(format!("procedural-floor/seq001/000023.{ext}")).exists(), "{ext}");
    }
    // No temporary file is left behind.
    for p in files_under(&out) {
        assert!(!p.to_string_lossy().ends_with(".partial"), "{}", p.display());
    }
}

#[test]
fn preview_writes_one_contact_sheet() {
    let dir = tempfile::tempdir().unwrap();
    let r = arsynth(&["preview", "--scene", "procedural-floor", "--frames", "3", "--out", dir.path().to_str().unwrap()]);
    assert_ok(&r);
    let sheet = image::open(dir.path().join("procedural-floor.preview.png")).unwrap();
    assert_eq!((sheet.width(), sheet.height()), (640 * 4, 480 * 3));
    let r = arsynth(&["preview", "--scene", "no-such-scene", "--out", dir.path().to_str().unwrap()]);
    assert!(!r.status.success());
    assert!(stderr(&r).contains("no-such-scene"));
}

#[test]
fn bench_reports_frames_per_second_and_stages() {
    let r = arsynth(&["bench", "--frames", "4"]);
    assert_ok(&r);
    let s = String::from_utf8_lossy(&r.stdout);
    for word in ["frames/s", "placement", "render", "readback", "encode", "write"] {
        assert!(s.contains(word), "bench output lacks {word}: {s}");
    }
}
