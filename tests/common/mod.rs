//! Helpers shared by the end-to-end tests: run the CLI as a user would, read what it wrote.
#![allow(dead_code)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A JSON file the CLI wrote, parsed (panicking with its path when it cannot be read).
pub fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared` beside the project. Tests that need it are `#[ignore = "needs ../shared"]`, so
/// `cargo test` reports them as ignored; run with `-- --include-ignored` (as CI does), they
/// fail here when it is missing instead of passing without checking anything.
pub fn shared() -> PathBuf {
    let p = root().join("../shared");
    assert!(p.join("assets").exists(), "{} is missing: this test needs the real assets in ../shared", p.display());
    p
}

pub fn arsynth(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_arsynth")).args(args).output().expect("running arsynth")
}

pub fn assert_ok(out: &Output) {
    assert!(
        out.status.success(),
        "arsynth failed\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

pub fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A config over the bundled scene and shoe, `extra` TOML first (top-level keys, tables).
pub fn config_text(extra: &str) -> String {
    let r = root();
    let mut text = format!("{extra}\n\n[[scenes]]\npath = \"{}\"\n", r.join("scenes/procedural-floor").display());
    if !extra.contains("[[meshes]]") {
        text += &format!("\n[[meshes]]\npath = \"{}\"\n", r.join("meshes/procedural-shoe/shoe.obj").display());
    }
    text
}

/// Placement that crowds shoes on the floor (no margin, aimed near the image centre): the
/// bundled camera sees the floor from above, so apart they rarely hide each other. With a long
/// `sequences.stride` the camera's motion also takes some past the image edge.
pub const CROWDED: &str = "[placement]\nmargin_m = 0.0\ntarget_region = 0.6\nmin_visible_fraction = 0.5\n";

/// Every file below `dir` with its bytes, by path.
pub fn files_and_bytes(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    files_under(dir).into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect()
}

/// What every export must do with a dataset it cannot read whole: with `lost` (one of a frame's
/// files) removed, `arsynth EXPORT DATASET --overwrite EXTRA…` fails naming that file, leaves
/// the earlier export (folder `export` of the dataset) as it was and nothing staged; without the
/// manifest, the dataset is refused as unfinished.
pub fn assert_damaged_and_unfinished_refused(out: &Path, export: &str, lost: &Path, command: &str, extra: &[&str]) {
    let before = files_and_bytes(&out.join(export));
    assert!(!before.is_empty(), "an earlier export to keep");
    std::fs::remove_file(lost).unwrap();
    let args: Vec<&str> = [command, out.to_str().unwrap(), "--overwrite"].into_iter().chain(extra.iter().copied()).collect();
    let failed = arsynth(&args);
    assert!(!failed.status.success() && stderr(&failed).contains(&lost.display().to_string()), "{}", stderr(&failed));
    assert!(files_and_bytes(&out.join(export)) == before, "the earlier export is untouched");
    assert!(!out.join(".arsynth/staging").exists(), "nothing staged is left");
    std::fs::remove_file(out.join("manifest.json")).unwrap();
    let unfinished = arsynth(&args);
    assert!(!unfinished.status.success() && stderr(&unfinished).contains("did not finish"), "{}", stderr(&unfinished));
}

/// Asserts that a dataset holds objects partly hidden by others and objects cut by the edge.
pub fn assert_occluded_and_truncated(out: &Path) {
    let objects: Vec<Value> = frames(out).iter().flat_map(|f| f.labels["objects"].as_array().unwrap().clone()).collect();
    assert!(objects.iter().any(|o| f(&o["visibility"]) < 0.99), "some object is partly hidden");
    assert!(objects.iter().any(|o| o["truncated"] == true), "some object is cut by the image edge");
}

pub fn write(path: &Path, text: &str) {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::write(path, text).unwrap();
}

/// Runs `generate` with `config` into `out`, panicking with the CLI's output on failure;
/// what it printed.
pub fn generate(dir: &Path, config: &str, out: &Path, extra_args: &[&str]) -> String {
    let cfg = dir.join("config.toml");
    write(&cfg, config);
    let mut args = vec!["generate", "--quiet", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra_args);
    let result = arsynth(&args);
    assert_ok(&result);
    String::from_utf8_lossy(&result.stdout).into_owned()
}

pub struct FrameData {
    pub dir: PathBuf,
    pub labels: Value,
    pub width: usize,
    pub height: usize,
    pub mask: Vec<u16>,
    pub nocs: Vec<[f32; 3]>,
    pub depth: Vec<f32>,
}

/// Every file below `dir` (not folders), in path order.
pub fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

/// Every file of a dataset but its bookkeeping (`.arsynth/`: journals naming their shard and
/// folder, caches holding input file times), in path order: what two runs of one config must
/// write byte for byte.
pub fn dataset_files(dir: &Path) -> Vec<PathBuf> {
    files_under(dir).into_iter().filter(|p| !p.strip_prefix(dir).unwrap().starts_with(".arsynth")).collect()
}

/// Every dataset file (not the bookkeeping) of `a` and `b` is byte-identical.
pub fn assert_same_dataset(a: &Path, b: &Path) {
    let (fa, fb) = (dataset_files(a), dataset_files(b));
    let names = |f: &[PathBuf], root: &Path| f.iter().map(|p| p.strip_prefix(root).unwrap().to_path_buf()).collect::<Vec<_>>();
    assert_eq!(names(&fa, a), names(&fb, b), "{} and {} hold different files", a.display(), b.display());
    assert!(fa.len() > 5, "{} holds only {} files", a.display(), fa.len());
    for (x, y) in fa.iter().zip(&fb) {
        assert!(std::fs::read(x).unwrap() == std::fs::read(y).unwrap(), "{} differs from {}", x.display(), y.display());
    }
}

/// Every frame of a dataset, in path order.
pub fn frames(out: &Path) -> Vec<FrameData> {
    let label_files: Vec<PathBuf> = files_under(out).into_iter().filter(|p| p.to_string_lossy().ends_with(".labels.json")).collect();
    label_files
        .into_iter()
        .map(|lp| {
            let labels: Value = serde_json::from_str(&std::fs::read_to_string(&lp).unwrap()).unwrap();
            let stem = lp.to_string_lossy().trim_end_matches(".labels.json").to_string();
            let (w, h, mask) = arsynth::dataset::read_mask(Path::new(&format!("{stem}.mask.png"))).unwrap();
            let (nw, nh, nocs) = arsynth::dataset::read_nocs(Path::new(&format!("{stem}.nocs.exr"))).unwrap();
            let (dw, dh, depth) = arsynth::dataset::read_depth(Path::new(&format!("{stem}.depth.exr"))).unwrap();
            assert_eq!((w as usize, h as usize), (nw, nh));
            assert_eq!((nw, nh), (dw, dh));
            assert_eq!(labels["image"]["width"].as_u64().unwrap() as usize, nw);
            FrameData { dir: lp.parent().unwrap().to_path_buf(), labels, width: nw, height: nh, mask, nocs, depth }
        })
        .collect()
}

pub fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

pub fn vec3(v: &Value) -> [f64; 3] {
    [f(&v[0]), f(&v[1]), f(&v[2])]
}

pub fn mat3(v: &Value) -> [[f64; 3]; 3] {
    [vec3(&v[0]), vec3(&v[1]), vec3(&v[2])]
}

/// Row-major R · x.
pub fn mul(r: &[[f64; 3]; 3], x: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[i][0] * x[0] + r[i][1] * x[1] + r[i][2] * x[2])
}

/// Camera intrinsics (fx, fy, cx, cy) from the labels.
pub fn intrinsics(labels: &Value) -> [f64; 4] {
    let k = &labels["camera"]["intrinsics"];
    [f(&k[0][0]), f(&k[1][1]), f(&k[0][2]), f(&k[1][2])]
}

/// DESIGN.md's projection, written out here independently of the crate.
pub fn project(k: [f64; 4], p: [f64; 3]) -> [f64; 2] {
    [k[2] + k[0] * p[0] / -p[2], k[3] - k[1] * p[1] / -p[2]]
}

/// The 8 box vertices from R, t, scale exactly as DESIGN.md defines them.
pub fn box_keypoints(obj: &serde_json::Value) -> Vec<[f64; 3]> {
    let r = mat3(&obj["rotation"]);
    let t = vec3(&obj["translation"]);
    let s = vec3(&obj["scale"]);
    let mut out = vec![t];
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                let local = [sx * 0.5 * s[0], sy * 0.5 * s[1], sz * 0.5 * s[2]];
                let p = mul(&r, local);
                out.push([p[0] + t[0], p[1] + t[1], p[2] + t[2]]);
            }
        }
    }
    out
}

/// NOCS → object → camera through the labelled pose, and its projection and depth.
pub fn nocs_point(obj: &serde_json::Value, nocs: [f32; 3]) -> [f64; 3] {
    let r = mat3(&obj["rotation"]);
    let t = vec3(&obj["translation"]);
    let s = vec3(&obj["scale"]);
    let diag = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
    let p_obj = nocs.map(|v| (v as f64 - 0.5) * diag);
    let p = mul(&r, p_obj);
    [p[0] + t[0], p[1] + t[1], p[2] + t[2]]
}

/// NOCS of every mask pixel, mapped back through the labelled pose, lands within 1 px of
/// its own pixel for ≥ 99 % of pixels; depth equals that point's −Z to 1 mm everywhere.
pub fn check_nocs_and_depth(out: &Path) {
    let (mut total, mut within, mut depth_ok) = (0usize, 0usize, 0usize);
    for fr in frames(out) {
        let k = intrinsics(&fr.labels);
        for obj in fr.labels["objects"].as_array().unwrap() {
            let id = obj["id"].as_u64().unwrap() as u16;
            for (i, &m) in fr.mask.iter().enumerate() {
                if m != id {
                    continue;
                }
                let n = fr.nocs[i];
                assert!(n.iter().all(|v| (0.0..=1.0).contains(v)), "NOCS {n:?} outside [0, 1]");
                let p = nocs_point(obj, n);
                let uv = project(k, p);
                let c = [(i % fr.width) as f64 + 0.5, (i / fr.width) as f64 + 0.5];
                total += 1;
                if ((uv[0] - c[0]).powi(2) + (uv[1] - c[1]).powi(2)).sqrt() <= 1.0 {
                    within += 1;
                }
                if (fr.depth[i] as f64 - -p[2]).abs() <= 1e-3 {
                    depth_ok += 1;
                }
            }
        }
        for (i, &m) in fr.mask.iter().enumerate() {
            if m == 0 {
                assert_eq!(fr.depth[i], 0.0, "depth outside the mask");
                assert_eq!(fr.nocs[i], [0.0; 3], "NOCS outside the mask");
            }
        }
    }
    assert!(total > 1000, "only {total} mask pixels");
    let share = within as f64 / total as f64;
    assert!(share >= 0.99, "only {share:.4} of {total} NOCS pixels re-project within 1 px");
    assert_eq!(depth_ok, total, "depth differs from the NOCS point's depth by more than 1 mm");
}

/// Fails unless `python3` can import `modules` (comma-separated). Tests that need a Python
/// client are `#[ignore]`d by default (see [`shared`]); `.ci/run` installs the clients.
pub fn require_python(modules: &str, install: &str) {
    let ok = Command::new("python3").args(["-c", &format!("import {modules}")]).output().map(|o| o.status.success()).unwrap_or(false);
    assert!(ok, "this test needs python3 with {modules} ({install})");
}

/// Synthetic-2D inputs the project makes itself: two categories of cut-outs, a distractor,
/// two backgrounds (cut-outs, distractors, backgrounds folders).
pub fn composite_inputs(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let cut = dir.join("cutouts");
    write_cutout(&cut.join("sneakers/a.png"), 160, 90, [30, 60, 200]);
    write_cutout(&cut.join("sneakers/b.png"), 120, 110, [200, 60, 30]);
    write_cutout(&cut.join("boots/c.png"), 90, 140, [90, 160, 40]);
    let dis = dir.join("distractors");
    write_cutout(&dis.join("mug.png"), 80, 80, [230, 230, 230]);
    let bg = dir.join("backgrounds");
    write_background(&bg.join("one.png"), 800, 600);
    write_background(&bg.join("nested/two.png"), 500, 700);
    (cut, dis, bg)
}

/// A soft-edged elliptical cut-out with a striped texture, as PNG with alpha.
pub fn write_cutout(path: &Path, w: u32, h: u32, tint: [u8; 3]) {
    let img = image::RgbaImage::from_fn(w, h, |x, y| {
        let (dx, dy) = ((x as f64 + 0.5) / w as f64 - 0.5, (y as f64 + 0.5) / h as f64 - 0.5);
        let r = (dx * dx / 0.16 + dy * dy / 0.12).sqrt();
        let a = ((1.0 - r) * 12.0).clamp(0.0, 1.0);
        let stripe = if (x / 6 + y / 9) % 2 == 0 { 40 } else { 0 };
        image::Rgba([tint[0].saturating_add(stripe), tint[1], tint[2].saturating_sub(stripe), (a * 255.0).round() as u8])
    });
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    img.save(path).unwrap();
}

/// A smooth synthetic background photo.
pub fn write_background(path: &Path, w: u32, h: u32) {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x % 256) as u8, (y % 256) as u8, ((x + y) % 200) as u8]));
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    img.save(path).unwrap();
}

/// Runs `python3 script args…`, panicking with its output on failure.
pub fn python(script: &Path, args: &[&str]) -> String {
    let o = Command::new("python3").arg(script).args(args).output().expect("running python3");
    assert!(
        o.status.success(),
        "{} failed\nstdout: {}\nstderr: {}",
        script.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}
