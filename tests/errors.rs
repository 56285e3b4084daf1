//! Bad input gets a clear error (or warning) naming the file and the problem, before any
//! frame is written.

mod common;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A copy of the bundled scene with its first 3 frames, edited by `edit`.
fn scene_copy(dir: &Path, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let src = root().join("scenes/procedural-floor");
    let dst = dir.join("scene");
    std::fs::create_dir_all(dst.join("frames")).unwrap();
    let mut scene: Value = serde_json::from_str(&std::fs::read_to_string(src.join("scene.json")).unwrap()).unwrap();
    scene["frames"].as_array_mut().unwrap().truncate(3);
    for f in scene["frames"].as_array().unwrap() {
        let img = f["image"].as_str().unwrap();
        std::fs::copy(src.join(img), dst.join(img)).unwrap();
    }
    edit(&mut scene);
    write(&dst.join("scene.json"), &serde_json::to_string_pretty(&scene).unwrap());
    dst
}

fn config_for(scene: &Path, mesh: &Path) -> String {
    format!(
        r#"
            [sequences]
            per_scene = 1
            frames = 2
            objects = [1, 1]

            [[scenes]]
            path = "{}"

            [[meshes]]
            path = "{}"
            "#,
        scene.display(),
        mesh.display()
    )
}

fn bundled_mesh() -> PathBuf {
    root().join("meshes/procedural-shoe/shoe.obj")
}

/// Runs generate into a fresh folder and returns (success, stderr); checks nothing was
/// written on failure.
fn run(dir: &Path, config: &str) -> (bool, String) {
    let cfg = dir.join("config.toml");
    write(&cfg, config);
    let out_dir = dir.join("out");
    if out_dir.exists() {
        std::fs::remove_dir_all(&out_dir).unwrap();
    }
    let out = run_generate(&cfg, &out_dir, &[]);
    let ok = out.status.success();
    if !ok {
        assert!(!out_dir.join("manifest.json").exists(), "a failed run must not leave a manifest");
        let frames = std::fs::read_dir(&out_dir).map(|d| d.count()).unwrap_or(0);
        assert_eq!(frames, 0, "a run that fails validation writes no frames");
    }
    (ok, stderr(&out))
}

fn expect_error(dir: &Path, config: &str, needles: &[&str]) {
    let (ok, err) = run(dir, config);
    assert!(!ok, "expected failure, stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "error should mention {n:?}:\n{err}");
    }
}

#[test]
fn malformed_config_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("config.toml");
    expect_error(
        dir.path(),
        r#"
        [sequences
        per_scene = 1
        "#,
        &[cfg.to_str().unwrap(), "parsing config"],
    );
    expect_error(dir.path(), "sede = 3\n", &["unknown field", "sede"]);
}

#[test]
fn malformed_scene_json_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_copy(dir.path(), |_| {});
    std::fs::write(scene.join("scene.json"), "{ \"format\": \"arsynth-scene/1\", \"frames\": [ ").unwrap();
    let path = scene.join("scene.json");
    expect_error(dir.path(), &config_for(&scene, &bundled_mesh()), &[path.to_str().unwrap(), "parsing scene"]);
}

#[test]
fn missing_frame_image_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_copy(dir.path(), |s| s["frames"][1]["image"] = "frames/missing.jpg".into());
    expect_error(dir.path(), &config_for(&scene, &bundled_mesh()), &["frame 1", "missing.jpg"]);
}

#[test]
fn nan_or_non_rigid_pose_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_copy(dir.path(), |s| s["frames"][2]["world_from_camera"][0][0] = 2.0.into());
    expect_error(dir.path(), &config_for(&scene, &bundled_mesh()), &["frame 2", "world_from_camera", "not a finite rigid transform"]);
    // JSON has no NaN literal: a NaN written by a careless exporter is a parse error that names the file.
    let text = std::fs::read_to_string(scene.join("scene.json")).unwrap().replacen("2.0", "NaN", 1);
    std::fs::write(scene.join("scene.json"), text).unwrap();
    expect_error(dir.path(), &config_for(&scene, &bundled_mesh()), &["scene.json", "parsing scene"]);
}

#[test]
fn degenerate_plane_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_copy(dir.path(), |s| s["planes"][0]["extent"] = serde_json::json!([0.0, 2.0]));
    expect_error(dir.path(), &config_for(&scene, &bundled_mesh()), &["plane 0", "zero extent", "scene.json"]);
    let scene = scene_copy(dir.path(), |s| s["planes"] = serde_json::json!([]));
    expect_error(dir.path(), &config_for(&scene, &bundled_mesh()), &["no horizontal plane"]);
}

#[test]
fn mesh_without_triangles_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_copy(dir.path(), |_| {});
    let mesh = dir.path().join("empty.obj");
    write(&mesh, "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    expect_error(dir.path(), &config_for(&scene, &mesh), &["empty.obj", "no triangles"]);
    let missing = dir.path().join("nowhere.obj");
    expect_error(dir.path(), &config_for(&scene, &missing), &["nowhere.obj"]);
}

#[test]
fn unreadable_texture_is_a_warning_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_copy(dir.path(), |_| {});
    let mesh_dir = dir.path().join("mesh");
    std::fs::create_dir_all(&mesh_dir).unwrap();
    for f in ["shoe.obj", "shoe.arsynth.toml"] {
        std::fs::copy(root().join("meshes/procedural-shoe").join(f), mesh_dir.join(f)).unwrap();
    }
    write(&mesh_dir.join("shoe.mtl"), "newmtl canvas\nKd 0.5 0.5 0.5\nmap_Kd texture.png\n");
    write(&mesh_dir.join("texture.png"), "this is not a png");
    let (ok, err) = run(dir.path(), &config_for(&scene, &mesh_dir.join("shoe.obj")));
    assert!(ok, "{err}");
    assert!(err.contains("warning") && err.contains("texture.png") && err.contains("base colour"), "{err}");
    // And a texture that is not there at all.
    std::fs::remove_file(mesh_dir.join("texture.png")).unwrap();
    let (ok, err) = run(dir.path(), &config_for(&scene, &mesh_dir.join("shoe.obj")));
    assert!(ok, "{err}");
    assert!(err.contains("texture.png") && err.contains("cannot be read"), "{err}");
}

#[test]
fn output_folder_that_cannot_be_written_is_an_error_up_front() {
    let dir = tempfile::tempdir().unwrap();
    let blocker = dir.path().join("a-file");
    write(&blocker, "x");
    let cfg = dir.path().join("config.toml");
    write(&cfg, &config_text(""));
    let out = blocker.join("out");
    let r = run_generate(&cfg, &out, &[]);
    assert!(!r.status.success());
    let err = stderr(&r);
    assert!(err.contains("output folder") && err.contains("a-file"), "{err}");
}

#[test]
fn a_run_that_fails_midway_leaves_no_complete_looking_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_copy(dir.path(), |_| {});
    // A write that fails midway (as on a full disk): frame 2's labels path is a folder.
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("procedural-floor/seq000/000002.labels.json")).unwrap();
    let cfg = dir.path().join("config.toml");
    write(&cfg, &config_for(&scene, &bundled_mesh()).replace("frames = 2", "frames = 0"));
    let r = arsynth(&["generate", "--quiet", "--threads", "1", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(!r.status.success());
    let err = stderr(&r);
    assert!(err.contains("000002.labels.json") && err.contains("incomplete"), "{err}");
    assert!(!out.join("manifest.json").exists());
    // Whatever was written is whole: no partial files, and a frame with labels has all its files.
    let seq = out.join("procedural-floor/seq000");
    let mut whole = 0;
    for e in std::fs::read_dir(&seq).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.ends_with(".partial"), "{name}");
        if let Some(stem) = name.strip_suffix(".labels.json").filter(|_| !seq.join(&name).is_dir()) {
            for ext in ["rgb.jpg", "mask.png", "nocs.exr", "depth.exr"] {
                assert!(seq.join(format!("{stem}.{ext}")).exists(), "{stem}.{ext} missing beside its labels");
            }
            whole += 1;
        }
    }
    // The failure came midway: frames before it were written (and kept whole).
    assert!(whole >= 1, "no frame was written before the failing one: the test proves nothing");
}

#[test]
fn no_gpu_adapter_is_a_clear_error_with_the_install_hint() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("config.toml");
    write(
        &cfg,
        &config_text(
            r#"
        [render]
        backend = "vulkan"
        "#,
        ),
    );
    let out = dir.path().join("out");
    // A Vulkan loader that finds no driver.
    let r = std::process::Command::new(env!("CARGO_BIN_EXE_arsynth"))
        .args(["generate", "--quiet", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = stderr(&r);
    assert!(err.contains("no GPU adapter") && err.contains("mesa-vulkan-drivers"), "{err}");
    assert!(!out.join("manifest.json").exists());
}

#[test]
fn a_truncated_frame_image_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_copy(dir.path(), |_| {});
    let frame = scene.join("frames/000001.jpg");
    let bytes = std::fs::read(&frame).unwrap();
    std::fs::write(&frame, &bytes[..bytes.len() / 2]).unwrap();
    let (ok, err) = run(dir.path(), &config_for(&scene, &bundled_mesh()));
    assert!(!ok);
    assert!(err.contains("000001.jpg") && err.contains("truncated") && err.contains("frame 1"), "{err}");
}
