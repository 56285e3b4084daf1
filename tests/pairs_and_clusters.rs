//! Pairs and clusters (`placement.pairs`, `placement.clusters`) on an object-centric scene
//! (`make-assets --orbit`): every pair a left and a right shoe side by side, the mirror image
//! of a real scan checked against the scan itself through the NOCS maps (x → 1 − x), and
//! clustered shoes that hide each other, their visibility agreeing with the BOP export's.

mod common;
use common::*;
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// An orbit 0.35 m up at 0.6 m around a spot of the procedural floor, as phone captures
/// circle a shoe.
fn orbit(dir: &Path) -> PathBuf {
    let scene = dir.join("orbit");
    assert_ok(&arsynth(&["make-assets", "--scene-only", "--orbit", "0.35,0.6", "--frames", "48", "--scene-dir", scene.to_str().unwrap()]));
    scene
}

/// The canonical point (metres) a NOCS value stands for on `obj`: (n − 0.5)·‖d‖.
fn canonical(obj: &Value, n: [f32; 3]) -> [f64; 3] {
    let s = vec3(&obj["scale"]);
    let diag = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    n.map(|v| (f64::from(v) - 0.5) * diag)
}

/// Points hashed into cubes of `cell` metres, for nearest-neighbour queries.
struct Grid {
    cell: f64,
    cells: HashMap<[i64; 3], Vec<[f64; 3]>>,
}

impl Grid {
    fn new(points: &[[f64; 3]], cell: f64) -> Grid {
        let mut cells: HashMap<[i64; 3], Vec<[f64; 3]>> = HashMap::new();
        for p in points {
            cells.entry(p.map(|c| (c / cell).floor() as i64)).or_default().push(*p);
        }
        Grid { cell, cells }
    }

    /// Distance to the nearest point, or `cell` when none is within the neighbouring cubes.
    fn nearest(&self, q: [f64; 3]) -> f64 {
        let c = q.map(|v| (v / self.cell).floor() as i64);
        let mut best = self.cell;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    for p in self.cells.get(&[c[0] + dx, c[1] + dy, c[2] + dz]).into_iter().flatten() {
                        best = best.min(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt());
                    }
                }
            }
        }
        best
    }
}

/// Share of `points` within `d` metres of a point of `grid`.
fn share_within(grid: &Grid, points: &[[f64; 3]], d: f64) -> f64 {
    points.iter().filter(|&&p| grid.nearest(p) <= d).count() as f64 / points.len().max(1) as f64
}

#[test]
#[ignore = "needs ../shared"]
fn pairs_are_a_left_and_a_right_shoe_and_the_mirror_image_is_the_scans() {
    let dir = tempfile::tempdir().unwrap();
    let scene = orbit(dir.path());
    let scan = shared().join("assets/meshes/gso-asics-gel1140v/model.obj");
    let cfg = dir.path().join("pairs.toml");
    write(
        &cfg,
        &format!(
            r#"
            seed = 4
            [sequences]
            per_scene = 4
            frames = 12
            stride = 4
            objects = [2, 3]
            [placement]
            camera_distance_m = [0.3, 0.9]
            [placement.pairs]
            share = 1.0
            lying = 0.3
            [[scenes]]
            path = "{}"
            [[meshes]]
            path = "{}"
            foot = "right"
            "#,
            scene.display(),
            scan.display()
        ),
    );
    let out = dir.path().join("out");
    assert_ok(&run_generate(&cfg, &out, &["--quiet"]));
    assert_ok(&arsynth(&["check", out.to_str().unwrap(), "--quiet"]));
    check_nocs_and_depth(&out);

    // Every pair is the scan (right) and its mirror image (left), ids pointing at each other,
    // the two standing side by side; a third object drawn alone has no partner.
    let manifest = json(&out.join("manifest.json"));
    let (mut pairs, mut singles, mut lying) = (0, 0, 0);
    for seq in manifest["sequences"].as_array().unwrap() {
        let objects = seq["objects"].as_array().unwrap();
        let by_id: HashMap<u64, &Value> = objects.iter().map(|o| (o["id"].as_u64().unwrap(), o)).collect();
        for o in objects {
            let Some(partner) = o["pair"].as_u64() else {
                singles += 1;
                continue;
            };
            let p = by_id[&partner];
            assert_eq!(p["pair"], o["id"], "partners name each other");
            let mut meshes = [o["mesh"].as_str().unwrap(), p["mesh"].as_str().unwrap()];
            meshes.sort();
            assert_eq!(meshes, ["gso-asics-gel1140v", "gso-asics-gel1140v-mirrored"]);
            let (a, b) = (vec3(&o["world_translation"]), vec3(&p["world_translation"]));
            let apart = ((a[0] - b[0]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            assert!((0.05..0.45).contains(&apart), "a pair's shoes stand {apart:.3} m apart");
            pairs += 1;
        }
    }
    assert!(pairs >= 8 && pairs % 2 == 0, "{pairs} shoes in pairs");
    // `stats` counts them and their feet the same way.
    assert_ok(&arsynth(&["stats", out.to_str().unwrap()]));
    let stats = json(&out.join("stats/stats.json"));
    assert_eq!(stats["paired_instances"], pairs);
    assert_eq!(stats["instances_per_foot"]["left"], pairs / 2, "{}", stats["instances_per_foot"]);
    assert!(singles <= 4, "{singles} objects without a partner");
    let (mut scan_points, mut mirror_points) = (Vec::new(), Vec::new());
    for fr in frames(&out) {
        for obj in fr.labels["objects"].as_array().unwrap() {
            let mirrored = obj["mirrored"] == true;
            if obj["pair"].is_u64() {
                assert_eq!(obj["foot"], if mirrored { "left" } else { "right" }, "{obj}");
            }
            lying += usize::from(obj["resting"] == true);
            let id = obj["id"].as_u64().unwrap() as u16;
            let points = if mirrored { &mut mirror_points } else { &mut scan_points };
            points.extend(fr.mask.iter().zip(&fr.nocs).filter(|(&m, _)| m == id).map(|(_, &n)| canonical(obj, n)));
        }
    }
    assert!(lying > 0, "some pair has a shoe on its side");
    assert!(scan_points.len() > 20_000 && mirror_points.len() > 20_000, "{} and {} NOCS pixels", scan_points.len(), mirror_points.len());

    // NOCS is p/‖d‖ + 0.5, so the mirror image's (x, y, z) is the scan's (1 − x, y, z): its
    // surface points with x negated lie on the scan's surface as the scan's own views saw it.
    // Unmirrored they do not (the scan is not left-right symmetric), so a mirror that missed
    // the geometry or the NOCS fails here.
    let grid = Grid::new(&scan_points, 0.01);
    let reflected: Vec<[f64; 3]> = mirror_points.iter().map(|p| [-p[0], p[1], p[2]]).collect();
    let (mirrored_fit, unmirrored_fit) = (share_within(&grid, &reflected, 0.002), share_within(&grid, &mirror_points, 0.002));
    assert!(mirrored_fit >= 0.9, "only {mirrored_fit:.3} of the mirror image's points lie within 2 mm of the scan's when x is negated");
    eprintln!("mirror image on the scan: {mirrored_fit:.3} of its points within 2 mm mirrored, {unmirrored_fit:.3} unmirrored");
    assert!(unmirrored_fit < mirrored_fit - 0.15, "{unmirrored_fit:.3} of them lie on the scan unmirrored: the test cannot tell a mirror");
}

#[test]
fn clustered_shoes_hide_each_other_and_their_visibility_is_the_bop_exports() {
    let dir = tempfile::tempdir().unwrap();
    let scene = orbit(dir.path());
    let cfg = dir.path().join("clusters.toml");
    write(
        &cfg,
        &format!(
            "seed = 5\n[sequences]\nper_scene = 6\nframes = 8\nobjects = [3, 4]\n[placement]\ncamera_distance_m = [0.5, 2.0]\n[placement.clusters]\nshare = 1.0\n[output]\nbop = true\n[[scenes]]\npath = \"{}\"\n[[meshes]]\npath = \"{}\"",
            scene.display(),
            root().join("meshes/procedural-shoe/shoe.obj").display()
        ),
    );
    let out = dir.path().join("out");
    assert_ok(&run_generate(&cfg, &out, &["--quiet"]));
    assert_ok(&arsynth(&["check", out.to_str().unwrap(), "--quiet"]));
    // (visibility, truncated) of each frame's objects, in order.
    let labelled: Vec<Vec<(f64, bool)>> = frames(&out)
        .iter()
        .map(|fr| fr.labels["objects"].as_array().unwrap().iter().map(|o| (f(&o["visibility"]), o["truncated"] == true)).collect())
        .collect();
    let all: Vec<f64> = labelled.iter().flatten().map(|o| o.0).collect();
    let occluded = all.iter().filter(|&&v| v > 0.2 && v < 0.9).count() as f64 / all.len() as f64;
    eprintln!("{occluded:.3} of {} objects have visibility in (0.2, 0.9)", all.len());
    assert_ok(&arsynth(&["stats", out.to_str().unwrap()]));
    assert!((f(&json(&out.join("stats/stats.json"))["partly_hidden_share"]) - occluded).abs() < 1e-12, "stats counts the same");
    assert!(all.len() >= 80 && occluded >= 0.3, "{occluded:.3} of {} objects have visibility in (0.2, 0.9)", all.len());

    // BOP's visib_fract comes from its own silhouettes, drawn alone on a canvas past the
    // image: for an object inside the image it is the label's visibility; for one cut by the
    // edge it is less (BOP counts the part outside as not visible, the label does not).
    let manifest = json(&out.join("manifest.json"));
    let (mut differences, mut cut) = (Vec::new(), 0);
    let mut frame_labels = labelled.iter();
    for (scene_id, seq) in manifest["sequences"].as_array().unwrap().iter().enumerate() {
        let info = json(&out.join(format!("bop/train_pbr/{scene_id:06}/scene_gt_info.json")));
        for image in 0..seq["frames"].as_u64().unwrap() {
            let objects = frame_labels.next().unwrap();
            let gts = info[image.to_string()].as_array().unwrap();
            assert_eq!(gts.len(), objects.len());
            for (gt, &(v, truncated)) in gts.iter().zip(objects) {
                let fract = f(&gt["visib_fract"]);
                if truncated {
                    assert!(fract <= v + 0.02, "visib_fract {fract} of a cut object above its visibility {v}");
                    cut += 1;
                } else {
                    differences.push((fract - v).abs());
                }
            }
        }
    }
    assert_eq!(differences.len() + cut, all.len());
    assert!(differences.len() * 2 > all.len(), "{} of {} objects inside the image", differences.len(), all.len());
    let worst = differences.iter().copied().fold(0.0, f64::max);
    let mean = differences.iter().sum::<f64>() / differences.len() as f64;
    eprintln!("visib_fract against visibility: mean difference {mean:.5}, worst {worst:.5}");
    assert!(worst < 1e-9, "visib_fract differs from visibility by {mean:.5} on average, {worst:.5} at worst");
}
