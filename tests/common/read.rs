//! Reading what arsynth wrote, independently of the crate (but for the pixel decoders its
//! facade exposes): JSON, file listings, frames, and DESIGN.md's projection and box written out.

use serde_json::Value;
use std::path::{Path, PathBuf};

/// A JSON file the CLI wrote, parsed (panicking with its path when it cannot be read).
pub fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// Every file below `dir` with its bytes, by path.
pub fn files_and_bytes(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    files_under(dir).into_iter().map(|p| (p.clone(), std::fs::read(&p).unwrap())).collect()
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

pub struct FrameData {
    pub dir: PathBuf,
    pub labels: Value,
    pub width: usize,
    pub height: usize,
    pub mask: Vec<u16>,
    pub nocs: Vec<[f32; 3]>,
    pub depth: Vec<f32>,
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

/// Asserts that a dataset holds objects partly hidden by others and objects cut by the edge.
pub fn assert_occluded_and_truncated(out: &Path) {
    let objects: Vec<Value> = frames(out).iter().flat_map(|f| f.labels["objects"].as_array().unwrap().clone()).collect();
    assert!(objects.iter().any(|o| f(&o["visibility"]) < 0.99), "some object is partly hidden");
    assert!(objects.iter().any(|o| o["truncated"] == true), "some object is cut by the image edge");
}

/// A copy of the dataset `from` at `to`, all but its check report (`check/`).
pub fn copy_tree(from: &Path, to: &Path) {
    for f in files_under(from) {
        let rel = f.strip_prefix(from).unwrap();
        if rel.starts_with("check") {
            continue;
        }
        let dst = to.join(rel);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::copy(&f, &dst).unwrap();
    }
}
