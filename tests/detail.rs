//! Levels of detail (`render.lod_max_error_px`) seen as a user sees them: the same config
//! drawn in full and at the default level of detail gives the same labels, masks that differ
//! only along the silhouette, NOCS and depth that agree with the labels, a dataset `check`
//! passes, and far fewer triangles drawn.

mod common;

use common::*;
use std::path::Path;

fn config(lod: &str) -> String {
    config_text(&format!(
        r#"
        seed = 5
        [sequences]
        per_scene = 1
        frames = 12
        stride = 2
        objects = [3, 3]
        [render]
        {lod}
        "#
    ))
}

/// Whether pixel `i` of `mask` has a 4-neighbour with another value (it lies on an edge).
fn on_an_edge(mask: &[u16], width: usize, i: usize) -> bool {
    let (x, y) = (i % width, i / width);
    let height = mask.len() / width;
    let mut neighbours = Vec::new();
    if x > 0 {
        neighbours.push(i - 1);
    }
    if x + 1 < width {
        neighbours.push(i + 1);
    }
    if y > 0 {
        neighbours.push(i - width);
    }
    if y + 1 < height {
        neighbours.push(i + width);
    }
    neighbours.into_iter().any(|n| mask[n] != mask[i])
}

#[test]
fn levels_of_detail_change_only_the_silhouette_edge_and_keep_the_labels() {
    let dir = tempfile::tempdir().unwrap();
    let (full, lod) = (dir.path().join("full"), dir.path().join("lod"));
    generate(&dir.path().join("a"), &config("lod_max_error_px = 0"), &full, &[]);
    // The default level of detail (the key left out).
    generate(&dir.path().join("b"), &config(""), &lod, &[]);
    let (a, b) = (frames(&full), frames(&lod));
    assert_eq!(a.len(), b.len());
    let (mut pixels, mut flipped, mut differing_frames) = (0usize, 0usize, 0usize);
    for (fa, fb) in a.iter().zip(&b) {
        // Labels come from the full mesh's box and the plan, not from what was drawn.
        for key in ["camera", "image"] {
            assert_eq!(fa.labels[key], fb.labels[key]);
        }
        let (oa, ob) = (fa.labels["objects"].as_array().unwrap(), fb.labels["objects"].as_array().unwrap());
        assert_eq!(oa.len(), ob.len());
        for (x, y) in oa.iter().zip(ob) {
            for key in [
                "id",
                "keypoints_2d",
                "keypoints_3d",
                "rotation",
                "translation",
                "world_translation",
                "world_rotation",
                "scale",
                "bbox_projected",
            ] {
                assert_eq!(x[key], y[key], "{key}");
            }
        }
        pixels += fa.mask.iter().filter(|&&m| m != 0).count();
        let changed: Vec<usize> = (0..fa.mask.len()).filter(|&i| fa.mask[i] != fb.mask[i]).collect();
        differing_frames += !changed.is_empty() as usize;
        for &i in &changed {
            // Within a pixel of the full mesh's silhouette (or of where two objects meet).
            assert!(on_an_edge(&fa.mask, fa.width, i), "{}: pixel {i} changed away from the silhouette", fa.dir.display());
        }
        flipped += changed.len();
    }
    assert!(differing_frames > 0, "the level of detail changed nothing: it was not used");
    let share = flipped as f64 / pixels as f64;
    assert!(share < 0.005, "{flipped} of {pixels} mask pixels changed ({share:.4})");
    // NOCS and depth of what was drawn agree with the labels (an independent re-projection).
    check_nocs_and_depth(&lod);
    let out = arsynth(&["check", lod.to_str().unwrap()]);
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("no self-consistency violations"), "{}", stderr(&out));
}

#[test]
fn bench_reports_fewer_triangles_drawn_with_levels_of_detail() {
    let drawn = |extra: &[&str]| {
        let mut args = vec!["bench", "--frames", "4", "--objects", "3"];
        args.extend_from_slice(extra);
        let out = arsynth(&args);
        assert_ok(&out);
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let full: f64 = text.split("triangles per shoe: ").nth(1).unwrap().split_whitespace().next().unwrap().parse().unwrap();
        let drawn: f64 = text.split("drawn: ").nth(1).unwrap().split_whitespace().next().unwrap().parse().unwrap();
        (full, drawn)
    };
    let (full, at_default) = drawn(&[]);
    assert!(at_default < full / 2.0, "{at_default} of {full} triangles drawn at the default level of detail");
    let dir = tempfile::tempdir().unwrap();
    let off = dir.path().join("off.toml");
    write(
        &off,
        r#"
        [render]
        lod_max_error_px = 0
        "#,
    );
    let (_, in_full) = drawn(&["--config", off.to_str().unwrap()]);
    assert_eq!(in_full, full, "lod_max_error_px = 0 draws every triangle");
}

#[test]
fn a_bad_lod_setting_is_refused_before_the_run() {
    let dir = tempfile::tempdir().unwrap();
    for bad in ["-1", "nan", "9"] {
        let cfg = dir.path().join("config.toml");
        write(&cfg, &config(&format!("lod_max_error_px = {bad}")));
        let out = run_generate(&cfg, &dir.path().join("out"), &[]);
        assert!(!out.status.success(), "lod_max_error_px = {bad} accepted");
        assert!(stderr(&out).contains("render.lod_max_error_px"), "{}", stderr(&out));
        assert!(!Path::new(&dir.path().join("out").join("manifest.json")).exists());
    }
}

#[test]
fn inspect_lists_each_meshes_simplified_copies_with_their_errors() {
    let dir = tempfile::tempdir().unwrap();
    let shoe = root().join("meshes/procedural-shoe/shoe.obj");
    let out = arsynth(&["inspect", "--out", dir.path().to_str().unwrap(), shoe.to_str().unwrap()]);
    assert_ok(&out);
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let line = text.lines().find(|l| l.trim_start().starts_with("detail")).expect("a detail line");
    let copies: Vec<(u64, f64)> = line
        .split(": ")
        .nth(1)
        .unwrap()
        .split(", ")
        .map(|c| {
            let (triangles, error) = c.split_once(" (").unwrap();
            (triangles.parse().unwrap(), error.trim_end_matches(" mm)").parse().unwrap())
        })
        .collect();
    assert!(copies.len() >= 3, "{line}");
    assert!(copies.windows(2).all(|w| w[1].0 < w[0].0 && w[1].1 >= w[0].1), "fewer triangles, larger errors: {line}");
    assert!(copies[0].0 < 23520 && copies.last().unwrap().0 >= 256, "{line}");
}
