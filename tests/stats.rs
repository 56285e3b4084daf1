//! `arsynth stats` against the labels read back independently (distance, elevation and
//! azimuth computed here from each label's pose), on a finished dataset and on one shard of
//! an unmerged one; placement's distance and viewpoint ranges as `stats` measures them; bad
//! ranges refused by key.

mod common;
use common::*;
use serde_json::Value;
use std::path::Path;

/// Every labelled object of the dataset's frames: (distance m, elevation °, azimuth °).
fn observations(out: &Path) -> Vec<(f64, f64, f64)> {
    let mut all = Vec::new();
    for path in files_under(out).into_iter().filter(|p| p.to_string_lossy().ends_with(".labels.json")) {
        for o in json(&path)["objects"].as_array().unwrap() {
            let t = vec3(&o["translation"]);
            let r = mat3(&o["rotation"]);
            // The camera (the origin) in the object's frame: Rᵀ(0 − t).
            let c: Vec<f64> = (0..3).map(|j| -(0..3).map(|i| r[i][j] * t[i]).sum::<f64>()).collect();
            let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
            let azimuth = c[0].atan2(c[2]).to_degrees().rem_euclid(360.0);
            all.push(((t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt(), (c[1] / len).asin().to_degrees(), azimuth));
        }
    }
    all
}

fn stats(out: &Path) -> (Value, String) {
    let run = arsynth(&["stats", out.to_str().unwrap()]);
    assert_ok(&run);
    (json(&out.join("stats/stats.json")), String::from_utf8_lossy(&run.stdout).into_owned())
}

/// The counts of `values` in `edges`' bins, the last bin closed, as `stats` defines them.
fn binned(values: &[f64], edges: &[f64]) -> Vec<u64> {
    let mut counts = vec![0u64; edges.len() - 1];
    for &v in values {
        if let Some(i) = (0..counts.len()).find(|&i| v >= edges[i] && (v < edges[i + 1] || (i == counts.len() - 1 && v == edges[i + 1]))) {
            counts[i] += 1;
        }
    }
    counts
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn stats_agree_with_the_labels_read_independently() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    generate(
        dir.path(),
        &config_text(&format!("seed = 3\n[sequences]\nper_scene = 3\nframes = 5\nobjects = [1, 3]\n{CROWDED}")),
        &out,
        &[],
    );
    let (s, said) = stats(&out);
    let obs = observations(&out);
    assert_eq!(s["objects"].as_u64().unwrap() as usize, obs.len());
    assert_eq!(s["frames"], 15);
    assert!(said.contains(&format!("{} objects", obs.len())) && said.contains("stats.png"), "{said}");
    for (name, column) in [("camera_distance", 0), ("elevation", 1), ("azimuth", 2)] {
        let h = &s["histograms"][name];
        let values: Vec<f64> = obs.iter().map(|o| [o.0, o.1, o.2][column]).collect();
        let counts: Vec<u64> = h["counts"].as_array().unwrap().iter().map(|c| c.as_u64().unwrap()).collect();
        assert_eq!(counts, binned(&values, &numbers(&h["edges"])), "{name}");
        let mut sorted = values.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[((sorted.len() - 1) as f64 * 0.5).round() as usize];
        assert!((h["median"].as_f64().unwrap() - median).abs() < 1e-9, "{name}: {} vs {median}", h["median"]);
    }
    // Per frame and per placed object, counted here from the manifest.
    let manifest = json(&out.join("manifest.json"));
    let placed: usize = manifest["sequences"].as_array().unwrap().iter().map(|q| q["objects"].as_array().unwrap().len()).sum();
    let per_frame: u64 = s["objects_per_frame"].as_object().unwrap().values().map(|v| v.as_u64().unwrap()).sum();
    assert_eq!(per_frame, 15);
    assert!(s["instances"].as_u64().unwrap() as usize <= placed);
    assert_eq!(s["instances_per_mesh"]["shoe"], s["instances"]);
    let sheet = image::open(out.join("stats/stats.png")).unwrap();
    assert!(sheet.width() >= 1000 && sheet.height() >= 600, "{}×{}", sheet.width(), sheet.height());
}

#[test]
fn an_unmerged_shard_is_read_as_far_as_it_goes_and_said_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    generate(dir.path(), &config_text("[sequences]\nper_scene = 4\nframes = 3"), &out, &["--shard", "0/2"]);
    let (s, said) = stats(&out);
    assert_eq!(s["frames"], 6, "the shard's two sequences");
    assert_eq!(s["unfinished"]["units_done"], 2);
    assert!(said.contains("unfinished"), "{said}");
}

/// A dataset of the bundled scene placed with `ranges` (TOML lines of `[placement]`).
fn placed_with(dir: &Path, ranges: &str) -> std::process::Output {
    let cfg = dir.join("ranges.toml");
    write(&cfg, &config_text(&format!("seed = 8\n[sequences]\nper_scene = 4\nframes = 12\nobjects = [1, 3]\n[placement]\n{ranges}")));
    run_generate(&cfg, &dir.join("out"), &[])
}

#[test]
fn distance_and_viewpoint_ranges_hold_for_the_frames_that_show_each_object() {
    let dir = tempfile::tempdir().unwrap();
    let run = placed_with(
        dir.path(),
        "min_visible_fraction = 1.0\ncamera_distance_m = [0.9, 1.3]\nelevation_deg = [30, 60]\nazimuth_deg = [-90, 90]",
    );
    assert_ok(&run);
    let out = dir.path().join("out");
    let obs = observations(&out);
    assert!(obs.len() > 20, "{} objects", obs.len());
    let within = obs.iter().filter(|(d, e, a)| (0.9..=1.3).contains(d) && (30.0..=60.0).contains(e) && (*a >= 270.0 || *a <= 90.0)).count();
    assert!(within as f64 >= 0.95 * obs.len() as f64, "{within} of {} within the ranges", obs.len());
    // What stats says agrees.
    let (s, _) = stats(&out);
    let d = &s["histograms"]["camera_distance"];
    assert!(d["p05"].as_f64().unwrap() >= 0.9 - 1e-9 && d["p95"].as_f64().unwrap() <= 1.3 + 1e-9, "{d}");
    let check = arsynth(&["check", out.to_str().unwrap(), "--quiet"]);
    assert_ok(&check);
}

/// Left out, `camera_distance_m` is each sequence's nearest band: on the bundled scene, whose
/// camera is 0.72–0.76 m above the floor and shows it from about 0.8 m, 0.3–1.1 m.
#[test]
fn left_out_the_distance_range_keeps_objects_near_the_camera_path() {
    let dir = tempfile::tempdir().unwrap();
    let run = placed_with(dir.path(), "");
    assert_ok(&run);
    let out = dir.path().join("out");
    let manifest = json(&out.join("manifest.json"));
    assert!(manifest["config"]["placement"].get("camera_distance_m").is_none(), "left out, it stays out of the config");
    for seq in manifest["sequences"].as_array().unwrap() {
        let [near, far] = [f(&seq["camera_distance_m"][0]), f(&seq["camera_distance_m"][1])];
        assert!(near == 0.3 && (0.95..1.25).contains(&far), "{}: {near}–{far} m", seq["sequence"]);
    }
    let obs = observations(&out);
    let near = obs.iter().filter(|o| o.0 <= 1.25).count();
    assert!(near as f64 >= 0.9 * obs.len() as f64, "{near} of {} objects within 1.25 m", obs.len());
    // The old default, 0.2–3 m, put a fifth of them past 1.25 m (README, *The frames it makes*).
    let wide = placed_with(&dir.path().join("wide"), "camera_distance_m = [0.2, 3.0]");
    assert_ok(&wide);
    let far = observations(&dir.path().join("wide/out")).iter().filter(|o| o.0 > 1.25).count();
    assert!(far as f64 > 0.1 * obs.len() as f64, "only {far} objects past 1.25 m with 0.2–3 m");
}

#[test]
fn on_an_object_centric_scene_close_ranges_hold_too() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("orbit");
    let made = arsynth(&["make-assets", "--scene-only", "--orbit", "0.35,0.6", "--frames", "48", "--scene-dir", scene.to_str().unwrap()]);
    assert_ok(&made);
    let cfg = dir.path().join("close.toml");
    write(
        &cfg,
        &config_text(
            "seed = 2\n[sequences]\nper_scene = 3\nframes = 16\nobjects = [1, 2]\n[placement]\nmin_visible_fraction = 1.0\ncamera_distance_m = [0.3, 0.8]\nelevation_deg = [10, 60]",
        ),
    );
    let out = dir.path().join("out");
    assert_ok(&run_generate(&cfg, &out, &["--scene", scene.to_str().unwrap()]));
    let obs = observations(&out);
    assert!(obs.len() >= 48, "{} objects", obs.len());
    let within = obs.iter().filter(|(d, e, _)| (0.3..=0.8).contains(d) && (10.0..=60.0).contains(e)).count();
    assert!(within as f64 >= 0.95 * obs.len() as f64, "{within} of {} within the ranges", obs.len());
    // The orbit sees its objects from all around: a third of the turn at least per sequence.
    let (lo, hi) = obs.iter().fold((f64::MAX, f64::MIN), |(lo, hi), o| (lo.min(o.2), hi.max(o.2)));
    assert!(hi - lo > 100.0, "azimuths {lo:.0}–{hi:.0}°");
    assert_ok(&arsynth(&["check", out.to_str().unwrap(), "--quiet"]));
}

#[test]
fn ranges_the_camera_path_cannot_meet_or_that_contradict_are_refused_by_key() {
    let dir = tempfile::tempdir().unwrap();
    // The bundled camera is about 0.7 m above the floor: nothing on it is 0.2–0.4 m away.
    let run = placed_with(dir.path(), "camera_distance_m = [0.2, 0.4]");
    assert!(!run.status.success());
    let said = stderr(&run);
    assert!(said.contains("camera_distance_m [0.2, 0.4]") && said.contains("m above plane"), "{said}");
    for (ranges, key) in [
        ("elevation_deg = [60, 30]", "placement.elevation_deg"),
        ("elevation_deg = [0, 100]", "placement.elevation_deg"),
        ("azimuth_deg = [90, 30]", "placement.azimuth_deg"),
        ("azimuth_deg = [0, 400]", "placement.azimuth_deg"),
        ("screen_height = [0.5, 0.2]", "placement.screen_height"),
        ("pairs = { share = 1.5 }", "placement.pairs.share"),
        ("pairs = { share = 0.5, gap_m = [0.1, 0.05] }", "placement.pairs.gap_m"),
        ("pairs = { share = 0.5, toe_out_deg = [0, 90] }", "placement.pairs.toe_out_deg"),
        ("pairs = { share = 0.5, lying = -1 }", "placement.pairs.lying"),
        ("clusters = { share = 1, occluded = 2 }", "placement.clusters.occluded"),
        ("clusters = { share = 1, offset = [0.5, 0.1] }", "placement.clusters.offset"),
        ("clusters = { share = 1, spacing = 2 }", "spacing"),
    ] {
        let run = placed_with(dir.path(), ranges);
        assert!(!run.status.success(), "{ranges} accepted");
        assert!(stderr(&run).contains(key), "{ranges}: {}", stderr(&run));
    }
}

#[test]
fn stats_of_no_dataset_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let run = arsynth(&["stats", dir.path().join("nothing").to_str().unwrap()]);
    assert!(!run.status.success());
    assert!(stderr(&run).contains("no such dataset folder"), "{}", stderr(&run));
}
