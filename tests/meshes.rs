//! Meshes as a user brings them: `inspect` on procedural shoes of every kind stored z-up
//! (the frame comes back from the support and the profiles), a Google Scanned Objects
//! folder, catalogs by glob, resting poses through `generate` and `check`, and bad input.

mod common;
// The procedural shoe kinds the crate's own frame tests use, compiled here too.
#[allow(dead_code)]
#[path = "../src/assets/shoe_kinds.rs"]
mod shoe_kinds;
use common::*;
use glam::DVec3;
use serde_json::Value;
use shoe_kinds::{obj_text, ShoeKind};
use std::path::Path;

/// Stores a kind the way GSO scans are: z up, toe toward −y.
fn z_up(kind: ShoeKind) -> String {
    obj_text(kind, |p| DVec3::new(p.x, -p.z, p.y))
}

fn stdout(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The `up` and `front` lines `inspect` printed for `mesh`.
fn frame_lines(text: &str, mesh: &Path) -> (String, String) {
    let block = text.split(&format!("{} (id", mesh.display())).nth(1).unwrap_or_else(|| panic!("{} not reported:\n{text}", mesh.display()));
    let line = |key: &str| block.lines().find(|l| l.trim_start().starts_with(key)).unwrap().trim().to_string();
    (line("up "), line("front "))
}

#[test]
fn inspect_finds_every_kinds_frame_and_draws_it() {
    let dir = tempfile::tempdir().unwrap();
    let mut args = vec!["inspect".to_string(), "--out".into(), dir.path().join("pictures").display().to_string()];
    for kind in ShoeKind::ALL {
        let path = dir.path().join(format!("{kind:?}.obj"));
        write(&path, &z_up(kind));
        args.push(path.display().to_string());
    }
    // The same boot in a GSO model folder: up comes from the layout.
    let gso = dir.path().join("gso/Tall_Boot/meshes/model.obj");
    write(&gso, &z_up(ShoeKind::TallBoot));
    write(&dir.path().join("gso/Tall_Boot/metadata.pbtxt"), "name: \"Tall_Boot\"\n");
    args.push(gso.display().to_string());
    let out = arsynth(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_ok(&out);
    let text = stdout(&out);
    for kind in ShoeKind::ALL {
        let (up, front) = frame_lines(&text, &dir.path().join(format!("{kind:?}.obj")));
        assert!(up.starts_with("up     +z  from guess (support"), "{kind:?}: {up}");
        assert!(front.starts_with("front  -y  from guess"), "{kind:?}: {front}");
        let picture = image::open(dir.path().join(format!("pictures/{kind:?}.inspect.png"))).unwrap();
        assert_eq!((picture.width(), picture.height()), (1080, 20 + 360), "three titled views");
    }
    let (up, _) = frame_lines(&text, &gso);
    assert!(up.contains("+z  from Google Scanned Objects model"), "{up}");
    assert!(dir.path().join("pictures/Tall_Boot.inspect.png").is_file(), "the GSO folder names the mesh");
}

#[test]
fn a_catalog_glob_loads_every_match_and_the_manifest_lists_those_used() {
    let dir = tempfile::tempdir().unwrap();
    for kind in ShoeKind::ALL {
        write(&dir.path().join(format!("gso/{kind:?}/meshes/model.obj")), &z_up(kind));
        write(&dir.path().join(format!("gso/{kind:?}/model.config")), "<model/>\n");
    }
    let config = config_text(&format!(
        r#"
            seed = 3
            [sequences]
            per_scene = 2
            frames = 2
            objects = [1, 1]
            [[meshes]]
            path = "{}/gso/*/meshes/model.obj"
            category = "shoe"
            weight = 2.0
            "#,
        dir.path().display()
    ));
    let out = dir.path().join("out");
    generate(dir.path(), &config, &out, &[]);
    let manifest: Value = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["counts"]["catalog_meshes"], 6);
    let listed: Vec<&str> = manifest["meshes"].as_array().unwrap().iter().map(|m| m["id"].as_str().unwrap()).collect();
    let placed: std::collections::BTreeSet<&str> = manifest["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|s| s["objects"].as_array().unwrap().iter().map(|o| o["mesh"].as_str().unwrap()))
        .collect();
    assert_eq!(listed.iter().copied().collect::<std::collections::BTreeSet<_>>(), placed, "the manifest lists exactly the meshes used");
    for m in manifest["meshes"].as_array().unwrap() {
        assert_eq!(m["canonical_frame"]["up_from"], "Google Scanned Objects model (z-up, sole on z = 0)");
    }
}

#[test]
fn half_the_shoes_resting_pass_check_and_lie_off_their_soles() {
    let dir = tempfile::tempdir().unwrap();
    let config = config_text(
        r#"
            seed = 11
            [sequences]
            per_scene = 4
            frames = 3
            objects = [2, 3]
            [placement]
            poses = { upright = 0.5, resting = 0.5 }
            "#,
    );
    let out = dir.path().join("out");
    generate(dir.path(), &config, &out, &[]);
    let check = arsynth(&["check", out.to_str().unwrap()]);
    assert_ok(&check);
    assert!(stdout(&check).contains("no self-consistency violations"), "{}", stdout(&check));
    // Tilted: the box's up (its rotation's y column, camera frame) leaves the plane normal.
    let (mut tilted, mut all) = (0, 0);
    for frame in frames(&out) {
        let normal = vec3(&frame.labels["plane"]["normal"]);
        for o in frame.labels["objects"].as_array().unwrap() {
            let r = mat3(&o["rotation"]);
            let up = [r[0][1], r[1][1], r[2][1]];
            all += 1;
            let off = up.iter().zip(normal).map(|(a, b)| a * b).sum::<f64>() < 0.95;
            tilted += usize::from(off);
            // A tilted box is flagged, so the plane is not taken for its bottom face.
            assert!(!off || o["resting"] == true, "tilted but not flagged resting: {o}");
            assert!(o["resting"] == true || o.get("resting").is_none(), "written only when true: {o}");
        }
    }
    assert!(tilted > 0 && tilted < all, "{tilted} of {all} labelled objects tilted off the plane normal");
}

#[test]
fn bad_catalogs_and_meshes_are_refused_naming_the_file_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let run = |meshes: &str| {
        let cfg = dir.path().join("bad.toml");
        write(&cfg, &config_text(meshes));
        let out = dir.path().join("out");
        let result = run_generate(&cfg, &out, &[]);
        assert!(!result.status.success(), "{meshes}");
        assert!(!out.exists(), "nothing written for {meshes}");
        stderr(&result)
    };
    let nothing = format!(
        r#"
        [[meshes]]
        path = "{}/none/*.obj"
        "#,
        dir.path().display()
    );
    assert!(run(&nothing).contains("names no mesh file"), "{}", run(&nothing));
    std::fs::create_dir_all(dir.path().join("empty")).unwrap();
    let empty = format!(
        r#"
        [[meshes]]
        path = "{}/empty"
        "#,
        dir.path().display()
    );
    let e = run(&empty);
    assert!(e.contains("folder") && e.contains("empty") && e.contains("names no mesh file"), "{e}");
    // A ball: no side to rest on.
    let ball = dir.path().join("ball.obj");
    let mut text = String::new();
    let (rings, segments) = (16, 32);
    for i in 0..=rings {
        let t = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let p = std::f64::consts::TAU * j as f64 / segments as f64;
            text += &format!("v {} {} {}\n", 0.1 * t.sin() * p.cos(), 0.1 * t.cos(), 0.1 * t.sin() * p.sin());
        }
    }
    for i in 0..rings {
        for j in 0..segments {
            let (a, b) = (i * segments + j + 1, i * segments + (j + 1) % segments + 1);
            text += &format!("f {a} {} {b}\nf {a} {} {}\n", b + segments, a + segments, b + segments);
        }
    }
    write(&ball, &text);
    let e = run(&format!(
        r#"
        [[meshes]]
        path = "{}"
        "#,
        ball.display()
    ));
    assert!(e.contains("ball.obj") && e.contains("no side it can rest on"), "{e}");
    // A sidecar that says the GSO scan is y-up.
    let gso = dir.path().join("Boot/meshes/model.obj");
    write(&gso, &z_up(ShoeKind::TallBoot));
    write(&dir.path().join("Boot/model.config"), "<model/>\n");
    write(&dir.path().join("Boot/meshes/model.arsynth.toml"), "up = \"+y\"\n");
    let e = run(&format!(
        r#"
        [[meshes]]
        path = "{}"
        "#,
        gso.display()
    ));
    assert!(e.contains("model.arsynth.toml") && e.contains("Google Scanned Objects") && e.contains("override_source"), "{e}");
    // A front along the convention's up: the error names the mesh.
    std::fs::remove_file(dir.path().join("Boot/meshes/model.arsynth.toml")).unwrap();
    let e = run(&format!(
        r#"
        [[meshes]]
        path = "{}/*/meshes/model.obj"
        front = "+z"
        "#,
        dir.path().display()
    ));
    assert!(e.contains("Boot/meshes/model.obj") && e.contains("different axes"), "{e}");
}

#[test]
fn a_mesh_budget_too_small_for_the_catalog_changes_no_byte() {
    let dir = tempfile::tempdir().unwrap();
    for kind in ShoeKind::ALL {
        write(&dir.path().join(format!("kinds/{kind:?}.obj")), &obj_text(kind, |p| p));
    }
    let meshes = format!(
        r#"
            [[meshes]]
            path = "{}/kinds"
            up = "+y"
            front = "+z"
            [[meshes]]
            path = "{}"
            "#,
        dir.path().display(),
        root().join("meshes/procedural-shoe/shoe.obj").display()
    );
    let run = |budget: &str, name: &str| {
        let out = dir.path().join(name);
        let cfg = dir.path().join(format!("{name}.toml"));
        write(
            &cfg,
            &config_text(&format!(
                r#"
            seed = 4
            {budget}
            [sequences]
            per_scene = 3
            frames = 2
            objects = [2, 3]
            {meshes}
            "#
            )),
        );
        let result = run_generate(&cfg, &out, &[]);
        assert_ok(&result);
        (out, String::from_utf8_lossy(&result.stdout).into_owned())
    };
    // 0 MiB: every frame frees every mesh it does not draw, and uploads again what it does.
    let (tight, said) = run(
        r#"
        [render]
        mesh_memory_mb = 0
        mesh_cpu_memory_mb = 0
        "#,
        "tight",
    );
    assert!(said.contains("freed for the memory budget"), "{said}");
    let (roomy, said) = run("", "roomy");
    assert!(!said.contains("freed"), "{said}");
    assert_same_dataset(&tight, &roomy);
}

#[test]
fn a_texture_damaged_past_its_header_is_found_when_drawn_and_named() {
    let dir = tempfile::tempdir().unwrap();
    let src = root().join("meshes/procedural-shoe");
    for f in ["shoe.obj", "shoe.mtl", "shoe.arsynth.toml"] {
        std::fs::copy(src.join(f), dir.path().join(f)).unwrap();
    }
    let png = std::fs::read(src.join("texture.png")).unwrap();
    std::fs::write(dir.path().join("texture.png"), &png[..png.len() / 2]).unwrap();
    let config = config_text(&format!(
        r#"
            [sequences]
            per_scene = 1
            frames = 2
            [[meshes]]
            path = "{}"
            "#,
        dir.path().join("shoe.obj").display()
    ));
    let cfg = dir.path().join("c.toml");
    write(&cfg, &config);
    let out = dir.path().join("out");
    let result = run_generate(&cfg, &out, &[]);
    assert_ok(&result);
    let err = stderr(&result);
    assert!(err.contains("texture.png") && err.contains("base colour"), "{err}");
    assert!(out.join("manifest.json").is_file());
}
