//! The real assets in ../shared: the glTF shoe with material variants and the two GSO OBJs
//! (z-up, metric, texture missing). Ignored by default (they need ../shared); CI runs them.

mod common;
use common::*;
use std::collections::HashSet;

#[test]
#[ignore = "needs ../shared"]
fn gltf_variants_shoe_gets_different_variants_and_exact_labels() {
    let shared = shared();
    let mesh = shared.join("assets/meshes/materials-variants-shoe/MaterialsVariantsShoe.gltf");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config_text(&format!(
        r#"
            seed = 2
            [sequences]
            per_scene = 2
            frames = 3
            objects = [3, 3]

            [[meshes]]
            path = "{}"
            "#,
        mesh.display()
    ));
    generate(dir.path(), &cfg, &out, &[]);
    let mut variants = HashSet::new();
    for fr in frames(&out) {
        for obj in fr.labels["objects"].as_array().unwrap() {
            assert_eq!(obj["mesh"], "MaterialsVariantsShoe");
            variants.insert(obj["variant"].as_str().unwrap().to_string());
        }
    }
    assert!(variants.len() >= 2, "instances should differ in material variant: {variants:?}");
    check_nocs_and_depth(&out);
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let attributions = manifest["attributions"].to_string();
    assert!(attributions.contains("CC BY 4.0") && attributions.contains("Shopify"), "{attributions}");
}

/// Only the drawn variant's textures are decoded and uploaded; a sequence that draws the same
/// (still resident) shoe with another variant adds that variant's materials to it. Adding them
/// to a resident mesh changes no byte against uploading the mesh afresh for each frame that
/// draws it (a 0 MiB budget). (That drawing only the drawn variant's materials changes no byte
/// against uploading all of them was checked against the binary before this change.)
#[test]
#[ignore = "needs ../shared"]
fn variants_uploaded_when_first_drawn_change_no_byte() {
    let mesh = shared().join("assets/meshes/materials-variants-shoe/MaterialsVariantsShoe.gltf");
    let dir = tempfile::tempdir().unwrap();
    let run = |budget: &str, name: &str| {
        let out = dir.path().join(name);
        let cfg = config_text(&format!(
            r#"
                seed = 5
                {budget}
                [sequences]
                per_scene = 8
                frames = 1
                objects = [1, 1]

                [[meshes]]
                path = "{}"
                weight = 3
                [[meshes]]
                path = "{}"
                "#,
            mesh.display(),
            root().join("meshes/procedural-shoe/shoe.obj").display()
        ));
        let said = generate(dir.path(), &cfg, &out, &[]);
        (out, said)
    };
    let (roomy, said) = run("", "roomy");
    assert!(said.contains("variants' materials added to meshes on the GPU"), "{said}");
    let (tight, said) = run(
        r#"
        [render]
        mesh_memory_mb = 0
        "#,
        "tight",
    );
    assert!(said.contains("freed for the memory budget"), "{said}");
    assert_same_dataset(&tight, &roomy);
}

#[test]
#[ignore = "needs ../shared"]
fn gso_objs_warn_about_their_missing_texture_and_stand_upright() {
    let shared = shared();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let mut meshes = String::new();
    for m in ["gso-asics-gel1140v", "gso-tieks-ballet-flats"] {
        meshes += &format!(
            r#"
            [[meshes]]
            path = "{}"
            "#,
            shared.join("assets/meshes").join(m).join("model.obj").display()
        );
    }
    let cfg = config_text(&format!(
        r#"
        seed = 4
        [sequences]
        per_scene = 2
        frames = 3
        objects = [2, 3]

        {meshes}
        "#
    ));
    let cfg_path = dir.path().join("config.toml");
    write(&cfg_path, &cfg);
    let r = run_generate(&cfg_path, &out, &[]);
    assert_ok(&r);
    let err = stderr(&r);
    for m in ["gso-asics-gel1140v", "gso-tieks-ballet-flats"] {
        assert!(err.contains(&format!("{m}/texture.png")), "no warning for {m}'s missing texture:\n{err}");
    }
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    for mesh in manifest["meshes"].as_array().unwrap() {
        // GSO scans are z-up: the source +z must become the object's up.
        assert_eq!(mesh["canonical_frame"]["up"], "+z", "{mesh}");
        let b = vec3(&mesh["box_size"]);
        assert!(b[2] > b[0] && b[2] > b[1], "a shoe is longest front to back: {b:?}");
        assert!((0.2..0.33).contains(&b[2]), "metric length {}", b[2]);
    }
    check_nocs_and_depth(&out);
}

#[test]
#[ignore = "needs ../shared"]
fn a_scene_rendered_along_the_real_arkit_trajectory_generates_exact_labels() {
    let shared = shared();
    let trajectory = shared.join("assets/trajectories/arkit-pyojinkim/ARKit_camera_pose.txt");
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("arkit-floor");
    let r = arsynth(&[
        "make-assets",
        "--scene-only",
        "--trajectory",
        trajectory.to_str().unwrap(),
        "--frames",
        "12",
        "--scene-dir",
        scene.to_str().unwrap(),
    ]);
    assert_ok(&r);
    let out = dir.path().join("out");
    let cfg = format!(
        r#"
            seed = 9
            [sequences]
            per_scene = 1
            frames = 6
            objects = [2, 2]

            [[scenes]]
            path = "{}"

            [[meshes]]
            path = "{}"
            "#,
        scene.display(),
        root().join("meshes/procedural-shoe/shoe.obj").display()
    );
    generate(dir.path(), &cfg, &out, &[]);
    let frames = frames(&out);
    assert_eq!(frames.len(), 6);
    assert_eq!((frames[0].width, frames[0].height), (480, 640), "the ARKit session is rendered upright (portrait)");
    check_nocs_and_depth(&out);
    // The log's rotations are orthonormal only to ~1e-6; labels must still be exact
    // rotations, which `check` verifies (with everything else).
    let check = arsynth(&["check", out.to_str().unwrap(), "--quiet"]);
    assert_ok(&check);
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(manifest.contains("Pyojin Kim") && manifest.contains("MIT"), "the trajectory's licence reaches the manifest");
}
