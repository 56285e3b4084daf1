//! nerfstudio / instant-ngp `transforms.json`, which `ns-process-data` writes for Polycam,
//! Record3D, KIRI, Metashape and COLMAP captures: intrinsics global or per frame (`fl_x
//! fl_y cx cy w h`, OpenCV distortion `k1 k2 p1 p2`, `camera_model`), `frames[].file_path`
//! with or without an extension (as instant-ngp and TensoRF accept), `transform_matrix`
//! camera-to-world in OpenGL axes (x right, y up, looking along −z: ARKit's), optional
//! `depth_file_path` (16-bit millimetres), `ply_file_path` (a point cloud) and
//! `applied_transform`. The world is whatever made the poses: COLMAP's is neither metric nor
//! gravity-aligned, so `import-capture` finds up from the dominant plane and takes the scale
//! from the user.

use super::super::{poses, Capture, CaptureFrame, DepthSource, Distortion, ImageSource};
use super::{image_size, numbers, Format, IMAGE_EXTENSIONS};
use crate::conventions::Intrinsics;
use anyhow::{bail, Context, Result};
use glam::DVec3;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Camera models whose distortion arsynth takes (OpenCV's radial-tangential, or none).
const MODELS: [&str; 4] = ["OPENCV", "PINHOLE", "SIMPLE_PINHOLE", "SIMPLE_RADIAL"];

pub(crate) fn read(path: &Path) -> Result<Capture> {
    let file = if path.is_dir() { path.join("transforms.json") } else { path.to_path_buf() };
    let base = file.parent().unwrap_or(Path::new(".")).to_path_buf();
    let json: Value = serde_json::from_slice(&std::fs::read(&file).with_context(|| format!("reading {}", file.display()))?)
        .with_context(|| format!("parsing {}", file.display()))?;
    let Some(list) = json["frames"].as_array() else {
        bail!("{} has no `frames` list", file.display());
    };
    let mut notes = Vec::new();
    let mut frames = Vec::with_capacity(list.len());
    for (i, f) in list.iter().enumerate() {
        let what = format!("{} frame {i}", file.display());
        frames.push(read_frame(&json, f, &base, &what)?);
    }
    if json.get("applied_transform").is_some() {
        notes.push("applied_transform: the poses already hold it (nerfstudio applies it to them); it is not applied again".into());
    }
    if frames.iter().any(|f| f.depth.is_some()) {
        notes.push(
            "depth_file_path: read as 16-bit millimetres; its unit must match the poses' (use --metres-per-unit for COLMAP poses)".into(),
        );
    }
    let points = match json.get("ply_file_path").and_then(Value::as_str) {
        Some(ply) => Some(read_ply_points(&base.join(ply)).with_context(|| format!("{}: ply_file_path", file.display()))?),
        None => None,
    };
    let source = format!("transforms.json capture ({} frames)", frames.len());
    Ok(Capture { format: Format::Transforms, frames, arkit_world: false, points, notes, source, seen_from: None, scratch: None })
}

/// A number of the frame, else of the file (per-frame intrinsics win).
fn field(json: &Value, frame: &Value, key: &str) -> Option<f64> {
    frame.get(key).and_then(Value::as_f64).or_else(|| json.get(key).and_then(Value::as_f64))
}

fn read_frame(json: &Value, f: &Value, base: &Path, what: &str) -> Result<CaptureFrame> {
    let file_path = f["file_path"].as_str().with_context(|| format!("{what}: no file_path"))?;
    let image = resolve_image(base, file_path).with_context(|| what.to_string())?;
    let size = image_size(&image)?;
    let get = |k: &str| field(json, f, k);
    let (fx, fy) = focal_lengths(&get, size).with_context(|| format!("{what}: no fl_x, and no camera_angle_x to find it from"))?;
    let k = Intrinsics { fx, fy, cx: get("cx").unwrap_or(size.0 as f64 / 2.0), cy: get("cy").unwrap_or(size.1 as f64 / 2.0) };
    if !k.is_valid() {
        bail!("{what}: intrinsics fl_x {fx}, fl_y {fy}, cx {}, cy {} are not a finite K", k.cx, k.cy);
    }
    if let (Some(w), Some(h)) = (get("w"), get("h")) {
        if (w.round() as u32, h.round() as u32) != size {
            bail!("{what}: {} is {}×{}, but the intrinsics are for {w}×{h}", image.display(), size.0, size.1);
        }
    }
    let model = f.get("camera_model").or(json.get("camera_model")).and_then(Value::as_str).unwrap_or("OPENCV");
    if f.get("is_fisheye").or(json.get("is_fisheye")).and_then(Value::as_bool) == Some(true) || model.contains("FISHEYE") {
        bail!("{what}: a fisheye camera (is_fisheye / {model}) is not supported (OpenCV's k1 k2 p1 p2 only): undistort the frames first");
    }
    if !MODELS.contains(&model) {
        bail!("{what}: camera_model {model} is not supported (arsynth takes {MODELS:?}): undistort the frames first");
    }
    if ["k3", "k4"].iter().any(|k| get(k).is_some_and(|v| v != 0.0)) {
        bail!("{what}: k3/k4 distortion is not supported (OpenCV's k1 k2 p1 p2 only): undistort the frames first");
    }
    let d = Distortion {
        k1: get("k1").unwrap_or(0.0),
        k2: get("k2").unwrap_or(0.0),
        p1: get("p1").unwrap_or(0.0),
        p2: get("p2").unwrap_or(0.0),
    };
    let pose = poses::from_row_major(&numbers(&f["transform_matrix"], &format!("{what}: transform_matrix"))?)
        .with_context(|| format!("{what}: transform_matrix must be 4×4"))?;
    let depth = f.get("depth_file_path").and_then(Value::as_str).map(|d| DepthSource::PngMm { depth: base.join(d), confidence: None });
    Ok(CaptureFrame {
        image: Some(ImageSource::File(image)),
        timestamp: f.get("timestamp").and_then(Value::as_f64).unwrap_or(0.0),
        size,
        k,
        distortion: (!d.is_zero()).then_some(d),
        world_from_camera: poses::clean(pose, what)?,
        depth,
        exposure_s: None,
    })
}

/// `fl_x`/`fl_y`, or from the fields of view `camera_angle_x`/`camera_angle_y` (radians across
/// the image, as the NeRF-synthetic and instant-ngp files give them): f = w/2 / tan(angle/2).
/// A missing `fl_y` (or `camera_angle_y`) means square pixels.
fn focal_lengths(get: &dyn Fn(&str) -> Option<f64>, size: (u32, u32)) -> Option<(f64, f64)> {
    let from_angle = |key: &str, side: u32| get(key).map(|a| 0.5 * side as f64 / (0.5 * a).tan());
    let fx = get("fl_x").or_else(|| from_angle("camera_angle_x", size.0))?;
    Some((fx, get("fl_y").or_else(|| from_angle("camera_angle_y", size.1)).unwrap_or(fx)))
}

/// `file_path` as written, or with an image extension when it has none that exists (as
/// instant-ngp and TensoRF accept `train/0002` for `train/0002.png`).
fn resolve_image(base: &Path, file_path: &str) -> Result<PathBuf> {
    let p = base.join(file_path);
    if p.is_file() {
        return Ok(p);
    }
    for ext in IMAGE_EXTENSIONS {
        let with = base.join(format!("{file_path}.{ext}"));
        if with.is_file() {
            return Ok(with);
        }
    }
    bail!("file_path {file_path:?}: no image {} (nor with .{})", p.display(), IMAGE_EXTENSIONS.join(", ."))
}

/// The vertices of a PLY point cloud (ASCII or binary little-endian; `x y z` float or double).
fn read_ply_points(path: &Path) -> Result<Vec<DVec3>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let end = bytes.windows(11).position(|w| w == b"end_header\n").context("no end_header")? + 11;
    let header = String::from_utf8_lossy(&bytes[..end]);
    let mut count = 0usize;
    let mut props: Vec<(String, String)> = Vec::new();
    let mut in_vertex = false;
    let mut binary = false;
    let mut elements = 0;
    for line in header.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.as_slice() {
            ["format", f, ..] => {
                binary = *f == "binary_little_endian";
                if !binary && *f != "ascii" {
                    bail!("{}: PLY format {f} is not read (ascii or binary_little_endian)", path.display());
                }
            }
            ["element", "vertex", n] => {
                if elements > 0 {
                    bail!("{}: the vertex element is not the PLY's first", path.display());
                }
                count = n.parse().context("vertex count")?;
                in_vertex = true;
                elements += 1;
            }
            ["element", ..] => {
                in_vertex = false;
                elements += 1;
            }
            ["property", ty, name] if in_vertex => props.push((ty.to_string(), name.to_string())),
            _ => {}
        }
    }
    let index = |n: &str| props.iter().position(|(_, p)| p == n).with_context(|| format!("no vertex property {n}"));
    let (ix, iy, iz) = (index("x")?, index("y")?, index("z")?);
    if let Some(i) = [ix, iy, iz].into_iter().find(|&i| !matches!(props[i].0.as_str(), "float" | "float32" | "double" | "float64")) {
        bail!("{}: vertex property {} is {}; x, y and z must be float or double", path.display(), props[i].1, props[i].0);
    }
    let size = |t: &str| match t {
        "double" | "float64" | "int64" | "uint64" => 8,
        "float" | "float32" | "int" | "int32" | "uint" | "uint32" => 4,
        "short" | "int16" | "ushort" | "uint16" => 2,
        _ => 1,
    };
    let mut points = Vec::with_capacity(count);
    if binary {
        let stride: usize = props.iter().map(|(t, _)| size(t)).sum();
        let offset = |i: usize| props[..i].iter().map(|(t, _)| size(t)).sum::<usize>();
        let value = |row: &[u8], i: usize| -> f64 {
            let o = offset(i);
            match size(&props[i].0) {
                8 => f64::from_le_bytes(row[o..o + 8].try_into().unwrap()),
                _ => f32::from_le_bytes(row[o..o + 4].try_into().unwrap()) as f64,
            }
        };
        for row in bytes[end..].chunks_exact(stride).take(count) {
            points.push(DVec3::new(value(row, ix), value(row, iy), value(row, iz)));
        }
    } else {
        for line in String::from_utf8_lossy(&bytes[end..]).lines().take(count) {
            let v: Vec<f64> = line.split_whitespace().filter_map(|t| t.parse().ok()).collect();
            if v.len() > ix.max(iy).max(iz) {
                points.push(DVec3::new(v[ix], v[iy], v[iz]));
            }
        }
    }
    if points.is_empty() {
        bail!("{}: no vertices", path.display());
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nerf_synthetic_file_gives_its_focal_length_as_a_field_of_view() {
        let dir = tempfile::tempdir().unwrap();
        image::RgbImage::new(80, 60).save(dir.path().join("r_0.png")).unwrap();
        let angle = 2.0 * (40.0f64 / 100.0).atan(); // fx = 100 px over 80 px
        let frame = r#"{"file_path": "./r_0", "transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]]}"#;
        let json = format!(r#"{{"camera_angle_x": {angle}, "frames": [{frame}]}}"#);
        std::fs::write(dir.path().join("transforms.json"), json).unwrap();
        let c = read(&dir.path().join("transforms.json")).unwrap();
        let k = c.frames[0].k;
        assert!((k.fx - 100.0).abs() < 1e-9 && (k.fy - 100.0).abs() < 1e-9 && k.cx == 40.0 && k.cy == 30.0, "{k:?}");
        // Neither fl_x nor camera_angle_x: refused by name.
        std::fs::write(dir.path().join("transforms.json"), format!(r#"{{"frames": [{frame}]}}"#)).unwrap();
        let e = format!("{:#}", read(&dir.path().join("transforms.json")).err().unwrap());
        assert!(e.contains("frame 0") && e.contains("camera_angle_x"), "{e}");
        // colmap2nerf's fisheye models: refused, not undistorted as OpenCV's.
        std::fs::write(
            dir.path().join("transforms.json"),
            format!(r#"{{"fl_x": 50, "is_fisheye": true, "k1": 0.1, "frames": [{frame}]}}"#),
        )
        .unwrap();
        let e = format!("{:#}", read(&dir.path().join("transforms.json")).err().unwrap());
        assert!(e.contains("fisheye"), "{e}");
    }
}
