//! `import-capture` end to end, in every format it reads: captures written by `make-assets
//! --capture` (arsynth's own renders of a known scene, with LiDAR-like depth, float32 poses
//! and GPS planted in the JSONs and the JPEGs), imported as a user would, and the scene
//! compared with the truth the capture was made from (`truth.json`): the floor's height and
//! level, the real objects left out of it, the light, the poses and intrinsics (known points
//! project to the same pixels), the frames; no location in anything written.

mod common;

use common::*;
use glam::{DMat3, DMat4, DVec2, DVec3};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

/// `make-assets --capture FORMAT --out DIR --frames N [--size S]`: the capture's path and
/// its truth.
fn make_capture(dir: &Path, format: &str, frames: usize, size: Option<&str>) -> (PathBuf, Value) {
    let out = dir.join(format!("{format}-capture"));
    let frames = frames.to_string();
    let mut args = vec!["make-assets", "--capture", format, "--out", out.to_str().unwrap(), "--frames", &frames];
    if let Some(s) = size {
        args.extend(["--size", s]);
    }
    assert_ok(&arsynth(&args));
    let truth = json(&out.join("truth.json"));
    (out.join(truth["capture"].as_str().unwrap()), truth)
}

fn import(capture: &Path, scene: &Path, extra: &[&str]) -> Output {
    let mut args = vec!["import-capture", capture.to_str().unwrap(), "--out", scene.to_str().unwrap(), "--quiet"];
    args.extend_from_slice(extra);
    arsynth(&args)
}

fn rows4(v: &Value) -> DMat4 {
    let r: Vec<f64> = v.as_array().unwrap().iter().flat_map(|row| row.as_array().unwrap().iter().map(f)).collect();
    DMat4::from_cols_array(&std::array::from_fn(|k| r[(k % 4) * 4 + k / 4]))
}

fn k_of(v: &Value) -> [f64; 4] {
    let m: Vec<f64> = v.as_array().unwrap().iter().flat_map(|row| row.as_array().unwrap().iter().map(f)).collect();
    [m[0], m[4], m[2], m[5]]
}

/// The pixel of world point `p` in a camera (ARKit axes: looking along −z, image y down).
fn pixel(k: [f64; 4], world_from_camera: &DMat4, p: DVec3) -> DVec2 {
    let c = world_from_camera.inverse().transform_point3(p);
    DVec2::new(k[0] * c.x / -c.z + k[2], -k[1] * c.y / -c.z + k[3])
}

/// truth = scale · rotation · scene + shift, from the matched frames: the rotation from the
/// cameras' rotations (a mean, made a rotation), the scale and shift from their centres.
struct Alignment {
    rotation: DMat3,
    scale: f64,
    shift: DVec3,
}

impl Alignment {
    fn of(truth: &[DMat4], scene: &[DMat4]) -> Alignment {
        let mut sum = nalgebra::Matrix3::<f64>::zeros();
        for (t, s) in truth.iter().zip(scene) {
            let r = DMat3::from_mat4(*t) * DMat3::from_mat4(*s).transpose();
            sum += nalgebra::Matrix3::from_column_slice(&r.to_cols_array());
        }
        let svd = sum.svd(true, true);
        let mut r = svd.u.unwrap() * svd.v_t.unwrap();
        if r.determinant() < 0.0 {
            r = -r;
        }
        let rotation = DMat3::from_cols_array(&std::array::from_fn(|i| r.as_slice()[i]));
        let (a, b): (Vec<DVec3>, Vec<DVec3>) = scene.iter().zip(truth).map(|(s, t)| (s.w_axis.truncate(), t.w_axis.truncate())).unzip();
        let (ca, cb) = (a.iter().sum::<DVec3>() / a.len() as f64, b.iter().sum::<DVec3>() / b.len() as f64);
        let num: f64 = a.iter().zip(&b).map(|(p, q)| (rotation * (*p - ca)).dot(*q - cb)).sum();
        let den: f64 = a.iter().map(|p| (*p - ca).length_squared()).sum();
        let scale = num / den;
        Alignment { rotation, scale, shift: cb - rotation * ca * scale }
    }

    fn to_scene(&self, p: DVec3) -> DVec3 {
        self.rotation.transpose() * (p - self.shift) / self.scale
    }
}

fn inside(p: DVec2, poly: &[DVec2]) -> bool {
    let mut c = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            c = !c;
        }
    }
    c
}

fn polygon(v: &Value) -> Vec<DVec2> {
    v.as_array().unwrap().iter().map(|p| DVec2::new(f(&p[0]), f(&p[1]))).collect()
}

/// A scene plane's free surface at world (x, z): inside its boundary, outside its holes
/// (its frame is a translation, as the importer writes it; checked).
fn free(plane: &Value, xz: DVec2) -> bool {
    let m = rows4(&plane["world_from_plane"]);
    assert!(
        (DMat3::from_mat4(m) - DMat3::IDENTITY).to_cols_array().iter().all(|v| v.abs() < 1e-12),
        "an imported plane is level in its world"
    );
    let local = xz - DVec2::new(m.w_axis.x, m.w_axis.z);
    inside(local, &polygon(&plane["boundary"]))
        && !plane["holes"].as_array().is_some_and(|hs| hs.iter().any(|h| inside(local, &polygon(h))))
}

/// What an import's scene is checked against the truth for, and how closely.
struct Tolerance {
    height_m: f64,
    level_deg: f64,
    /// Share of the clear surface seen close up that must be free: all but the edges for
    /// depth; what triangulated points cover without it (80 % on the table-top capture).
    free_share: f64,
}

/// The imported scene against the capture's truth; the alignment found.
fn check_scene(scene_dir: &Path, truth: &Value, tol: Tolerance) -> Alignment {
    let scene = json(&scene_dir.join("scene.json"));
    let frames = scene["frames"].as_array().unwrap();
    let truth_frames = truth["frames"].as_array().unwrap();
    assert_eq!(frames.len(), truth_frames.len(), "every imaged frame imported");
    let scene_poses: Vec<DMat4> = frames.iter().map(|f| rows4(&f["world_from_camera"])).collect();
    let truth_poses: Vec<DMat4> = truth_frames.iter().map(|f| rows4(&f["world_from_camera"])).collect();
    let align = Alignment::of(&truth_poses, &scene_poses);
    assert!((align.scale - 1.0).abs() < 0.06, "metric: scale {}", align.scale);
    for (i, (t, s)) in truth_poses.iter().zip(&scene_poses).enumerate() {
        let r = align.rotation * DMat3::from_mat4(*s);
        let err = (r - DMat3::from_mat4(*t)).to_cols_array().iter().fold(0.0f64, |e, v| e.max(v.abs()));
        assert!(err < 1e-5, "frame {i}: camera rotation off by {err} (axes conventions?)");
    }
    // Known points (the corners of what stands on the surface) project to the same pixels.
    let corners: Vec<DVec3> = truth["standing"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|b| {
            let (lo, hi) = (DVec3::from_array(vec3(&b["min"])), DVec3::from_array(vec3(&b["max"])));
            (0..8).map(move |c| DVec3::new([lo.x, hi.x][c & 1], [lo.y, hi.y][(c >> 1) & 1], [lo.z, hi.z][c >> 2]))
        })
        .collect();
    let mut worst = 0.0f64;
    for (i, (tf, sf)) in truth_frames.iter().zip(frames).enumerate() {
        let size = |v: &Value| (f(&v[0]), f(&v[1]));
        let (tw, th) = size(&tf["size"]);
        let img = image::image_dimensions(scene_dir.join(sf["image"].as_str().unwrap())).unwrap();
        let (sx, sy) = (img.0 as f64 / tw, img.1 as f64 / th);
        let tk = k_of(&tf["intrinsics"]);
        let tk = [tk[0] * sx, tk[1] * sy, tk[2] * sx, tk[3] * sy];
        for p in &corners {
            let c = truth_poses[i].inverse().transform_point3(*p);
            if c.z > -0.2 {
                continue;
            }
            let want = pixel(tk, &truth_poses[i], *p);
            let got = pixel(k_of(&sf["intrinsics"]), &scene_poses[i], align.to_scene(*p));
            worst = worst.max((want - got).length());
        }
    }
    assert!(worst < 0.05, "known points project {worst} px from where the truth puts them");
    // The floor (the table top): its height below every camera and its level.
    let plane = &scene["planes"][0];
    let h = rows4(&plane["world_from_plane"]).w_axis.y;
    let up = align.rotation * DVec3::Y;
    let off_level = up.angle_between(DVec3::Y).to_degrees();
    assert!(off_level < tol.level_deg, "the found plane is {off_level:.2}° off level");
    let surface_y = f(&truth["surface"]["y"]);
    let worst_height = truth_poses
        .iter()
        .zip(&scene_poses)
        .map(|(t, s)| ((t.w_axis.y - surface_y) - (s.w_axis.y - h) * align.scale).abs())
        .fold(0.0, f64::max);
    assert!(worst_height < tol.height_m, "a camera's height above the found plane is {worst_height:.4} m off");
    // What stands on it is not free surface; the floor around it in view mostly is.
    let margin = 0.1;
    let mut standing_free = Vec::new();
    let mut near_free = (0, 0);
    for b in truth["standing"].as_array().unwrap() {
        // Under it: a centimetre inside its faces.
        let (lo, hi) = (vec3(&b["min"]).map(|v| v + 0.01), vec3(&b["max"]).map(|v| v - 0.01));
        let steps = |a: f64, b: f64| ((b - a) / 0.02).ceil() as usize;
        for i in 0..=steps(lo[0], hi[0]) {
            for j in 0..=steps(lo[2], hi[2]) {
                let p = DVec3::new((lo[0] + 0.02 * i as f64).min(hi[0]), surface_y, (lo[2] + 0.02 * j as f64).min(hi[2]));
                let s = align.to_scene(p);
                if free(plane, DVec2::new(s.x, s.z)) {
                    standing_free.push(p);
                }
            }
        }
    }
    assert!(
        standing_free.is_empty(),
        "{} points under real objects are free surface, e.g. {:?}",
        standing_free.len(),
        standing_free.first()
    );
    let (lo, hi) = (
        DVec2::from_array([f(&truth["surface"]["min_xz"][0]), f(&truth["surface"]["min_xz"][1])]),
        DVec2::from_array([f(&truth["surface"]["max_xz"][0]), f(&truth["surface"]["max_xz"][1])]),
    );
    let blocks: Vec<([f64; 3], [f64; 3])> =
        truth["standing"].as_array().unwrap().iter().map(|b| (vec3(&b["min"]), vec3(&b["max"]))).collect();
    for i in 0..60 {
        for j in 0..60 {
            let xz = lo + (hi - lo) * DVec2::new((i as f64 + 0.5) / 60.0, (j as f64 + 0.5) / 60.0);
            let clear =
                blocks.iter().all(|(a, b)| xz.x < a[0] - margin || xz.x > b[0] + margin || xz.y < a[2] - margin || xz.y > b[2] + margin);
            let edge = xz.x < lo.x + margin || xz.x > hi.x - margin || xz.y < lo.y + margin || xz.y > hi.y - margin;
            let p = DVec3::new(xz.x, surface_y, xz.y);
            // Seen close up, near the middle of a frame.
            let seen = truth_poses.iter().zip(truth_frames).any(|(m, tf)| {
                let c = m.inverse().transform_point3(p);
                let (w, h) = (f(&tf["size"][0]), f(&tf["size"][1]));
                let px = pixel(k_of(&tf["intrinsics"]), m, p);
                c.z < 0.0 && c.length() < 2.5 && (px.x - w / 2.0).abs() < w * 0.35 && (px.y - h / 2.0).abs() < h * 0.35
            });
            if clear && !edge && seen {
                let s = align.to_scene(p);
                near_free.0 += free(plane, DVec2::new(s.x, s.z)) as usize;
                near_free.1 += 1;
            }
        }
    }
    assert!(
        near_free.1 > 50 && near_free.0 as f64 >= tol.free_share * near_free.1 as f64,
        "only {} of {} clear surface points seen close up are free",
        near_free.0,
        near_free.1
    );
    println!(
        "free surface: {} of {} clear surface points seen close up ({:.0} %)",
        near_free.0,
        near_free.1,
        100.0 * near_free.0 as f64 / near_free.1 as f64
    );
    // The light the frames were rendered under, estimated back.
    let (lm, kelvin) = (f(&truth["light"]["ambient_intensity"]), f(&truth["light"]["ambient_color_temperature"]));
    for (i, fr) in frames.iter().enumerate() {
        let (e_lm, e_k) = (f(&fr["light"]["ambient_intensity"]), f(&fr["light"]["ambient_color_temperature"]));
        assert!(
            (e_lm / lm - 1.0).abs() < 0.2 && (e_k - kelvin).abs() < 500.0,
            "frame {i}: light {e_lm} lm {e_k} K, truth {lm} lm {kelvin} K"
        );
    }
    align
}

/// No file under `dir` holds the capture's location: neither its numbers (the JSONs' fields,
/// XMP) nor an EXIF block (where GPS tags live).
fn assert_no_location(dir: &Path, truth: &Value) {
    let numbers: Vec<String> = ["latitude", "longitude", "altitude"].iter().map(|k| format!("{}", f(&truth["gps"][k]))).collect();
    for (path, bytes) in files_and_bytes(dir) {
        for n in &numbers {
            assert!(!bytes.windows(n.len()).any(|w| w == n.as_bytes()), "{} holds the capture's location {n}", path.display());
        }
        for marker in [&b"Exif\0\0"[..], b"GPSLatitude", b"GPSLongitude"] {
            assert!(!bytes.windows(marker.len()).any(|w| w == marker), "{} holds {:?}", path.display(), String::from_utf8_lossy(marker));
        }
    }
}

const METRIC: Tolerance = Tolerance { height_m: 0.01, level_deg: 1.0, free_share: 0.85 };

#[test]
fn a_3d_scanner_app_export_becomes_a_scene_generate_and_check_accept() {
    let dir = tempfile::tempdir().unwrap();
    let (capture, truth) = make_capture(dir.path(), "scannerapp", 16, None);
    // The planted location really is in the export.
    assert!(std::fs::read_to_string(capture.join("frame_00000.json")).unwrap().contains("47.376887"));
    let jpeg = std::fs::read(capture.join("frame_00000.jpg")).unwrap();
    assert!(jpeg.windows(6).any(|w| w == b"Exif\0\0"));
    let scene = dir.path().join("scenes/corridor");
    let out = import(&capture, &scene, &["--size", "640x480"]);
    assert_ok(&out);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains("8 of 8 frames with images, 640×480") && said.contains("8 of 16 frames have no JPEG") && said.contains("1 hole"),
        "{said}"
    );
    assert!(scene.join("corridor.import.png").exists());
    let align = check_scene(&scene, &truth, METRIC);
    // ARKit's world is kept as it is.
    assert!((align.rotation - DMat3::IDENTITY).to_cols_array().iter().all(|v| v.abs() < 1e-5) && align.shift.length() < 1e-4);
    // Shoes on it: check passes, every shoe stands on free surface, the capture's LiDAR
    // agrees (the held-out check of ../shared).
    let data = dir.path().join("data");
    assert_ok(&arsynth(&[
        "generate",
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
        "--quiet",
        "--sequences",
        "8",
        "--frames",
        "8",
    ]));
    let check = arsynth(&["check", data.to_str().unwrap(), "--quiet"]);
    assert_ok(&check);
    assert!(String::from_utf8_lossy(&check.stdout).contains("no self-consistency violations"));
    let plane = json(&scene.join("scene.json"))["planes"][0].clone();
    let mut shoes = 0;
    for frame in frames(&data) {
        for o in frame.labels["objects"].as_array().unwrap() {
            let t = vec3(&o["world_translation"]);
            assert!(free(&plane, DVec2::new(t[0], t[2])), "a shoe at {t:?} off the free floor");
            shoes += 1;
        }
    }
    assert!(shoes > 0);
    assert_hidden_behind_real_objects(&data, &truth);
    assert_no_location(&scene, &truth);
    assert_no_location(&data, &truth);
}

/// Where a ray from the camera meets one of the truth's standing boxes (the bin, the walls)
/// nearer than any part of a shoe's box, that shoe is not in the mask: the real object the
/// scene's obstacle stands for hides it. Checked per pixel against the truth's boxes, not
/// the scene's prisms; there must be such pixels to check.
fn assert_hidden_behind_real_objects(data: &Path, truth: &Value) {
    let boxes: Vec<(DVec3, DVec3)> = truth["standing"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| (DVec3::from_array(vec3(&s["min"])), DVec3::from_array(vec3(&s["max"]))))
        .collect();
    // Depth (along the camera's −z) where the ray `dir` (camera z = −1) from `eye` enters a box.
    let enters = |eye: DVec3, dir: DVec3| {
        boxes
            .iter()
            .filter_map(|(lo, hi)| {
                let (a, b) = ((*lo - eye) / dir, (*hi - eye) / dir);
                let (near, far) = (a.min(b).max_element(), a.max(b).min_element());
                (near <= far && far > 0.0).then_some(near.max(0.0))
            })
            .fold(f64::INFINITY, f64::min)
    };
    let (mut hidden, mut shown_behind) = (0usize, 0usize);
    for fr in frames(data) {
        let k = intrinsics(&fr.labels);
        let m = rows4(&fr.labels["camera"]["world_from_camera"]);
        let (eye, rot) = (m.w_axis.truncate(), DMat3::from_mat4(m));
        for o in fr.labels["objects"].as_array().unwrap() {
            let id = o["id"].as_u64().unwrap() as u16;
            let nearest = box_keypoints(o).iter().map(|p| -p[2]).fold(f64::INFINITY, f64::min);
            // Over the shoe's projected box: where it would be seen.
            let b: Vec<f64> = o["bbox_projected"].as_array().unwrap().iter().map(f).collect();
            let span = |lo: f64, hi: f64, n: usize| (lo.max(0.0) as usize)..(hi.ceil().max(0.0) as usize).min(n);
            for v in span(b[1], b[3], fr.height) {
                for u in span(b[0], b[2], fr.width) {
                    let ray = DVec3::new((u as f64 + 0.5 - k[2]) / k[0], -(v as f64 + 0.5 - k[3]) / k[1], -1.0);
                    if enters(eye, rot * ray) < nearest - 0.02 {
                        hidden += 1;
                        shown_behind += (fr.mask[v * fr.width + u] == id) as usize;
                    }
                }
            }
        }
    }
    println!("behind real objects: {shown_behind} of {hidden} shoe pixels shown");
    assert!(hidden > 500, "only {hidden} pixels where a real object stands in front of a shoe: nothing was checked");
    assert!(shown_behind * 500 <= hidden, "{shown_behind} of {hidden} pixels of shoes behind real objects are in the mask");
}

#[test]
#[ignore = "needs ../shared"]
fn the_held_out_capture_check_passes_on_an_imported_corridor() {
    let tool = shared().join("tools/capture_check.py");
    require_python("numpy, PIL", "pip install numpy pillow");
    let dir = tempfile::tempdir().unwrap();
    let (capture, _) = make_capture(dir.path(), "scannerapp", 12, None);
    let (scene, data) = (dir.path().join("corridor"), dir.path().join("data"));
    assert_ok(&import(&capture, &scene, &["--size", "640x480"]));
    assert_ok(&arsynth(&[
        "generate",
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
        "--quiet",
        "--sequences",
        "3",
        "--frames",
        "6",
    ]));
    let said = python(&tool, &[capture.to_str().unwrap(), scene.to_str().unwrap(), data.to_str().unwrap()]);
    assert!(said.starts_with("capture:") && said.contains(" 0 inside a real object"), "{said}");
}

#[test]
fn a_record3d_r3d_imports_its_lzfse_depth_and_quaternion_poses() {
    let dir = tempfile::tempdir().unwrap();
    let (capture, truth) = make_capture(dir.path(), "record3d", 14, Some("640x480"));
    assert!(capture.extension().unwrap() == "r3d");
    let scene = dir.path().join("r3d");
    let out = import(&capture, &scene, &[]);
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("2 poses have no rgbd/N.jpg"), "{}", String::from_utf8_lossy(&out.stdout));
    check_scene(&scene, &truth, METRIC);
    assert_no_location(&scene, &truth);
}

#[test]
fn a_stray_scanner_video_is_decoded_by_ffmpeg_and_refused_clearly_without_it() {
    let dir = tempfile::tempdir().unwrap();
    let (capture, truth) = make_capture(dir.path(), "stray", 12, Some("640x480"));
    assert!(capture.join("rgb.mp4").exists(), "make-assets encodes the video with ffmpeg (CI installs it)");
    // Without ffmpeg on the PATH: what to install, or how to extract the frames.
    let scene = dir.path().join("stray");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_arsynth"))
        .args(["import-capture", capture.to_str().unwrap(), "--out", scene.to_str().unwrap(), "--quiet"])
        .env("PATH", dir.path())
        .output()
        .unwrap();
    let e = stderr(&out);
    assert!(!out.status.success() && e.contains("needs ffmpeg") && e.contains("apt-get install ffmpeg") && e.contains("rgb.mp4"), "{e}");
    assert!(!scene.exists());
    assert_ok(&import(&capture, &scene, &[]));
    check_scene(&scene, &truth, METRIC);
    // The capture was only read.
    assert!(!capture.join("rgb").exists());
}

#[test]
fn an_arkitscenes_capture_in_a_z_up_world_is_turned_y_up() {
    let dir = tempfile::tempdir().unwrap();
    let (capture, truth) = make_capture(dir.path(), "arkitscenes", 14, None);
    let scene = dir.path().join("arkitscenes");
    let out = import(&capture, &scene, &[]);
    assert_ok(&out);
    assert!(String::from_utf8_lossy(&out.stdout).contains("up from the dominant plane"));
    // Its world is z-up (the truth's y-up turned): imported, it is the truth's again, up to
    // where the origin is.
    let align = check_scene(&scene, &truth, METRIC);
    assert!(align.rotation.y_axis.y > 0.99999, "{:?}", align.rotation);
}

#[test]
fn a_depthless_colmap_table_top_needs_the_camera_height_and_then_finds_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let (capture, truth) = make_capture(dir.path(), "transforms", 30, Some("640x480"));
    let scene = dir.path().join("table");
    // Non-metric: refused without the scale, and nothing written.
    let out = import(&capture, &scene, &[]);
    let e = stderr(&out);
    assert!(!out.status.success() && e.contains("--camera-height") && e.contains("--metres-per-unit") && e.contains("scale"), "{e}");
    assert!(!scene.exists());
    let height = f(&truth["camera_height_m"]);
    let out = import(&capture, &scene, &["--camera-height", &height.to_string()]);
    assert_ok(&out);
    let align = check_scene(&scene, &truth, Tolerance { height_m: 0.02, level_deg: 2.0, free_share: 0.75 });
    assert!((align.scale - 1.0).abs() < 0.02, "scale {}", align.scale);
    // The frames are undistorted back to the pinhole renders (the truth's), not left bent.
    let scene_json = json(&scene.join("scene.json"));
    let grey = |p: &Path| image::open(p).unwrap().to_luma8();
    for (i, fr) in scene_json["frames"].as_array().unwrap().iter().enumerate().step_by(7) {
        let name = format!("frame_{:05}.png", i + 1);
        let (got, pinhole, bent) = (
            grey(&scene.join(fr["image"].as_str().unwrap())),
            grey(&capture.parent().unwrap().join("truth").join(&name)),
            grey(&capture.parent().unwrap().join("images").join(&name)),
        );
        let diff = |a: &image::GrayImage, b: &image::GrayImage| {
            let (w, h) = a.dimensions();
            let (mut sum, mut n) = (0.0, 0);
            for y in h / 8..h * 7 / 8 {
                for x in w / 8..w * 7 / 8 {
                    sum += (a.get_pixel(x, y).0[0] as f64 - b.get_pixel(x, y).0[0] as f64).abs();
                    n += 1;
                }
            }
            sum / n as f64
        };
        let (to_truth, to_bent) = (diff(&got, &pinhole), diff(&got, &bent));
        assert!(
            to_truth < 6.0 && to_truth < 0.6 * to_bent,
            "frame {i}: {to_truth:.1} levels from the pinhole render, {to_bent:.1} from the distorted input"
        );
    }
    // --metres-per-unit sets the same scale.
    let scene2 = dir.path().join("table2");
    let mpu = (1.0 / 3.7f64).to_string();
    assert_ok(&import(&capture, &scene2, &["--metres-per-unit", &mpu]));
    check_scene(&scene2, &truth, Tolerance { height_m: 0.02, level_deg: 2.0, free_share: 0.75 });
}

#[test]
fn bad_captures_are_refused_by_name_and_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let (capture, _) = make_capture(dir.path(), "scannerapp", 6, Some("320x240"));
    let scenes = dir.path().join("scenes");
    let refused = |cap: &Path, want: &[&str]| {
        let scene = scenes.join("bad");
        let out = import(cap, &scene, &[]);
        let e = stderr(&out);
        assert!(!out.status.success(), "accepted: {e}");
        for w in want {
            assert!(e.contains(w), "{w:?} not in: {e}");
        }
        assert!(!scene.exists(), "a failed import left {}", scene.display());
        let left: Vec<_> = std::fs::read_dir(&scenes).map(|d| d.flatten().map(|e| e.file_name()).collect()).unwrap_or_default();
        assert!(left.iter().all(|n| n != "bad"), "{left:?}");
        assert!(left.iter().all(|n| !n.to_string_lossy().contains("import-")), "staging left behind: {left:?}");
    };
    let copy = |name: &str| {
        let c = dir.path().join(name);
        copy_tree(&capture, &c);
        c
    };
    // A folder that exists needs --overwrite.
    let good = scenes.join("good");
    assert_ok(&import(&capture, &good, &[]));
    let e = stderr(&import(&capture, &good, &[]));
    assert!(e.contains("already exists") && e.contains("--overwrite"), "{e}");
    std::fs::write(good.join("mine.txt"), "x").unwrap();
    assert_ok(&import(&capture, &good, &["--overwrite"]));
    assert!(!good.join("mine.txt").exists() && good.join("scene.json").exists(), "replaced whole");
    // A pose scaled by 5 %: not float rounding.
    let c = copy("scaled");
    let p = c.join("frame_00002.json");
    let mut meta = json(&p);
    let pose: Vec<f64> = meta["cameraPoseARFrame"].as_array().unwrap().iter().map(f).collect();
    meta["cameraPoseARFrame"] =
        serde_json::json!(pose.iter().enumerate().map(|(i, v)| if i < 12 && i % 4 < 3 { v * 1.05 } else { *v }).collect::<Vec<_>>());
    std::fs::write(&p, serde_json::to_vec(&meta).unwrap()).unwrap();
    refused(&c, &["frame_00002.json", "not a rigid transform"]);
    // NaN in a pose.
    let c = copy("nan");
    let p = c.join("frame_00004.json");
    let text = std::fs::read_to_string(&p).unwrap().replacen("\"cameraPoseARFrame\": [", "\"cameraPoseARFrame\": [\"NaN\", ", 1);
    std::fs::write(&p, text).unwrap();
    refused(&c, &["frame_00004.json", "cameraPoseARFrame"]);
    // Malformed JSON.
    let c = copy("malformed");
    std::fs::write(c.join("frame_00001.json"), "{ \"time\": ").unwrap();
    refused(&c, &["frame_00001.json", "parsing"]);
    // A frame of another size.
    let c = copy("sizes");
    image::RgbImage::new(100, 80).save(c.join("frame_00004.jpg")).unwrap();
    refused(&c, &["frames of different sizes", "frame_00004.jpg", "100×80"]);
    // A JPEG cut short.
    let c = copy("cut");
    let jpg = std::fs::read(c.join("frame_00002.jpg")).unwrap();
    std::fs::write(c.join("frame_00002.jpg"), &jpg[..jpg.len() / 3]).unwrap();
    refused(&c, &["frame_00002.jpg"]);
    // No confident depth anywhere: no plane.
    let c = copy("noplane");
    for i in 0..6 {
        image::GrayImage::new(256, 192).save(c.join(format!("conf_{i:05}.png"))).unwrap();
    }
    refused(&c, &["no horizontal plane found"]);
    // Not a capture at all; nothing there.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    refused(&empty, &["no capture found", "--format"]);
    refused(&dir.path().join("nowhere"), &["no such capture"]);
    // A transforms.json naming an image that is not there.
    let t = dir.path().join("t");
    std::fs::create_dir_all(&t).unwrap();
    std::fs::write(
        t.join("transforms.json"),
        r#"{"fl_x": 500, "fl_y": 500, "cx": 160, "cy": 120, "w": 320, "h": 240, "frames": [{"file_path": "images/0007", "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}"#,
    )
    .unwrap();
    refused(&t.join("transforms.json"), &["transforms.json frame 0", "images/0007"]);
}
