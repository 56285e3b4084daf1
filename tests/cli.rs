//! The CLI as a user runs it: bundled defaults, preview sheets, the benchmark's report.

mod common;
use common::*;

#[test]
fn generate_on_bundled_defaults_writes_a_complete_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("dataset");
    let r = arsynth(&["generate", "--quiet", "--out", out.to_str().unwrap(), "--seed", "1"]);
    assert_ok(&r);
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(stdout.contains("frames/s") && stdout.contains("adapter"), "{stdout}");
    let manifest = json(&out.join("manifest.json"));
    let frames = manifest["counts"]["frames"].as_u64().unwrap();
    assert_eq!(frames, 48, "2 sequences × 24 frames by default");
    for ext in ["rgb.jpg", "mask.png", "nocs.exr", "depth.exr", "labels.json"] {
        assert!(out.join(format!("procedural-floor/seq000/000000.{ext}")).exists(), "{ext}");
        assert!(out.join(format!("procedural-floor/seq001/000023.{ext}")).exists(), "{ext}");
    }
    // No temporary file is left behind.
    for p in files_under(&out) {
        assert!(!p.to_string_lossy().ends_with(".partial"), "{}", p.display());
    }
}

#[test]
fn preview_writes_one_contact_sheet() {
    let dir = tempfile::tempdir().unwrap();
    let r = arsynth(&["preview", "--scene", "procedural-floor", "--frames", "3", "--out", dir.path().to_str().unwrap()]);
    assert_ok(&r);
    let sheet = image::open(dir.path().join("procedural-floor.preview.png")).unwrap();
    assert_eq!((sheet.width(), sheet.height()), (640 * 4, 32 + 480 * 3), "four titled columns, three rows");
    let r = arsynth(&["preview", "--scene", "no-such-scene", "--out", dir.path().to_str().unwrap()]);
    assert!(!r.status.success());
    assert!(stderr(&r).contains("no-such-scene"));
}

/// `make-assets --size` renders the floor at that size with the same field of view (the focal
/// length follows the longer side), and a bad size is refused by name.
#[test]
fn make_assets_renders_the_scene_at_the_size_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("small");
    assert_ok(&arsynth(&["make-assets", "--scene-only", "--size", "320x200", "--frames", "2", "--scene-dir", scene.to_str().unwrap()]));
    let s = json(&scene.join("scene.json"));
    let k = &s["frames"][0]["intrinsics"];
    assert!((f(&k[0][0]) - 0.81 * 320.0).abs() < 1e-9, "{k}");
    let frame = image::open(scene.join(s["frames"][1]["image"].as_str().unwrap())).unwrap();
    assert_eq!((frame.width(), frame.height()), (320, 200));
    let bad = arsynth(&["make-assets", "--scene-only", "--size", "320", "--scene-dir", scene.to_str().unwrap()]);
    assert!(!bad.status.success() && stderr(&bad).contains("WIDTHxHEIGHT"), "{}", stderr(&bad));
}

#[test]
fn bench_reports_frames_per_second_and_stages() {
    let r = arsynth(&["bench", "--frames", "4"]);
    assert_ok(&r);
    let s = String::from_utf8_lossy(&r.stdout);
    for word in ["frames/s", "placement", "render", "readback", "encode", "write", "GPU ms per pass"] {
        assert!(s.contains(word), "bench output lacks {word}: {s}");
    }
    // Vulkan (lavapipe, as CI installs it) writes timestamps between passes: each pass timed.
    // (GL through llvmpipe does too; an adapter without them says so instead.)
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("vulkan.toml");
    write(
        &cfg,
        &config_text(
            r#"
        [render]
        backend = "vulkan"
        "#,
        ),
    );
    let r = arsynth(&["bench", "--frames", "3", "--config", cfg.to_str().unwrap()]);
    assert_ok(&r);
    let s = String::from_utf8_lossy(&r.stdout);
    let line = s.lines().find(|l| l.starts_with("GPU ms per pass")).unwrap_or_default();
    for pass in ["shadow", "main", "catcher", "coverage", "visibility", "readback copies", "sum"] {
        assert!(line.contains(pass), "no time for {pass}: {s}");
    }
    let sum: f64 = line.rsplit("sum ").next().unwrap().trim().parse().unwrap();
    assert!(sum > 0.0, "{line}");
}

/// Every string a dataset's JSON holds that is an absolute path, with where it is.
fn absolute_paths(v: &serde_json::Value, at: &str, found: &mut Vec<String>) {
    match v {
        serde_json::Value::String(s) if s.starts_with('/') => found.push(format!("{at} = {s}")),
        serde_json::Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| absolute_paths(x, &format!("{at}[{i}]"), found)),
        serde_json::Value::Object(o) => o.iter().for_each(|(k, x)| absolute_paths(x, &format!("{at}.{k}"), found)),
        _ => {}
    }
}

/// A dataset names its inputs relative to one recorded root, so it can move: nothing in its
/// manifest or labels is an absolute path but `input_root`, and after a move `check` and
/// `export-objectron` work on it as before.
#[test]
fn a_dataset_holds_no_absolute_path_and_works_where_it_is_moved() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("made-here");
    generate(
        dir.path(),
        &config_text(
            r#"
        seed = 8
        [sequences]
        per_scene = 2
        frames = 2
        "#,
        ),
        &out,
        &[],
    );
    let manifest = json(&out.join("manifest.json"));
    let root = std::path::PathBuf::from(manifest["input_root"].as_str().unwrap());
    let mut found = vec![];
    absolute_paths(&manifest, "manifest", &mut found);
    assert_eq!(found, [format!("manifest.input_root = {}", root.display())]);
    for s in manifest["scenes"].as_array().unwrap() {
        assert!(root.join(s["path"].as_str().unwrap()).join("scene.json").is_file(), "{s}");
    }
    for m in manifest["meshes"].as_array().unwrap() {
        assert!(root.join(m["path"].as_str().unwrap()).is_file(), "{m}");
    }
    for f in files_under(&out).iter().filter(|p| p.to_string_lossy().ends_with(".labels.json")) {
        let labels: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap();
        absolute_paths(&labels, &f.display().to_string(), &mut found);
    }
    assert_eq!(found.len(), 1, "{found:?}");
    let moved = dir.path().join("moved/elsewhere");
    std::fs::create_dir_all(moved.parent().unwrap()).unwrap();
    std::fs::rename(&out, &moved).unwrap();
    assert_ok(&arsynth(&["check", moved.to_str().unwrap(), "--quiet"]));
    assert_ok(&arsynth(&["export-objectron", moved.to_str().unwrap()]));
}

/// The commands `arsynth --help` lists.
fn commands() -> Vec<String> {
    let help = String::from_utf8_lossy(&arsynth(&["--help"]).stdout).into_owned();
    let listed = help.split("Commands:").nth(1).unwrap().split("Options:").next().unwrap().to_string();
    listed.lines().filter_map(|l| l.split_whitespace().next()).filter(|c| *c != "help").map(str::to_string).collect()
}

/// The options and arguments of a command's help, each with the description clap printed
/// for it (on its line, or on the next when the help is long).
fn documented(command: &str) -> Vec<(String, String)> {
    let out = arsynth(&[command, "--help"]);
    assert_ok(&out);
    let help = String::from_utf8_lossy(&out.stdout).into_owned();
    let lines: Vec<&str> = help.lines().collect();
    let mut found = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let is_item = line.starts_with("  ") && (t.starts_with("--") || t.starts_with("-") || t.starts_with('<') || t.starts_with('['));
        if !is_item || line.starts_with("        ") {
            continue;
        }
        let name = t.split("  ").next().unwrap().trim().to_string();
        let inline = t[name.len()..].trim().to_string();
        let next = lines.get(i + 1).map_or("", |l| if l.starts_with("          ") { l.trim() } else { "" }).to_string();
        found.push((name, if inline.is_empty() { next } else { inline }));
    }
    found
}

#[test]
fn every_flag_of_every_command_has_a_description_and_quiet_is_everywhere_progress_is() {
    let commands = commands();
    assert!(commands.len() >= 12, "{commands:?}");
    for command in &commands {
        let items = documented(command);
        assert!(items.iter().any(|(n, _)| n.starts_with("-h, --help")), "{command}: {items:?}");
        for (name, description) in &items {
            // What clap adds by itself ("[default: 0]", "[possible values: …]") is no description.
            let own = description.split(" [default").next().unwrap().split("[default").next().unwrap().split("[possible").next().unwrap();
            assert!(!own.trim().is_empty(), "arsynth {command} {name} has no description: {description:?}");
        }
        let long = ["generate", "composite", "check", "merge", "preview", "export-objectron", "export-webdataset", "export-bop"];
        if long.contains(&command.as_str()) {
            assert!(items.iter().any(|(n, _)| n == "--quiet"), "arsynth {command} has no --quiet");
        }
    }
}

/// A flag given twice takes its last value, as batch recipes that append their own expect.
#[test]
fn a_flag_given_twice_takes_the_last_value() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    let r =
        arsynth(&["generate", "--quiet", "--dry-run", "--quiet", "--sequences", "1", "--sequences", "3", "--out", out.to_str().unwrap()]);
    assert_ok(&r);
    let said = String::from_utf8_lossy(&r.stdout);
    assert!(said.starts_with("3 units (one per sequence: 1 scene × 3 sequences), 72 frames"), "{said}");
}
