//! A catalog through the cache of what is derived from its meshes (`--cache-dir`): a cold
//! cache, a warm one and none give the same bytes; damaged entries are reported, recomputed
//! and rewritten; two processes filling one cache at once both finish, with the same bytes;
//! a mesh changed between runs is read again; the cache is refused inside the dataset.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Three copies of the bundled shoe, each scaled by its own factor (so each has its own
/// levels of detail), found by one glob; sequences that draw 2–3 of them, half resting.
fn catalog(dir: &Path) -> PathBuf {
    let shoe = root().join("meshes/procedural-shoe");
    let text = std::fs::read_to_string(shoe.join("shoe.obj")).unwrap();
    for (i, k) in [0.95, 1.0, 1.05].into_iter().enumerate() {
        let d = dir.join(format!("meshes/s{i}"));
        std::fs::create_dir_all(&d).unwrap();
        for f in ["shoe.mtl", "texture.png", "shoe.arsynth.toml"] {
            std::fs::copy(shoe.join(f), d.join(f)).unwrap();
        }
        write(&d.join("shoe.obj"), &scaled(&text, k));
    }
    let config = dir.join("catalog.toml");
    let extra = format!(
        r#"
        [sequences]
        per_scene = 2
        frames = 3
        objects = [2, 3]
        [placement]
        poses = {{ upright = 0.5, resting = 0.5 }}
        [[meshes]]
        path = "{}"
        "#,
        dir.join("meshes/*/shoe.obj").display()
    );
    write(&config, &config_text(&extra));
    config
}

/// An OBJ's vertex positions times `k`.
fn scaled(obj: &str, k: f64) -> String {
    obj.lines()
        .map(|l| match l.strip_prefix("v ") {
            Some(xyz) => {
                let c: Vec<String> = xyz.split_whitespace().map(|c| format!("{:.6}", c.parse::<f64>().unwrap() * k)).collect();
                format!("v {}\n", c.join(" "))
            }
            None => format!("{l}\n"),
        })
        .collect()
}

fn generate_with_cache(config: &Path, out: &Path, cache: &Path) -> std::process::Output {
    run_generate(config, out, &["--cache-dir", cache.to_str().unwrap()])
}

fn entries(cache: &Path) -> Vec<PathBuf> {
    files_under(&cache.join("meshes-v1"))
}

#[test]
fn a_warm_cache_a_cold_one_and_none_give_the_same_bytes_and_damage_is_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let config = catalog(dir.path());
    let cache = dir.path().join("cache");
    let none = dir.path().join("none");
    assert_ok(&run_generate(&config, &none, &["--cache-dir", "off"]));
    let cold = dir.path().join("cold");
    let run = generate_with_cache(&config, &cold, &cache);
    assert_ok(&run);
    // Every mesh's summary; the levels of detail of those drawn.
    let drawn: std::collections::BTreeSet<String> = json(&cold.join("manifest.json"))["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|s| s["objects"].as_array().unwrap().iter().map(|o| o["mesh"].as_str().unwrap().to_string()))
        .collect();
    let kinds = |prefix: &str| entries(&cache).iter().filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with(prefix)).count();
    assert_eq!((kinds("summary-"), kinds("detail-")), (3, drawn.len()), "{:?}", entries(&cache));
    let warm = dir.path().join("warm");
    let run = generate_with_cache(&config, &warm, &cache);
    assert_ok(&run);
    assert!(!stderr(&run).contains("damaged"), "{}", stderr(&run));
    assert_same_dataset(&none, &cold);
    assert_same_dataset(&none, &warm);

    // Every entry damaged: one truncated, the others with a byte flipped.
    for (i, e) in entries(&cache).iter().enumerate() {
        let mut bytes = std::fs::read(e).unwrap();
        if i == 0 {
            bytes.truncate(bytes.len() / 2);
        } else {
            let n = bytes.len();
            bytes[n - 3] ^= 0x20;
        }
        std::fs::write(e, bytes).unwrap();
    }
    let damaged = dir.path().join("damaged");
    let run = generate_with_cache(&config, &damaged, &cache);
    assert_ok(&run);
    let said = stderr(&run);
    assert_eq!(said.matches("is damaged").count(), 3 + drawn.len(), "each entry reported once:\n{said}");
    assert!(said.contains("recomputed") && said.contains("hash does not match"), "{said}");
    assert_same_dataset(&none, &damaged);
    // Written again, whole: the next run reads them without a word.
    let again = generate_with_cache(&config, &dir.path().join("again"), &cache);
    assert_ok(&again);
    assert!(!stderr(&again).contains("damaged"), "{}", stderr(&again));
}

#[test]
fn two_processes_filling_one_cache_at_once_both_finish_with_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let config = catalog(dir.path());
    let cache = dir.path().join("cache");
    let reference = dir.path().join("reference");
    assert_ok(&run_generate(&config, &reference, &["--cache-dir", "off"]));
    for round in 0..2 {
        let _ = std::fs::remove_dir_all(&cache);
        let outs: Vec<PathBuf> = (0..2).map(|i| dir.path().join(format!("r{round}-{i}"))).collect();
        let children: Vec<_> = outs
            .iter()
            .map(|out| {
                Command::new(env!("CARGO_BIN_EXE_arsynth"))
                    .args(["generate", "--quiet", "--config", config.to_str().unwrap(), "--out", out.to_str().unwrap()])
                    .args(["--cache-dir", cache.to_str().unwrap()])
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for child in children {
            let o = child.wait_with_output().unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            assert!(!String::from_utf8_lossy(&o.stderr).contains("damaged"), "{}", String::from_utf8_lossy(&o.stderr));
        }
        for out in &outs {
            assert_same_dataset(&reference, out);
        }
        assert!(entries(&cache).iter().all(|e| !e.file_name().unwrap().to_str().unwrap().ends_with(".partial")), "{:?}", entries(&cache));
    }
}

#[test]
fn a_mesh_changed_between_runs_is_read_again() {
    let dir = tempfile::tempdir().unwrap();
    let config = catalog(dir.path());
    let cache = dir.path().join("cache");
    assert_ok(&generate_with_cache(&config, &dir.path().join("first"), &cache));
    // Every copy scaled by 1.2 more: the boxes in the new labels are the new meshes'.
    for i in 0..3 {
        let path = dir.path().join(format!("meshes/s{i}/shoe.obj"));
        let text = std::fs::read_to_string(&path).unwrap();
        write(&path, &scaled(&text, 1.2));
    }
    let second = dir.path().join("second");
    assert_ok(&generate_with_cache(&config, &second, &cache));
    let reference = dir.path().join("reference");
    assert_ok(&run_generate(&config, &reference, &["--cache-dir", "off"]));
    assert_same_dataset(&reference, &second);
    let boxes = |out: &Path| json(&out.join("manifest.json"))["meshes"][0]["box_size"][2].as_f64().unwrap();
    let ratio = boxes(&second) / boxes(&dir.path().join("first"));
    assert!((ratio - 1.2).abs() < 1e-4, "box length grew {ratio}×");
}

#[test]
fn the_cache_is_refused_inside_the_dataset_and_an_unusable_one_costs_only_time() {
    let dir = tempfile::tempdir().unwrap();
    let config = catalog(dir.path());
    let out = dir.path().join("out");
    let run = generate_with_cache(&config, &out, &out.join("cache"));
    assert!(!run.status.success());
    assert!(stderr(&run).contains("is inside the dataset folder"), "{}", stderr(&run));
    // A cache folder that cannot be made (a file is in the way): a warning, and the run goes on.
    write(&dir.path().join("file"), "in the way");
    let run = generate_with_cache(&config, &out, &dir.path().join("file/cache"));
    assert_ok(&run);
    assert!(stderr(&run).contains("cannot be made"), "{}", stderr(&run));
    let reference = dir.path().join("reference");
    assert_ok(&run_generate(&config, &reference, &["--cache-dir", "off"]));
    assert_same_dataset(&reference, &out);
}
