//! What a dataset's readers do with damage: exports verify every file they pack against the
//! dataset's records (the journals, or the merge's BLAKE3SUMS for a dataset moved without
//! them) and pack only the dataset's own files; `check` says a dataset is unfinished, and
//! flags files that changed; whatever was made from the frames (exports, the check report)
//! goes when the frames change.

mod common;
use common::*;
use std::path::{Path, PathBuf};

const SMALL: &str = r#"
    seed = 4
    [sequences]
    per_scene = 2
    frames = 3
    objects = [1, 2]
"#;

/// A small finished dataset in `dir/name`.
fn dataset(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    generate(dir, &config_text(SMALL), &out, &[]);
    out
}

fn frame_file(out: &Path, name: &str) -> PathBuf {
    out.join("procedural-floor/seq000").join(name)
}

fn fails_naming(out: &std::process::Output, file: &Path, why: &str) {
    let err = stderr(out);
    assert!(!out.status.success() && err.contains(&file.display().to_string()) && err.contains(why), "{err}");
}

#[test]
fn every_export_refuses_a_missing_or_truncated_file_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let clean = dataset(dir.path(), "clean");
    for export in ["export-webdataset", "export-objectron", "export-bop"] {
        let missing = dir.path().join(format!("{export}-missing"));
        copy_tree(&clean, &missing);
        let mask = frame_file(&missing, "000002.mask.png");
        std::fs::remove_file(&mask).unwrap();
        fails_naming(&arsynth(&[export, missing.to_str().unwrap(), "--quiet"]), &mask, "No such file");
        let truncated = dir.path().join(format!("{export}-truncated"));
        copy_tree(&clean, &truncated);
        let rgb = frame_file(&truncated, "000001.rgb.jpg");
        let bytes = std::fs::read(&rgb).unwrap();
        std::fs::write(&rgb, &bytes[..1000]).unwrap();
        fails_naming(&arsynth(&[export, truncated.to_str().unwrap(), "--quiet"]), &rgb, "changed since it was written");
        for d in [&missing, &truncated] {
            let folder = export.trim_start_matches("export-");
            assert!(!d.join(folder).exists() && !d.join(".arsynth/staging").exists(), "{export}: nothing is left of a refused export");
        }
    }
}

#[test]
fn a_stray_file_is_not_packed_and_a_dataset_without_its_journals_is_checked_against_blake3sums() {
    let dir = tempfile::tempdir().unwrap();
    let out = dataset(dir.path(), "d");
    std::fs::write(frame_file(&out, "000000.extra.txt"), "not the dataset's").unwrap();
    assert_ok(&arsynth(&["export-webdataset", out.to_str().unwrap(), "--quiet"]));
    let listing = std::process::Command::new("tar").arg("tf").arg(out.join("webdataset/shard-000000.tar")).output().unwrap();
    let members = String::from_utf8_lossy(&listing.stdout).into_owned();
    assert!(members.contains("000000.mask.png") && !members.contains("extra"), "{members}");
    // BLAKE3SUMS lists every file the journals do, in b3sum's format.
    let sums = std::fs::read_to_string(out.join("BLAKE3SUMS")).unwrap();
    let recorded =
        files_under(&out).into_iter().filter(|p| p.starts_with(out.join("procedural-floor")) && !p.ends_with("000000.extra.txt"));
    for p in recorded {
        let bytes = std::fs::read(&p).unwrap();
        let rel = p.strip_prefix(&out).unwrap().to_str().unwrap().to_string();
        assert!(sums.contains(&format!("{}  {rel}\n", blake3::hash(&bytes).to_hex())), "{rel} is not in BLAKE3SUMS as b3sum writes it");
    }
    // Moved without .arsynth/: the exports and check read BLAKE3SUMS.
    let moved = dir.path().join("moved");
    copy_tree(&out, &moved);
    std::fs::remove_dir_all(moved.join(".arsynth")).unwrap();
    std::fs::remove_dir_all(moved.join("webdataset")).unwrap();
    let mask = frame_file(&moved, "000001.mask.png");
    let mut bytes = std::fs::read(&mask).unwrap();
    let last = bytes.len() - 1;
    bytes[last] ^= 1;
    std::fs::write(&mask, &bytes).unwrap();
    fails_naming(&arsynth(&["export-objectron", moved.to_str().unwrap(), "--quiet"]), &mask, "BLAKE3SUMS");
    let o = arsynth(&["check", moved.to_str().unwrap(), "--quiet"]);
    assert!(!o.status.success(), "a changed file is a violation");
    let report = json(&moved.join("check/report.json"));
    let flagged = report["flags"].as_array().unwrap();
    assert!(
        flagged.iter().any(|f| f["reason"] == "file_changed" && f["detail"].as_str().unwrap().contains("000001.mask.png")),
        "{flagged:?}"
    );
    assert_eq!(report["summary"]["file_records"], "BLAKE3SUMS");
}

#[test]
fn check_says_a_dataset_is_unfinished_and_checks_what_is_there_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    write(&cfg, &config_text(SMALL.replace("per_scene = 2", "per_scene = 3").as_str()));
    let out = dir.path().join("half");
    assert_ok(&run_generate(&cfg, &out, &["--shard", "0/2"]));
    let o = arsynth(&["check", out.to_str().unwrap(), "--quiet"]);
    let err = stderr(&o);
    assert!(!o.status.success() && err.contains("unfinished") && err.contains("1 of 3 units (3 of 9 frames) is missing"), "{err}");
    assert!(err.contains("--partial") && !out.join("check").exists(), "{err}");
    let o = arsynth(&["check", out.to_str().unwrap(), "--quiet", "--partial"]);
    assert_ok(&o);
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("checked 6 frames") && said.contains("partial"), "{said}");
    let report = json(&out.join("check/report.json"));
    assert_eq!(report["summary"]["unfinished"]["frames_done"], 6);
    assert_eq!(report["summary"]["file_records"], "journals");
}

#[test]
fn what_was_made_from_the_frames_goes_when_the_frames_change() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    write(&cfg, &config_text(SMALL));
    let out = dir.path().join("d");
    assert_ok(&run_generate(&cfg, &out, &[]));
    assert_ok(&arsynth(&["check", out.to_str().unwrap(), "--quiet"]));
    assert_ok(&arsynth(&["export-webdataset", out.to_str().unwrap(), "--quiet"]));
    // Another run over it: the old report and export described the old frames.
    assert_ok(&run_generate(&cfg, &out, &["--seed", "3", "--overwrite"]));
    for gone in ["check", "webdataset"] {
        assert!(!out.join(gone).exists(), "{gone} of the old run is left");
    }
    // A sequence redone by a resume: the export made from its old frames goes, and exporting
    // again needs no --overwrite.
    assert_ok(&arsynth(&["export-webdataset", out.to_str().unwrap(), "--quiet"]));
    std::fs::remove_file(frame_file(&out, "000001.nocs.exr")).unwrap();
    let r = run_generate(&cfg, &out, &["--seed", "3"]);
    assert_ok(&r);
    assert!(stderr(&r).contains("is redone"), "{}", stderr(&r));
    assert!(!out.join("webdataset").exists(), "the export of the old frames is left");
    assert_ok(&arsynth(&["export-webdataset", out.to_str().unwrap(), "--quiet"]));
    // An export folder the manifest does not list is stale: replaced without --overwrite.
    let manifest = out.join("manifest.json");
    let mut m = json(&manifest);
    m.as_object_mut().unwrap().remove("webdataset");
    std::fs::write(&manifest, serde_json::to_vec_pretty(&m).unwrap()).unwrap();
    let r = arsynth(&["export-webdataset", out.to_str().unwrap()]);
    assert_ok(&r);
    assert!(stderr(&r).contains("stale export"), "{}", stderr(&r));
    // One the manifest lists is kept unless asked.
    let r = arsynth(&["export-webdataset", out.to_str().unwrap(), "--quiet"]);
    assert!(!r.status.success() && stderr(&r).contains("--overwrite"), "{}", stderr(&r));
}

#[test]
fn exports_of_a_synthetic_2d_dataset_say_what_it_is() {
    let dir = tempfile::tempdir().unwrap();
    let (cut, _, bg) = composite_inputs(dir.path());
    let out = dir.path().join("comp");
    let args = ["composite", "--quiet", "--cutouts", cut.to_str().unwrap(), "--backgrounds", bg.to_str().unwrap(), "--count", "4"];
    assert_ok(&arsynth(&[&args[..], &["--out", out.to_str().unwrap()]].concat()));
    for export in ["export-webdataset", "export-objectron", "export-bop"] {
        let r = arsynth(&[export, out.to_str().unwrap(), "--quiet"]);
        assert!(!r.status.success() && stderr(&r).contains("is a Synthetic-2D dataset") && stderr(&r).contains(export), "{}", stderr(&r));
    }
    // No composites is no dataset; a first run that fails leaves nothing behind.
    let none = dir.path().join("none");
    let r = arsynth(&[&args[..6], &["--count", "0", "--out", none.to_str().unwrap()]].concat());
    assert!(!r.status.success() && stderr(&r).contains("count must be at least 1"), "{}", stderr(&r));
    let empty = dir.path().join("empty-cutouts");
    std::fs::create_dir_all(&empty).unwrap();
    let failed = dir.path().join("failed");
    let r = arsynth(&[
        "composite",
        "--quiet",
        "--cutouts",
        empty.to_str().unwrap(),
        "--backgrounds",
        bg.to_str().unwrap(),
        "--out",
        failed.to_str().unwrap(),
    ]);
    assert!(!r.status.success() && !failed.exists(), "{}", stderr(&r));
    let r =
        arsynth(&["composite", "--cutouts", "/no/such/cutouts", "--backgrounds", bg.to_str().unwrap(), "--out", failed.to_str().unwrap()]);
    assert!(!r.status.success() && stderr(&r).contains("/no/such/cutouts: no such folder"), "{}", stderr(&r));
    let r = arsynth(&["export-bop", "/no/such/dataset"]);
    assert!(!r.status.success() && stderr(&r).contains("no such dataset folder"), "{}", stderr(&r));
}

#[test]
fn scene_and_mesh_paths_say_what_is_wrong() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    let scene = root().join("scenes/procedural-floor");
    // The scene's scene.json itself names the scene.
    write(&cfg, &format!("[sequences]\nper_scene = 1\nframes = 1\n[[scenes]]\npath = \"{}\"\n", scene.join("scene.json").display()));
    assert_ok(&arsynth(&["generate", "--quiet", "--dry-run", "--config", cfg.to_str().unwrap()]));
    write(&cfg, &format!("[[scenes]]\npath = \"{}\"\n", root().join("scenes/procedural-flor").display()));
    let r = arsynth(&["generate", "--quiet", "--dry-run", "--config", cfg.to_str().unwrap()]);
    let err = stderr(&r);
    assert!(!r.status.success() && err.contains("relative to that file's folder") && err.contains("procedural-floor"), "{err}");
    write(&cfg, &format!("[[meshes]]\npath = \"{}\"\n", dir.path().join("nowhere.obj").display()));
    let r = arsynth(&["generate", "--quiet", "--dry-run", "--config", cfg.to_str().unwrap()]);
    assert!(
        !r.status.success() && stderr(&r).contains("nowhere.obj") && stderr(&r).contains("No such file or directory"),
        "{}",
        stderr(&r)
    );
}
