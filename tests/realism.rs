//! Issue 5's guarantees, end to end: the shadow catcher darkens plane pixels only, with
//! every light and effect off the background is untouched byte for byte, and realism
//! changes RGB only: every label file is the same with it on or off.

mod common;
use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};

const SCENE: &str = "scenes/procedural-floor";

fn scene_json() -> Value {
    serde_json::from_str(&std::fs::read_to_string(root().join(SCENE).join("scene.json")).unwrap()).unwrap()
}

/// The background frame a labelled frame was rendered over, decoded as generate decodes it.
fn background(scene: &Value, labels: &Value) -> Vec<u8> {
    let i = labels["frame"]["scene_frame"].as_u64().unwrap() as usize;
    let path = root().join(SCENE).join(scene["frames"][i]["image"].as_str().unwrap());
    image::open(path).unwrap().to_rgb8().into_raw()
}

fn rgb(frame: &FrameData) -> Vec<u8> {
    image::open(frame.dir.join(frame.labels["image"]["file"].as_str().unwrap())).unwrap().to_rgb8().into_raw()
}

/// Pixels no object reaches: not in the mask and farther than `margin` pixels from it.
fn far_from_objects(frame: &FrameData, margin: usize) -> Vec<bool> {
    let (w, h) = (frame.width, frame.height);
    let mut far = vec![true; w * h];
    for y in 0..h {
        for x in 0..w {
            if frame.mask[y * w + x] != 0 {
                for yy in y.saturating_sub(margin)..(y + margin + 1).min(h) {
                    for xx in x.saturating_sub(margin)..(x + margin + 1).min(w) {
                        far[yy * w + xx] = false;
                    }
                }
            }
        }
    }
    far
}

/// Does the ray through pixel centre (u, v) hit the floor plane inside its boundary?
/// Written here from scene.json and the labelled camera, independently of the crate.
fn hits_plane(scene: &Value, labels: &Value, u: f64, v: f64) -> bool {
    let [fx, fy, cx, cy] = intrinsics(labels);
    let wfc = &labels["camera"]["world_from_camera"];
    let m = |r: usize, c: usize| f(&wfc[r][c]);
    let d_cam = [(u - cx) / fx, -(v - cy) / fy, -1.0];
    let d = [0, 1, 2].map(|r| m(r, 0) * d_cam[0] + m(r, 1) * d_cam[1] + m(r, 2) * d_cam[2]);
    let o = [m(0, 3), m(1, 3), m(2, 3)];
    let plane = &scene["planes"][0];
    let p = |r: usize, c: usize| f(&plane["world_from_plane"][r][c]);
    // Into the plane's frame (rigid: transpose the rotation).
    let to_plane = |x: [f64; 3], point: bool| -> [f64; 3] {
        let q = if point { [x[0] - p(0, 3), x[1] - p(1, 3), x[2] - p(2, 3)] } else { x };
        [0, 1, 2].map(|c| p(0, c) * q[0] + p(1, c) * q[1] + p(2, c) * q[2])
    };
    let (ol, dl) = (to_plane(o, true), to_plane(d, false));
    if dl[1].abs() < 1e-12 {
        return false;
    }
    let t = -ol[1] / dl[1];
    if t <= 0.0 {
        return false;
    }
    let (x, z) = (ol[0] + t * dl[0], ol[2] + t * dl[2]);
    let poly: Vec<[f64; 2]> = plane["boundary"].as_array().unwrap().iter().map(|q| [f(&q[0]), f(&q[1])]).collect();
    let mut inside = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > z) != (b[1] > z) && x < (b[0] - a[0]) * (z - a[1]) / (b[1] - a[1]) + a[0] {
            inside = !inside;
        }
        j = i;
    }
    inside
}

fn run(dir: &Path, name: &str, extra: &str) -> (PathBuf, Vec<FrameData>) {
    let out = dir.join(name);
    let cfg = config_text(&format!(
        r#"
            seed = 21
            [sequences]
            per_scene = 1
            frames = 4
            objects = [3, 3]
            [output]
            rgb_format = "png"
            {extra}
            "#
    ));
    generate(dir, &cfg, &out, &[]);
    let f = frames(&out);
    (out, f)
}

#[test]
fn the_shadow_catcher_darkens_plane_pixels_only() {
    let dir = tempfile::tempdir().unwrap();
    let (_, frames) = run(
        dir.path(),
        "shadows",
        r#"
        [camera]
        enabled = false
        "#,
    );
    let scene = scene_json();
    let mut darkened = 0usize;
    for frame in &frames {
        let (bg, img) = (background(&scene, &frame.labels), rgb(frame));
        let far = far_from_objects(frame, 1);
        let mut off_plane = Vec::new();
        for (i, &is_far) in far.iter().enumerate() {
            if !is_far || img[i * 3..i * 3 + 3] == bg[i * 3..i * 3 + 3] {
                continue;
            }
            let (x, y) = (i % frame.width, i / frame.width);
            for c in 0..3 {
                assert!(
                    img[i * 3 + c] <= bg[i * 3 + c].saturating_add(1),
                    "({x}, {y}) got brighter: {:?} vs {:?}",
                    &img[i * 3..i * 3 + 3],
                    &bg[i * 3..i * 3 + 3]
                );
            }
            darkened += 1;
            if !hits_plane(&scene, &frame.labels, x as f64 + 0.5, y as f64 + 0.5) {
                off_plane.push((x, y));
            }
        }
        // A pixel centre within float rounding of the boundary may go either way.
        assert!(off_plane.len() <= 2, "pixels changed off the plane: {:?}", &off_plane[..off_plane.len().min(10)]);
    }
    assert!(darkened > 1000, "shadows and contact occlusion darken the floor around the shoes ({darkened} pixels)");
}

#[test]
fn with_every_light_and_effect_off_the_background_is_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let off = r#"
        [lighting.shadows]
        enabled = false
        [lighting.contact_shadow]
        enabled = false
        [camera]
        enabled = false
        "#;
    let (_, frames) = run(dir.path(), "off", off);
    let scene = scene_json();
    for frame in &frames {
        let (bg, img) = (background(&scene, &frame.labels), rgb(frame));
        let far = far_from_objects(frame, 1);
        let changed = far.iter().enumerate().filter(|(i, f)| **f && img[i * 3..i * 3 + 3] != bg[i * 3..i * 3 + 3]).count();
        assert_eq!(changed, 0, "background pixels away from the objects changed");
    }
    // Camera effects alone reach no farther than their blur: beyond it, still untouched.
    let (_, frames) = run(
        dir.path(),
        "camera",
        r#"
        [lighting.shadows]
        enabled = false
        [lighting.contact_shadow]
        enabled = false
        "#,
    );
    for frame in &frames {
        let (bg, img) = (background(&scene, &frame.labels), rgb(frame));
        let far = far_from_objects(frame, 25);
        let changed = far.iter().enumerate().filter(|(i, f)| **f && img[i * 3..i * 3 + 3] != bg[i * 3..i * 3 + 3]).count();
        assert_eq!(changed, 0, "camera effects changed background pixels far from the objects");
    }
}

#[test]
fn realism_changes_rgb_only() {
    let dir = tempfile::tempdir().unwrap();
    let (on, _) = run(dir.path(), "on", "");
    let off = r#"
        [lighting]
        use_environment = false
        use_estimate_sh = false
        [lighting.shadows]
        enabled = false
        [lighting.contact_shadow]
        enabled = false
        [camera]
        enabled = false
        [materials]
        tint = 0.0
        roughness_scale = [1.0, 1.0]
        specular_scale = [1.0, 1.0]
        "#;
    let (plain, _) = run(dir.path(), "plain", off);
    let list = |d: &Path| -> Vec<PathBuf> { dataset_files(d).into_iter().map(|p| p.strip_prefix(d).unwrap().to_path_buf()).collect() };
    let files = list(&on);
    assert_eq!(files, list(&plain));
    let (mut same, mut differ) = (0, 0);
    // The dataset-wide files hold the RGB's hashes and the config: not frame products.
    for f in files.iter().filter(|f| !["manifest.json", "BLAKE3SUMS"].contains(&f.to_string_lossy().as_ref())) {
        let (a, b) = (std::fs::read(on.join(f)).unwrap(), std::fs::read(plain.join(f)).unwrap());
        if f.to_string_lossy().contains(".rgb.") {
            assert!(a != b, "{}: realism changes the image", f.display());
            differ += 1;
        } else {
            assert!(a == b, "{}: realism must not change labels, masks, NOCS or depth", f.display());
            same += 1;
        }
    }
    assert_eq!((differ, same), (4, 16));
}

#[test]
#[ignore = "needs ../shared"]
fn an_hdri_lights_the_scene_and_its_negative_values_are_reported() {
    let shared = shared();
    let dir = tempfile::tempdir().unwrap();
    let hdri = shared.join("assets/hdri/studio.exr");
    let (out, frames) = run(
        dir.path(),
        "hdri",
        &format!(
            r#"
        [lighting]
        environment = "{}"
        "#,
            hdri.display()
        ),
    );
    assert_eq!(frames.len(), 4);
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(manifest.contains("studio.exr") && manifest.contains("clamped to 0"), "the clamping is said in the manifest's warnings");
    // A missing environment is an error before anything renders.
    let cfg = dir.path().join("bad.toml");
    write(
        &cfg,
        &config_text(
            r#"
        [lighting]
        environment = "/nonexistent/env.exr"
        "#,
        ),
    );
    let r = run_generate(&cfg, &dir.path().join("bad"), &[]);
    assert!(!r.status.success());
    assert!(stderr(&r).contains("/nonexistent/env.exr"), "{}", stderr(&r));
}

/// The objects reach the RGB through both backends: their MSAA coverage is resolved by a compute
/// pass on Vulkan and by the render pass on GL (`render/passes/coverage.rs`); either way the
/// inside of every silhouette shows the object, not the background.
#[test]
fn both_backends_draw_the_objects_into_the_rgb() {
    let dir = tempfile::tempdir().unwrap();
    let scene = scene_json();
    let off = r#"
        [lighting.shadows]
        enabled = false
        [lighting.contact_shadow]
        enabled = false
        [camera]
        enabled = false
        "#;
    for backend in ["vulkan", "gl"] {
        let (_, frames) = run(
            dir.path(),
            backend,
            &format!(
                r#"
            {off}
            [render]
            backend = "{backend}"
            "#
            ),
        );
        let (mut inside, mut drawn) = (0usize, 0usize);
        for frame in &frames {
            let (bg, img) = (background(&scene, &frame.labels), rgb(frame));
            let (w, h) = (frame.width, frame.height);
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    let i = y * w + x;
                    // Pixels whose neighbours are the same object: fully covered.
                    if frame.mask[i] == 0 || [i - 1, i + 1, i - w, i + w].iter().any(|&n| frame.mask[n] != frame.mask[i]) {
                        continue;
                    }
                    inside += 1;
                    drawn += (img[i * 3..i * 3 + 3] != bg[i * 3..i * 3 + 3]) as usize;
                }
            }
        }
        assert!(inside > 1000, "{backend}: {inside} inside pixels");
        assert!(drawn as f64 > 0.95 * inside as f64, "{backend}: only {drawn} of {inside} object pixels differ from the background");
    }
}
