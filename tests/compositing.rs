//! Issue 28: compositing and camera effects on the GPU (`render.compositing = "gpu"`) give
//! the CPU path's frames up to rounding, on both backends, with and without MSAA, camera
//! effects, shadows and the real objects of an imported capture; labels, masks, NOCS and
//! depth byte for byte; the same bytes whatever the thread count. The manifest says where
//! each run composited.

mod common;
use common::*;
use std::path::{Path, PathBuf};

/// `generate` of `scene_config` (a config over the bundled scene, or `[[scenes]]` of its own)
/// with `[render] compositing = …` for "gpu" and "cpu": the two datasets.
fn both(dir: &Path, name: &str, render: &str, rest: &str) -> (PathBuf, PathBuf) {
    let run = |how: &str| {
        let out = dir.join(format!("{name}-{how}"));
        let cfg = format!(
            r#"
            seed = 5
            [sequences]
            per_scene = 1
            frames = 4
            objects = [3, 3]
            [output]
            rgb_format = "png"
            [render]
            compositing = "{how}"
            {render}
            {rest}
            "#
        );
        let text = if rest.contains("[[scenes]]") { cfg } else { config_text(&cfg) };
        let sub = dir.join(format!("{name}-{how}-cfg"));
        std::fs::create_dir_all(&sub).unwrap();
        generate(&sub, &text, &out, &[]);
        out
    };
    (run("gpu"), run("cpu"))
}

/// Per channel: mean and max |a − b| over `pairs` of RGB8 images, and the share of pixels that differ.
fn rgb_difference(pairs: &[(Vec<u8>, Vec<u8>)]) -> ([f64; 3], [u8; 3], f64) {
    let (mut sum, mut max, mut n, mut differing) = ([0f64; 3], [0u8; 3], 0usize, 0usize);
    for (a, b) in pairs {
        assert_eq!(a.len(), b.len());
        for (pa, pb) in a.chunks_exact(3).zip(b.chunks_exact(3)) {
            for c in 0..3 {
                let d = pa[c].abs_diff(pb[c]);
                sum[c] += d as f64;
                max[c] = max[c].max(d);
            }
            differing += (pa != pb) as usize;
            n += 1;
        }
    }
    (sum.map(|s| s / n as f64), max, differing as f64 / n as f64)
}

/// Every file of the two datasets the same but the RGB (within rounding) and the manifest's
/// note of where it composited; the RGB per channel within 1, on average within 0.05; the
/// objects drawn over the background of `scene` (the GPU's RGB differs from it where the mask has them).
fn assert_same_up_to_rounding(gpu: &Path, cpu: &Path, scene: &Path) {
    let compositing = |d: &Path| json(&d.join("manifest.json"))["adapter"]["compositing"].as_str().unwrap().to_string();
    assert_eq!(compositing(gpu), "gpu", "{}", gpu.display());
    assert!(compositing(cpu).starts_with("cpu (render.compositing"), "{}", compositing(cpu));
    let (fg, fc) = (dataset_files(gpu), dataset_files(cpu));
    let names = |f: &[PathBuf], root: &Path| f.iter().map(|p| p.strip_prefix(root).unwrap().to_path_buf()).collect::<Vec<_>>();
    assert_eq!(names(&fg, gpu), names(&fc, cpu));
    let mut images = Vec::new();
    for (g, c) in fg.iter().zip(&fc) {
        let name = g.to_string_lossy();
        if name.ends_with(".rgb.png") {
            images.push((image::open(g).unwrap().to_rgb8().into_raw(), image::open(c).unwrap().to_rgb8().into_raw()));
        } else if name.ends_with("BLAKE3SUMS") {
            // The checksums agree but for the RGB files'.
            let not_rgb = |p: &Path| {
                std::fs::read_to_string(p).unwrap().lines().filter(|l| !l.ends_with(".rgb.png")).map(String::from).collect::<Vec<_>>()
            };
            assert_eq!(not_rgb(g), not_rgb(c));
        } else if !name.ends_with("manifest.json") {
            assert!(std::fs::read(g).unwrap() == std::fs::read(c).unwrap(), "{} differs from the CPU path's", g.display());
        }
    }
    assert!(images.len() >= 4, "{} frames compared", images.len());
    let (mean, max, share) = rgb_difference(&images);
    println!("{}: RGB against the CPU path: mean |diff| {mean:.4?}, max {max:?}, {:.3} % of pixels differ", gpu.display(), share * 100.0);
    assert!(max.iter().all(|&m| m <= 1) && mean.iter().all(|&m| m < 0.05), "mean {mean:?}, max {max:?}");
    assert_objects_drawn(gpu, scene);
}

/// Where the mask has an object, the RGB is not the scene's background photo (for nearly every
/// such pixel): the objects really were composited.
fn assert_objects_drawn(data: &Path, scene: &Path) {
    let frames_json = json(&scene.join("scene.json"))["frames"].clone();
    let (mut object_pixels, mut changed) = (0usize, 0usize);
    for fr in frames(data) {
        let image = frames_json[fr.labels["frame"]["scene_frame"].as_u64().unwrap() as usize]["image"].as_str().unwrap().to_string();
        let background = image::open(scene.join(image)).unwrap().to_rgb8().into_raw();
        let rgb = image::open(fr.dir.join(fr.labels["image"]["file"].as_str().unwrap())).unwrap().to_rgb8().into_raw();
        for (i, &id) in fr.mask.iter().enumerate() {
            if id != 0 {
                object_pixels += 1;
                changed += (rgb[i * 3..i * 3 + 3] != background[i * 3..i * 3 + 3]) as usize;
            }
        }
    }
    assert!(
        object_pixels > 1000 && changed * 10 >= object_pixels * 9,
        "{changed} of {object_pixels} object pixels differ from the background"
    );
}

#[test]
fn gpu_compositing_gives_the_cpu_paths_frames_up_to_rounding() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("effects", "", ""),
        ("one-sample", "msaa = 1", ""),
        ("gl", "backend = \"gl\"", ""),
        ("gl-one-sample", "backend = \"gl\"\nmsaa = 1", ""),
        ("no-effects", "", "[camera]\nenabled = false"),
        ("strong-effects", "", "[camera]\nshutter_s = [0.1, 0.1]\ndefocus_px = [3.0, 3.0]\nnoise = 3.0\nexposure_ev = [1.0, 1.0]"),
        ("no-shadows", "", "[lighting.shadows]\nenabled = false\n[lighting.contact_shadow]\nenabled = false"),
    ];
    let floor = root().join("scenes/procedural-floor");
    for (name, render, rest) in cases {
        let (gpu, cpu) = both(dir.path(), name, render, rest);
        assert_same_up_to_rounding(&gpu, &cpu, &floor);
    }
    // A frame whose pixel count is no multiple of 4: the packed RGB's last group is partial.
    let odd = dir.path().join("odd-floor");
    let made = arsynth(&[
        "make-assets",
        "--scene-only",
        "--size",
        "321x241",
        "--frames",
        "8",
        "--scene-dir",
        odd.to_str().unwrap(),
        "--name",
        "odd",
    ]);
    assert_ok(&made);
    let scenes = format!(
        "[[scenes]]\npath = \"{}\"\n[[meshes]]\npath = \"{}\"",
        odd.display(),
        root().join("meshes/procedural-shoe/shoe.obj").display()
    );
    let (gpu, cpu) = both(dir.path(), "odd", "", &scenes);
    assert_same_up_to_rounding(&gpu, &cpu, &odd);
}

#[test]
fn gpu_compositing_is_the_same_whatever_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_text("seed = 9\n[sequences]\nper_scene = 2\nframes = 6\n[render]\ncompositing = \"gpu\"");
    let (one, two) = (dir.path().join("one"), dir.path().join("two"));
    generate(dir.path(), &cfg, &one, &["--threads", "1"]);
    generate(dir.path(), &cfg, &two, &["--threads", "2"]);
    assert_same_dataset(&one, &two);
}

#[test]
fn gpu_compositing_keeps_the_real_objects_of_a_capture_in_front() {
    let dir = tempfile::tempdir().unwrap();
    let capture = dir.path().join("capture");
    assert_ok(&arsynth(&["make-assets", "--capture", "scannerapp", "--out", capture.to_str().unwrap(), "--frames", "12"]));
    let truth = json(&capture.join("truth.json"));
    let scene = dir.path().join("scenes/corridor");
    let export = capture.join(truth["capture"].as_str().unwrap());
    assert_ok(&arsynth(&["import-capture", export.to_str().unwrap(), "--out", scene.to_str().unwrap(), "--size", "640x480", "--quiet"]));
    let obstacles = json(&scene.join("scene.json"))["obstacles"].as_array().map_or(0, |o| o.len());
    assert!(obstacles > 0, "the imported scene has no real objects to hold out");
    let scenes = format!(
        "[[scenes]]\npath = \"{}\"\n[[meshes]]\npath = \"{}\"",
        scene.display(),
        root().join("meshes/procedural-shoe/shoe.obj").display()
    );
    let (gpu, cpu) = both(dir.path(), "capture", "", &scenes);
    assert_same_up_to_rounding(&gpu, &cpu, &scene);
}
