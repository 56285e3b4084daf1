//! Labels checked against independent computations on a dataset made by the CLI:
//! box re-projection, mask inside the projected hull, NOCS re-projection, depth vs NOCS,
//! mask statistics, id stability, visibility of isolated objects.

mod common;
use common::*;
use std::path::PathBuf;
use std::sync::OnceLock;

/// One dataset shared by the tests of this file (generated once).
fn dataset() -> &'static (tempfile::TempDir, PathBuf) {
    static DATA: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    DATA.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let cfg = config_text(
            r#"
            seed = 7
            [sequences]
            per_scene = 2
            frames = 6
            objects = [2, 4]
            [placement]
            target_region = 1.0
            min_visible_fraction = 0.3
            "#,
        );
        generate(dir.path(), &cfg, &out, &[]);
        (dir, out)
    })
}

#[test]
fn dataset_has_frames_objects_and_manifest() {
    let (_, out) = dataset();
    let frames = frames(out);
    assert_eq!(frames.len(), 12);
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["counts"]["frames"], 12);
    assert!(manifest["adapter"]["name"].as_str().unwrap().len() > 2);
    assert_eq!(manifest["seed"], 7);
    let labelled: usize = frames.iter().map(|fr| fr.labels["objects"].as_array().unwrap().len()).sum();
    assert_eq!(manifest["counts"]["objects"].as_u64().unwrap() as usize, labelled);
    assert!(labelled >= 12, "expected objects in most frames, got {labelled}");
}

#[test]
fn keypoints_match_reprojection_of_the_labelled_box() {
    let (_, out) = dataset();
    let mut checked = 0;
    for fr in frames(out) {
        let k = intrinsics(&fr.labels);
        let (w, h) = (fr.width as f64, fr.height as f64);
        for obj in fr.labels["objects"].as_array().unwrap() {
            let kp3 = box_keypoints(obj);
            for (i, p) in kp3.iter().enumerate() {
                let uv = project(k, *p);
                let l2 = &obj["keypoints_2d"][i];
                assert!((uv[0] - f(&l2[0])).abs() < 1e-4 && (uv[1] - f(&l2[1])).abs() < 1e-4, "keypoint {i}: {uv:?} vs {l2}");
                let l3 = vec3(&obj["keypoints_3d"][i]);
                assert!((0..3).all(|c| (l3[c] - p[c]).abs() < 1e-9));
                let n = &obj["keypoints_normalized"][i];
                assert!((f(&n[0]) - uv[0] / w).abs() < 1e-9 && (f(&n[1]) - uv[1] / h).abs() < 1e-9);
                assert!((f(&n[2]) + p[2]).abs() < 1e-9, "normalized depth is −Z");
                checked += 1;
            }
            // The world box seen through world_from_camera is the camera box.
            let m = &fr.labels["camera"]["world_from_camera"];
            let rw = mat3(&obj["world_rotation"]);
            let tw = vec3(&obj["world_translation"]);
            let rc = mat3(&obj["rotation"]);
            let tc = vec3(&obj["translation"]);
            let wfc =
                [[f(&m[0][0]), f(&m[0][1]), f(&m[0][2])], [f(&m[1][0]), f(&m[1][1]), f(&m[1][2])], [f(&m[2][0]), f(&m[2][1]), f(&m[2][2])]];
            let t = [f(&m[0][3]), f(&m[1][3]), f(&m[2][3])];
            let tw2 = mul(&wfc, tc);
            assert!((0..3).all(|c| (tw2[c] + t[c] - tw[c]).abs() < 1e-9));
            for c in 0..3 {
                let col = mul(&wfc, [rc[0][c], rc[1][c], rc[2][c]]);
                assert!((0..3).all(|r| (col[r] - rw[r][c]).abs() < 1e-9));
            }
            // Upright: the box's up axis is the world's up.
            assert!((rw[1][1] - 1.0).abs() < 1e-9, "box y axis must be world +y: {rw:?}");
        }
    }
    assert!(checked > 0);
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Andrew's monotone chain, counter-clockwise.
fn hull(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut lower: Vec<[f64; 2]> = Vec::new();
    for p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], *p) <= 0.0 {
            lower.pop();
        }
        lower.push(*p);
    }
    let mut upper: Vec<[f64; 2]> = Vec::new();
    for p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], *p) <= 0.0 {
            upper.pop();
        }
        upper.push(*p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

#[test]
fn every_mask_pixel_lies_inside_its_projected_box_hull() {
    let (_, out) = dataset();
    let mut pixels = 0;
    for fr in frames(out) {
        let k = intrinsics(&fr.labels);
        for obj in fr.labels["objects"].as_array().unwrap() {
            let id = obj["id"].as_u64().unwrap() as u16;
            let kp = box_keypoints(obj);
            if kp.iter().any(|p| p[2] >= 0.0) {
                continue; // a vertex behind the camera has no finite projection
            }
            let h = hull(kp[1..].iter().map(|p| project(k, *p)).collect());
            for (i, &m) in fr.mask.iter().enumerate() {
                if m != id {
                    continue;
                }
                let c = [(i % fr.width) as f64 + 0.5, (i / fr.width) as f64 + 0.5];
                let inside = (0..h.len()).all(|j| cross(h[j], h[(j + 1) % h.len()], c) >= -1e-9);
                assert!(inside, "object {id}: mask pixel centre {c:?} outside its projected box in {}", fr.dir.display());
                pixels += 1;
            }
        }
    }
    assert!(pixels > 1000);
}

#[test]
fn nocs_reprojects_onto_its_own_pixel_and_matches_depth() {
    let (_, out) = dataset();
    check_nocs_and_depth(out);
}

#[test]
fn mask_statistics_match_the_labels() {
    let (_, out) = dataset();
    let (mut truncated_seen, mut whole_seen) = (0, 0);
    for fr in frames(out) {
        let objects = fr.labels["objects"].as_array().unwrap();
        let ids: Vec<u64> = objects.iter().map(|o| o["id"].as_u64().unwrap()).collect();
        for &m in &fr.mask {
            assert!(m == 0 || ids.contains(&(m as u64)), "mask value {m} has no label");
        }
        for obj in objects {
            let id = obj["id"].as_u64().unwrap() as u16;
            let mut n = 0u64;
            let (mut u0, mut v0, mut u1, mut v1) = (usize::MAX, usize::MAX, 0, 0);
            for (i, &m) in fr.mask.iter().enumerate() {
                if m == id {
                    n += 1;
                    let (x, y) = (i % fr.width, i / fr.width);
                    u0 = u0.min(x);
                    v0 = v0.min(y);
                    u1 = u1.max(x + 1);
                    v1 = v1.max(y + 1);
                }
            }
            assert_eq!(obj["pixels"].as_u64().unwrap(), n);
            if n > 0 {
                let b = &obj["bbox_mask"];
                assert_eq!([f(&b[0]), f(&b[1]), f(&b[2]), f(&b[3])], [u0 as f64, v0 as f64, u1 as f64, v1 as f64]);
            }
            let vis = f(&obj["visibility"]);
            assert!((0.0..=1.0).contains(&vis));
            // The projected box: the bounds of the 8 vertices, projected here from R, t, scale.
            let bp = &obj["bbox_projected"];
            let kp: Vec<[f64; 2]> = box_keypoints(obj)[1..].iter().map(|p| project(intrinsics(&fr.labels), *p)).collect();
            let lo = |a: usize| kp.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min);
            let hi = |a: usize| kp.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max);
            let want = [lo(0), lo(1), hi(0), hi(1)];
            for (i, w) in want.iter().enumerate() {
                assert!((f(&bp[i]) - w).abs() < 1e-6, "bbox_projected[{i}] {} but the vertices project to {w}", f(&bp[i]));
            }
            assert!(obj["mesh"].as_str().unwrap() == "shoe" && obj["category"] == "shoe");
            // Truncation: a mask touching the border means truncated; a projected box wholly
            // inside the image means not.
            let (w, h) = (fr.width as f64, fr.height as f64);
            let truncated = obj["truncated"].as_bool().unwrap();
            if truncated {
                truncated_seen += 1;
            } else {
                whole_seen += 1;
            }
            if n > 0 && (u0 == 0 || v0 == 0 || u1 == fr.width || v1 == fr.height) {
                assert!(truncated, "object {id} touches the border but is not marked truncated");
            }
            if f(&bp[0]) >= 0.0 && f(&bp[1]) >= 0.0 && f(&bp[2]) <= w && f(&bp[3]) <= h {
                assert!(!truncated, "object {id} lies inside the image but is marked truncated");
            }
        }
    }
    assert!(truncated_seen > 0 && whole_seen > 0, "the dataset should hold truncated ({truncated_seen}) and whole ({whole_seen}) objects");
}

#[test]
fn objects_keep_their_id_and_world_pose_through_a_sequence() {
    let (_, out) = dataset();
    let mut poses: std::collections::HashMap<(PathBuf, u64), (serde_json::Value, serde_json::Value, usize)> = Default::default();
    for fr in frames(out) {
        for obj in fr.labels["objects"].as_array().unwrap() {
            let key = (fr.dir.clone(), obj["id"].as_u64().unwrap());
            let pose = (obj["world_rotation"].clone(), obj["world_translation"].clone());
            let prev = poses.entry(key).or_insert_with(|| (pose.0.clone(), pose.1.clone(), 0));
            assert_eq!((&prev.0, &prev.1), (&pose.0, &pose.1), "object moved within its sequence");
            prev.2 += 1;
        }
    }
    // Ids recur: each object is labelled in several frames of its sequence (so the pose
    // compared above really was compared).
    let recurring = poses.values().filter(|p| p.2 > 1).count();
    assert!(
        recurring * 10 >= poses.len() * 9 && recurring > 0,
        "only {recurring} of {} objects appear in more than one frame",
        poses.len()
    );
}

#[test]
fn an_isolated_object_is_fully_visible() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config_text(
        r#"
        seed = 3
        [sequences]
        per_scene = 3
        frames = 3
        objects = [1, 1]
        "#,
    );
    generate(dir.path(), &cfg, &out, &[]);
    let mut n = 0;
    for fr in frames(&out) {
        for obj in fr.labels["objects"].as_array().unwrap() {
            assert_eq!(f(&obj["visibility"]), 1.0, "a lone object cannot be occluded");
            n += 1;
        }
    }
    assert!(n >= 6);
}

#[test]
fn without_msaa_labels_are_the_same_and_colour_is_unblended() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    // PNG, camera effects and every shadow off: a pixel no object covers is the scene's own
    // frame, byte for byte.
    let cfg = r#"
        seed = 5
        [sequences]
        per_scene = 1
        frames = 3
        objects = [2, 2]
        [output]
        rgb_format = "png"
        [camera]
        enabled = false
        [lighting.shadows]
        enabled = false
        [lighting.contact_shadow]
        enabled = false
        "#;
    generate(&dir.path().join("4"), &config_text(cfg), &a, &[]);
    generate(&dir.path().join("1"), &config_text(&cfg.replace("[output]", "[render]\n        msaa = 1\n        [output]")), &b, &[]);
    let (fa, fb) = (frames(&a), frames(&b));
    assert_eq!(fa.len(), fb.len());
    let scene = json(&root().join("scenes/procedural-floor/scene.json"));
    // Per dataset: pixels outside the mask that are not the background, and how far from the
    // mask the farthest of them is (pixels).
    let blended = |fr: &FrameData| {
        let frame = fr.labels["frame"]["scene_frame"].as_u64().unwrap() as usize;
        let bg =
            image::open(root().join("scenes/procedural-floor").join(scene["frames"][frame]["image"].as_str().unwrap())).unwrap().to_rgb8();
        let rgb = image::open(fr.dir.join(fr.labels["image"]["file"].as_str().unwrap())).unwrap().to_rgb8();
        let (w, h) = (fr.width, fr.height);
        let near_mask = |x: usize, y: usize| {
            (y.saturating_sub(1)..(y + 2).min(h)).any(|yy| (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| fr.mask[yy * w + xx] != 0))
        };
        let (mut off, mut far) = (0, 0);
        for y in 0..h {
            for x in 0..w {
                if fr.mask[y * w + x] == 0 && rgb.get_pixel(x as u32, y as u32) != bg.get_pixel(x as u32, y as u32) {
                    off += 1;
                    far += !near_mask(x, y) as usize;
                }
            }
        }
        (off, far)
    };
    let (mut edges_4, mut differ) = (0, 0);
    for (x, y) in fa.iter().zip(&fb) {
        // Labels never depend on the colour's anti-aliasing.
        assert_eq!(x.labels, y.labels);
        assert_eq!(x.mask, y.mask);
        assert_eq!(x.nocs, y.nocs);
        assert_eq!(x.depth, y.depth);
        // One sample: a pixel is the object's colour or the background, never a blend.
        let (off, _) = blended(y);
        assert_eq!(off, 0, "{}: {off} pixels outside the mask are not the background with msaa = 1", y.dir.display());
        // Four samples: edge pixels beside the mask blend, and only those.
        let (off, far) = blended(x);
        assert_eq!(far, 0, "with msaa = 4, {far} pixels away from every object differ from the background");
        edges_4 += off;
        let (ra, rb) = (
            std::fs::read(x.dir.join(x.labels["image"]["file"].as_str().unwrap())).unwrap(),
            std::fs::read(y.dir.join(y.labels["image"]["file"].as_str().unwrap())).unwrap(),
        );
        differ += (ra != rb) as usize;
    }
    assert!(edges_4 > 50, "msaa = 4 blended only {edges_4} edge pixels");
    assert_eq!(differ, fa.len(), "msaa changed no RGB");
    check_nocs_and_depth(&b);
}
