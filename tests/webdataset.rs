//! The WebDataset export read back by the `webdataset` package from PyPI
//! (`tools/webdataset/read_shards.py`): every frame one sample, every member its file byte for
//! byte, shards byte-identical across runs and thread counts; exports that are refused.

mod common;
use common::*;
use serde_json::Value;
use std::path::Path;

const PIP: &str = "pip install webdataset";

fn tars(dataset: &Path) -> Vec<(String, Vec<u8>)> {
    files_under(&dataset.join("webdataset"))
        .into_iter()
        .map(|p| (p.file_name().unwrap().to_string_lossy().into_owned(), std::fs::read(&p).unwrap()))
        .collect()
}

#[test]
#[ignore = "needs python3 with webdataset (pip install webdataset)"]
fn shards_read_by_webdataset_hold_every_frame_file_and_are_deterministic() {
    require_python("webdataset", PIP);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config_text(&format!(
        r#"
            seed = 11
            [sequences]
            per_scene = 3
            frames = 4
            stride = 4
            objects = [8, 10]
            {CROWDED}[output.webdataset]
            shard_frames = 4
            "#
    ));
    generate(dir.path(), &cfg, &out, &["--targets", "mobilepose", "--threads", "4"]);
    assert_occluded_and_truncated(&out);

    let tool = root().join("tools/webdataset/read_shards.py");
    let said: Value = serde_json::from_str(python(&tool, &[out.to_str().unwrap()]).trim()).unwrap();
    assert_eq!(said["samples"], 12);
    assert_eq!(said["members"], 12 * 8, "rgb, mask, nocs, depth, labels and three MobilePose targets per frame");
    assert_eq!(said["per_shard"], serde_json::json!({"shard-000000.tar": 4, "shard-000001.tar": 4, "shard-000002.tar": 4}));
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(manifest["webdataset"]["samples"], 12);

    // Another run of the same config, on one encoder thread: the same shards, byte for byte.
    let again = dir.path().join("again");
    generate(dir.path(), &cfg, &again, &["--targets", "mobilepose", "--threads", "1"]);
    assert!(tars(&out) == tars(&again), "shards are byte-identical across runs and thread counts");

    // export-webdataset: refused over an export unless asked, then the same bytes; a different
    // export leaves nothing of the one before.
    let dataset = out.to_str().unwrap();
    let refused = arsynth(&["export-webdataset", dataset]);
    assert!(!refused.status.success() && stderr(&refused).contains("--overwrite"), "{}", stderr(&refused));
    let before = tars(&out);
    assert_ok(&arsynth(&["export-webdataset", dataset, "--shard-frames", "4", "--overwrite"]));
    assert!(tars(&out) == before);
    assert_ok(&arsynth(&["export-webdataset", dataset, "--overwrite"]));
    let names: Vec<String> = tars(&out).into_iter().map(|(n, _)| n).collect();
    assert_eq!(names, ["shard-000000.tar"]);
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(
        manifest["webdataset"]["shards"],
        serde_json::json!(["webdataset/shard-000000.tar"]),
        "the manifest lists what the export wrote"
    );
    python(&tool, &[dataset]);
}

/// An unfinished dataset is refused; a frame that lost its labels fails the export naming the
/// file, with the earlier export untouched and nothing staged.
#[test]
fn unfinished_or_damaged_datasets_are_not_exported() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    generate(
        dir.path(),
        &config_text(
            r#"
            seed = 1
            [sequences]
            per_scene = 1
            frames = 2
            [output.webdataset]
            shard_frames = 1
            "#,
        ),
        &out,
        &[],
    );
    let before = tars(&out);
    assert_eq!(before.len(), 2);
    let zero = arsynth(&["export-webdataset", out.to_str().unwrap(), "--shard-frames", "0", "--overwrite"]);
    assert!(!zero.status.success() && stderr(&zero).contains("at least 1"), "{}", stderr(&zero));
    assert!(tars(&out) == before, "a refused export leaves the earlier one");
    let labels = files_under(&out).into_iter().find(|p| p.to_string_lossy().ends_with("000001.labels.json")).unwrap();
    assert_damaged_and_unfinished_refused(&out, "webdataset", &labels, "export-webdataset", &[]);
}
