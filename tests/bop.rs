//! The BOP export read back by an independent reader written from the BOP format document
//! (`tools/bop/read_bop.py`: poses projected with cam_K onto the labelled keypoints, masks
//! against arsynth's instance masks, counts, boxes, depth against the EXR, COCO RLE through
//! pycocotools), on crowded sequences with occlusions and objects cut by the image edge; the
//! export byte-identical across runs and thread counts; exports that are refused.

mod common;
use common::*;
use serde_json::Value;
use std::path::Path;

const PIP: &str = "pip install numpy pillow OpenEXR pycocotools";

fn bop_files(dataset: &Path) -> Vec<(String, Vec<u8>)> {
    let root = dataset.join("bop");
    files_under(&root)
        .into_iter()
        .map(|p| (p.strip_prefix(&root).unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
        .collect()
}

/// Shoes crowded on the floor hide each other; some are cut by the image edge.
fn crowded(meshes: &str) -> String {
    format!(
        r#"
        seed = 11
        [sequences]
        per_scene = 3
        frames = 4
        stride = 4
        objects = [8, 10]
        {CROWDED}[output]
        bop = true
        {meshes}
        "#
    )
}

#[test]
#[ignore = "needs ../shared and python3 with numpy, Pillow, OpenEXR and pycocotools"]
fn bop_export_read_by_an_independent_reader_matches_the_dataset() {
    require_python("numpy, PIL, OpenEXR, pycocotools", PIP);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let variants = shared().join("assets/meshes/materials-variants-shoe/MaterialsVariantsShoe.gltf");
    let meshes = format!(
        r#"

            [[meshes]]
            path = "{}"

            [[meshes]]
            path = "{}"
            "#,
        root().join("meshes/procedural-shoe/shoe.obj").display(),
        variants.display()
    );
    let cfg = config_text(&crowded(&meshes));
    generate(dir.path(), &cfg, &out, &["--threads", "4"]);
    assert_occluded_and_truncated(&out);
    let tool = root().join("tools/bop/read_bop.py");
    let said: Value = serde_json::from_str(python(&tool, &[out.to_str().unwrap()]).trim()).unwrap();
    let labelled: usize = frames(&out).iter().map(|f| f.labels["objects"].as_array().unwrap().len()).sum();
    assert_eq!(said["scenes"], 3);
    assert_eq!(said["images"], 12);
    assert_eq!(said["models"], 2, "one model per mesh");
    assert_eq!(said["instances"], labelled);
    assert_eq!(said["keypoints_checked"], labelled, "every pose checked against its keypoints");
    assert!(said["occluded"].as_u64().unwrap() > 0, "some instance is partly hidden: {said}");
    assert!(said["truncated"].as_u64().unwrap() > 0, "some silhouette reaches past the image: {said}");
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["bop"]["instances"], labelled);
    assert_eq!(manifest["bop"]["silhouette_pixels_added"], 0, "drawn alone by the frames' adapter, every mask pixel is in the silhouette");
    assert_eq!(manifest["bop"]["models"], serde_json::json!(["bop/models/obj_000001.ply", "bop/models/obj_000002.ply"]));

    // The same config on one encoder thread: the same export, byte for byte.
    let again = dir.path().join("again");
    generate(dir.path(), &cfg, &again, &["--threads", "1"]);
    let first = bop_files(&out);
    assert!(first == bop_files(&again), "the BOP export is byte-identical across runs and thread counts");

    // export-bop: refused over an export unless asked, then the same bytes.
    let dataset = out.to_str().unwrap();
    let refused = arsynth(&["export-bop", dataset]);
    assert!(!refused.status.success() && stderr(&refused).contains("--overwrite"), "{}", stderr(&refused));
    assert_ok(&arsynth(&["export-bop", dataset, "--overwrite"]));
    assert!(bop_files(&out) == first);
}

/// Prior sizes cannot be BOP (rigid poses, one model per id): refused before the run, and by
/// export-bop on a finished dataset. An unfinished dataset is refused; a frame that lost its
/// labels fails the export naming the file, the earlier export untouched and nothing staged.
#[test]
fn datasets_bop_cannot_hold_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let prior = config_text(
        r#"
        seed = 1
        [sequences]
        per_scene = 1
        frames = 2
        [placement]
        size = "prior"
        [output]
        bop = true
        "#,
    );
    write(&dir.path().join("prior.toml"), &prior);
    let early = arsynth(&[
        "generate",
        "--config",
        dir.path().join("prior.toml").to_str().unwrap(),
        "--out",
        dir.path().join("p").to_str().unwrap(),
    ]);
    assert!(!early.status.success() && stderr(&early).contains("placement.size"), "{}", stderr(&early));
    assert!(!dir.path().join("p").join("bop").exists());
    let scaled = dir.path().join("scaled");
    generate(dir.path(), &prior.replace("bop = true", "bop = false"), &scaled, &[]);
    let refused = arsynth(&["export-bop", scaled.to_str().unwrap()]);
    assert!(!refused.status.success() && stderr(&refused).contains("placement.size = \"mesh\""), "{}", stderr(&refused));
    assert!(!scaled.join("bop").exists());

    let out = dir.path().join("out");
    generate(
        dir.path(),
        &config_text(
            r#"
        seed = 1
        [sequences]
        per_scene = 1
        frames = 2
        [output]
        bop = true
        "#,
        ),
        &out,
        &[],
    );
    let before = bop_files(&out);
    assert!(
        before.iter().any(|(n, _)| n == "train_pbr/000000/mask_visib/000001_000000.png"),
        "{:?}",
        before.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    let labels = files_under(&out).into_iter().find(|p| p.to_string_lossy().ends_with("seq000/000001.labels.json")).unwrap();
    assert_damaged_and_unfinished_refused(&out, "bop", &labels, "export-bop", &[]);
}

/// PNG frames are exported as PNG (byte for byte), with a warning the manifest keeps: the BOP
/// toolkit expects JPEG in `train_pbr` unless told otherwise.
#[test]
fn png_frames_are_exported_with_a_warning() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    generate(
        dir.path(),
        &config_text(
            r#"
            seed = 1
            [sequences]
            per_scene = 1
            frames = 1
            [output]
            rgb_format = "png"
            bop = true
            "#,
        ),
        &out,
        &[],
    );
    let manifest = json(&out.join("manifest.json"));
    assert!(manifest["bop"]["warnings"].to_string().contains("rgb_ext"), "{}", manifest["bop"]);
    let frame = std::fs::read(out.join("procedural-floor/seq000/000000.rgb.png")).unwrap();
    assert!(std::fs::read(out.join("bop/train_pbr/000000/rgb/000000.png")).unwrap() == frame);
    let again = arsynth(&["export-bop", out.to_str().unwrap(), "--overwrite"]);
    assert_ok(&again);
    assert!(stderr(&again).contains("warning: the frames are png"), "{}", stderr(&again));
}
