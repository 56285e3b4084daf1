//! The rendered capture written as each app writes it (the layouts `capture::formats` reads;
//! docs/captures.md gives each one's source): float32 poses, the frames' JPEGs with EXIF and
//! XMP GPS tags, the 3D Scanner App's location fields, LiDAR depth as the app stores it.

use crate::capture::Distortion;
use crate::conventions::{Intrinsics, OPENCV_FROM_CAMERA};
use crate::io::fs::write_atomic;
use anyhow::{bail, Context, Result};
use glam::{DMat3, DMat4, DQuat};
use std::io::Write;
use std::path::{Path, PathBuf};

/// LiDAR depth maps' size (every ARKit app's).
pub(crate) const DEPTH_SIZE: (u32, u32) = (256, 192);
/// Where the capture says it was made (planted to test that none of it comes through).
pub(crate) const GPS: (f64, f64, f64) = (47.376887, 8.541694, 408.25);

/// A frame of the capture as rendered: what every format writes from.
pub(crate) struct SynthFrame {
    pub index: usize,
    pub timestamp: f64,
    /// ARKit axes, the truth world.
    pub world_from_camera: DMat4,
    /// At `size`.
    pub k: Intrinsics,
    pub size: (u32, u32),
    /// sRGB8 pixels (pinhole), where the frame has an image.
    pub rgb: Option<Vec<u8>>,
    /// Millimetres and confidence at `DEPTH_SIZE`, where the format has depth.
    pub depth_mm: Option<Vec<u16>>,
    pub confidence: Option<Vec<u8>>,
    pub exposure_s: f64,
}

/// What a format writer gets: the frames, where to write, and the world's facts.
pub(crate) struct Synth {
    pub frames: Vec<SynthFrame>,
    pub out: PathBuf,
}

/// Lens distortion the table's frames are seen through.
pub(crate) const DISTORTION: Distortion = Distortion { k1: -0.09, k2: 0.025, p1: 0.0012, p2: -0.0009 };

/// A matrix's rows as float32, as the apps store them; the homogeneous row of some frames
/// reads 0.99999994 (float32 rounding, as real ARKit poses do).
fn f32_rows(m: &DMat4, index: usize) -> Vec<Vec<f32>> {
    let mut rows: Vec<Vec<f32>> = (0..4).map(|r| (0..4).map(|c| m.row(r)[c] as f32).collect()).collect();
    if index % 3 == 1 {
        rows[3][3] = 0.99999994;
    }
    rows
}

/// Degrees, minutes, seconds as EXIF rationals.
fn dms(v: f64) -> [(u32, u32); 3] {
    let v = v.abs();
    let (d, m) = (v.floor(), (v.fract() * 60.0).floor());
    let s = ((v * 3600.0) - d * 3600.0 - m * 60.0) * 10000.0;
    [(d as u32, 1), (m as u32, 1), (s.round() as u32, 10000)]
}

/// An APP1 Exif segment holding only a GPS IFD (latitude, longitude, altitude), as phone
/// cameras write it; little-endian TIFF.
fn exif_gps() -> Vec<u8> {
    let mut tiff: Vec<u8> = b"II*\0".to_vec();
    tiff.extend(8u32.to_le_bytes());
    // IFD0: one entry, the GPS IFD's offset (8 + 2 + 12 + 4 = 26).
    tiff.extend(1u16.to_le_bytes());
    tiff.extend(0x8825u16.to_le_bytes());
    tiff.extend(4u16.to_le_bytes());
    tiff.extend(1u32.to_le_bytes());
    tiff.extend(26u32.to_le_bytes());
    tiff.extend(0u32.to_le_bytes());
    // The GPS IFD: 6 entries, then the rationals they point at.
    let data_at = 26 + 2 + 6 * 12 + 4;
    let (lat, lon) = (dms(GPS.0), dms(GPS.1));
    let entries: [(u16, u16, u32, u32); 6] = [
        (1, 2, 2, u32::from_le_bytes([b'N', 0, 0, 0])),
        (2, 5, 3, data_at),
        (3, 2, 2, u32::from_le_bytes([b'E', 0, 0, 0])),
        (4, 5, 3, data_at + 24),
        (5, 1, 1, 0),
        (6, 5, 1, data_at + 48),
    ];
    tiff.extend((entries.len() as u16).to_le_bytes());
    for (tag, kind, count, value) in entries {
        tiff.extend(tag.to_le_bytes());
        tiff.extend(kind.to_le_bytes());
        tiff.extend(count.to_le_bytes());
        tiff.extend(value.to_le_bytes());
    }
    tiff.extend(0u32.to_le_bytes());
    for (n, d) in lat.iter().chain(lon.iter()).copied().chain([((GPS.2 * 100.0).round() as u32, 100)]) {
        tiff.extend(n.to_le_bytes());
        tiff.extend(d.to_le_bytes());
    }
    let mut body = b"Exif\0\0".to_vec();
    body.extend(tiff);
    segment(0xE1, &body)
}

/// An APP1 XMP packet with the location as text (as photo apps add it).
fn xmp_gps() -> Vec<u8> {
    let xml = format!(
        "http://ns.adobe.com/xap/1.0/\0<x:xmpmeta xmlns:x=\"adobe:ns:meta/\"><rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\"><rdf:Description xmlns:exif=\"http://ns.adobe.com/exif/1.0/\" exif:GPSLatitude=\"{}\" exif:GPSLongitude=\"{}\"/></rdf:RDF></x:xmpmeta>",
        GPS.0, GPS.1
    );
    segment(0xE1, xml.as_bytes())
}

fn segment(marker: u8, body: &[u8]) -> Vec<u8> {
    let mut s = vec![0xFF, marker];
    s.extend(((body.len() + 2) as u16).to_be_bytes());
    s.extend_from_slice(body);
    s
}

/// A phone camera's JPEG: the pixels, then its EXIF GPS and XMP location after SOI.
fn phone_jpeg(rgb: &[u8], (w, h): (u32, u32)) -> Result<Vec<u8>> {
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 92)
        .encode(rgb, w, h, image::ExtendedColorType::Rgb8)
        .context("encoding a frame")?;
    let mut out = jpeg[..2].to_vec();
    out.extend(exif_gps());
    out.extend(xmp_gps());
    out.extend_from_slice(&jpeg[2..]);
    Ok(out)
}

fn png(path: &Path, (w, h): (u32, u32), grey: &[u8]) -> Result<()> {
    write_atomic(path, &crate::io::codec::encode_grey8(grey, w, h)?)
}

fn rgb_png(path: &Path, (w, h): (u32, u32), rgb: &[u8]) -> Result<()> {
    write_atomic(path, &crate::io::codec::encode_rgb(rgb, w, h, crate::io::codec::RgbFormat::Png, 0)?)
}

/// Millimetres as a 16-bit PNG (as the apps store LiDAR depth).
fn depth_png(path: &Path, mm: &[u16]) -> Result<()> {
    write_atomic(path, &crate::io::codec::encode_mask(mm, DEPTH_SIZE.0, DEPTH_SIZE.1)?)
}

fn depth_of(f: &SynthFrame) -> (&[u16], &[u8]) {
    (f.depth_mm.as_deref().unwrap_or(&[]), f.confidence.as_deref().unwrap_or(&[]))
}

/// 3D Scanner App "All Data": `frame_NNNNN.json` for every ARKit frame, its JPEG for some,
/// `depth_NNNNN.png` and `conf_NNNNN.png`, `info.json`.
pub(crate) fn scanner_app(s: &Synth) -> Result<PathBuf> {
    for f in &s.frames {
        let id = format!("{:05}", f.index);
        let k = f.k;
        let meta = serde_json::json!({
            "cameraPoseARFrame": f32_rows(&f.world_from_camera, f.index).concat(),
            "intrinsics": [k.fx as f32, 0.0, k.cx as f32, 0.0, k.fy as f32, k.cy as f32, 0.0, 0.0, 1.0],
            "time": 2817.3 + f.timestamp,
            "exposureDuration": f.exposure_s,
            "motionQuality": 0.93,
            "frame_index": f.index,
            "averageAngularVelocity": 0.12,
            "averageVelocity": 0.4,
            "latitude": GPS.0,
            "longitude": GPS.1,
            "altitude": GPS.2,
            "horizontalAccuracy": 4.7,
        });
        write_atomic(&s.out.join(format!("frame_{id}.json")), &serde_json::to_vec_pretty(&meta)?)?;
        if let Some(rgb) = &f.rgb {
            write_atomic(&s.out.join(format!("frame_{id}.jpg")), &phone_jpeg(rgb, f.size)?)?;
        }
        let (depth, conf) = depth_of(f);
        depth_png(&s.out.join(format!("depth_{id}.png")), depth)?;
        png(&s.out.join(format!("conf_{id}.png")), DEPTH_SIZE, conf)?;
    }
    let info = serde_json::json!({
        "title": "Corridor",
        "device": "iPhone (arsynth synthetic)",
        "frameCount": s.frames.len(),
        "userGPSLocation": { "latitude": GPS.0, "longitude": GPS.1, "altitude": GPS.2 },
    });
    write_atomic(&s.out.join("info.json"), &serde_json::to_vec_pretty(&info)?)?;
    Ok(s.out.clone())
}

/// A pose as a unit quaternion (x y z w) and a translation, float32.
fn quaternion_pose(m: &DMat4) -> Vec<f32> {
    let q = DQuat::from_mat3(&DMat3::from_mat4(*m));
    let t = m.w_axis;
    [q.x, q.y, q.z, q.w, t.x, t.y, t.z].iter().map(|v| *v as f32).collect()
}

fn lzfse(bytes: &[u8]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    lzfse_rust::encode_bytes(bytes, &mut out).context("LZFSE-compressing depth")?;
    Ok(out)
}

/// Record3D `.r3d`: a zip of `metadata` and `rgbd/N.{jpg,depth,conf}`.
pub(crate) fn record3d(s: &Synth) -> Result<PathBuf> {
    let first = &s.frames[0];
    let k = first.k;
    let meta = serde_json::json!({
        "K": [k.fx as f32, 0.0, 0.0, 0.0, k.fy as f32, 0.0, k.cx as f32, k.cy as f32, 1.0],
        "w": first.size.0,
        "h": first.size.1,
        "dw": DEPTH_SIZE.0,
        "dh": DEPTH_SIZE.1,
        "fps": 10,
        "cameraType": 1,
        "poses": s.frames.iter().map(|f| quaternion_pose(&f.world_from_camera)).collect::<Vec<_>>(),
    });
    let path = s.out.join("capture.r3d");
    let file = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let mut add = |name: &str, bytes: &[u8]| -> Result<()> {
        zip.start_file(name, opts).with_context(|| format!("adding {name} to {}", path.display()))?;
        zip.write_all(bytes).with_context(|| format!("writing {name} into {}", path.display()))
    };
    add("metadata", &serde_json::to_vec(&meta)?)?;
    for f in &s.frames {
        if let Some(rgb) = &f.rgb {
            add(&format!("rgbd/{}.jpg", f.index), &phone_jpeg(rgb, f.size)?)?;
        }
        let (depth, conf) = depth_of(f);
        let metres: Vec<u8> = depth.iter().flat_map(|mm| (*mm as f32 / 1000.0).to_le_bytes()).collect();
        add(&format!("rgbd/{}.depth", f.index), &lzfse(&metres)?)?;
        add(&format!("rgbd/{}.conf", f.index), &lzfse(conf)?)?;
    }
    zip.finish().with_context(|| format!("finishing {}", path.display()))?;
    Ok(path)
}

/// Stray Scanner: `rgb.mp4` (encoded by ffmpeg; without it, the frames in `rgb/` as the app's
/// users extract them), `depth/`, `confidence/`, `odometry.csv`, `camera_matrix.csv`.
pub(crate) fn stray(s: &Synth) -> Result<PathBuf> {
    for sub in ["depth", "confidence"] {
        std::fs::create_dir_all(s.out.join(sub)).with_context(|| format!("creating {}", s.out.join(sub).display()))?;
    }
    let k = s.frames[0].k;
    write_atomic(
        &s.out.join("camera_matrix.csv"),
        format!("{},0.0,{}\n0.0,{},{}\n0.0,0.0,1.0\n", k.fx as f32, k.cx as f32, k.fy as f32, k.cy as f32).as_bytes(),
    )?;
    let mut odometry = String::from("timestamp, frame, x, y, z, qx, qy, qz, qw\n");
    let frames_dir = tempfile::tempdir().context("creating a folder for the video's frames")?;
    for (n, f) in s.frames.iter().enumerate() {
        let q = quaternion_pose(&f.world_from_camera);
        odometry += &format!("{:.6}, {n}, {}, {}, {}, {}, {}, {}, {}\n", 5031.2 + f.timestamp, q[4], q[5], q[6], q[0], q[1], q[2], q[3]);
        let (depth, conf) = depth_of(f);
        depth_png(&s.out.join("depth").join(format!("{n:06}.png")), depth)?;
        png(&s.out.join("confidence").join(format!("{n:06}.png")), DEPTH_SIZE, conf)?;
        rgb_png(&frames_dir.path().join(format!("{n:06}.png")), f.size, f.rgb.as_deref().context("every Stray frame has an image")?)?;
    }
    write_atomic(&s.out.join("odometry.csv"), odometry.as_bytes())?;
    let encoded = std::process::Command::new("ffmpeg")
        .args(["-loglevel", "error", "-framerate", "10", "-start_number", "0", "-i"])
        .arg(frames_dir.path().join("%06d.png"))
        .args(["-c:v", "libx264", "-crf", "10", "-pix_fmt", "yuv444p"])
        .arg(s.out.join("rgb.mp4"))
        .output();
    match encoded {
        Ok(o) if o.status.success() => {}
        Ok(o) => bail!("ffmpeg could not encode rgb.mp4: {}", String::from_utf8_lossy(&o.stderr)),
        Err(_) => {
            // No ffmpeg: the frames as extracted.
            let rgb = s.out.join("rgb");
            std::fs::create_dir_all(&rgb).with_context(|| format!("creating {}", rgb.display()))?;
            for e in std::fs::read_dir(frames_dir.path())? {
                let e = e?;
                std::fs::copy(e.path(), rgb.join(e.file_name())).with_context(|| format!("copying into {}", rgb.display()))?;
            }
        }
    }
    Ok(s.out.clone())
}

/// ARKitScenes raw: `<video>/<video>_frames/` with `lowres_wide/`, its `.pincam`s,
/// `lowres_wide.traj` (world-to-camera, OpenCV camera, as axis-angle), `lowres_depth/`,
/// `confidence/`. Its world is z-up (the truth's y-up turned).
pub(crate) fn arkitscenes(s: &Synth) -> Result<PathBuf> {
    let video = "41069021";
    let dir = s.out.join(video).join(format!("{video}_frames"));
    for sub in ["lowres_wide", "lowres_wide_intrinsics", "lowres_depth", "confidence"] {
        std::fs::create_dir_all(dir.join(sub)).with_context(|| format!("creating {}", dir.join(sub).display()))?;
    }
    let z_up_from_y_up = DMat4::from_rotation_x(std::f64::consts::FRAC_PI_2);
    let mut traj = String::new();
    for f in &s.frames {
        let t = 41069.021 + f.timestamp;
        let stem = format!("{video}_{t:.3}");
        let world_from_opencv = z_up_from_y_up * f.world_from_camera * DMat4::from_mat3(OPENCV_FROM_CAMERA.transpose());
        let camera_from_world = world_from_opencv.inverse();
        let (axis, angle) = DQuat::from_mat3(&DMat3::from_mat4(camera_from_world)).to_axis_angle();
        let r = axis * angle;
        let tr = camera_from_world.w_axis;
        traj += &format!("{t:.3} {} {} {} {} {} {}\n", r.x as f32, r.y as f32, r.z as f32, tr.x as f32, tr.y as f32, tr.z as f32);
        let Intrinsics { fx, fy, cx, cy } = f.k;
        write_atomic(
            &dir.join("lowres_wide_intrinsics").join(format!("{stem}.pincam")),
            format!("{} {} {fx} {fy} {cx} {cy}\n", f.size.0, f.size.1).as_bytes(),
        )?;
        rgb_png(
            &dir.join("lowres_wide").join(format!("{stem}.png")),
            f.size,
            f.rgb.as_deref().context("every ARKitScenes frame has an image")?,
        )?;
        let (depth, conf) = depth_of(f);
        depth_png(&dir.join("lowres_depth").join(format!("{stem}.png")), depth)?;
        png(&dir.join("confidence").join(format!("{stem}.png")), DEPTH_SIZE, conf)?;
    }
    write_atomic(&dir.join("lowres_wide.traj"), traj.as_bytes())?;
    Ok(s.out.join(video))
}

/// The image `rgb` (pinhole, K) as seen through the lens distortion `d`: each distorted
/// pixel's undistorted point found by fixed-point iteration, the pinhole image sampled there.
fn distorted(rgb: &[u8], (w, h): (u32, u32), k: &Intrinsics, d: &Distortion) -> Vec<u8> {
    use imageproc::geometric_transformations::{warp_with, Interpolation};
    let img = image::RgbImage::from_raw(w, h, rgb.to_vec()).expect("size");
    let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
    let d = *d;
    let pinhole_of = move |x: f32, y: f32| {
        let (xd, yd) = (((x + 0.5 - cx) / fx) as f64, ((y + 0.5 - cy) / fy) as f64);
        let (mut px, mut py) = (xd, yd);
        for _ in 0..20 {
            let (ex, ey) = d.apply(px, py);
            (px, py) = (px + xd - ex, py + yd - ey);
        }
        (px as f32 * fx + cx - 0.5, py as f32 * fy + cy - 0.5)
    };
    warp_with(&img, pinhole_of, Interpolation::Bilinear, image::Rgb([0, 0, 0])).into_raw()
}

/// `transforms.json` as COLMAP via nerfstudio writes it: the poses in `capture_from_truth`'s
/// world (neither metric nor gravity-aligned), OpenGL camera axes, global intrinsics with
/// OpenCV distortion, extension-less `file_path`s; the frames distorted. The pinhole frames
/// (what an import must give back) go to `truth/`.
pub(crate) fn transforms(s: &Synth, capture_from_truth: &DMat4) -> Result<PathBuf> {
    std::fs::create_dir_all(s.out.join("images")).context("creating images/")?;
    std::fs::create_dir_all(s.out.join("truth")).context("creating truth/")?;
    let first = &s.frames[0];
    let mut frames = Vec::new();
    for f in &s.frames {
        let rgb = f.rgb.as_deref().context("every transforms.json frame has an image")?;
        let name = format!("frame_{:05}", f.index + 1);
        rgb_png(&s.out.join("images").join(format!("{name}.png")), f.size, &distorted(rgb, f.size, &f.k, &DISTORTION))?;
        rgb_png(&s.out.join("truth").join(format!("{name}.png")), f.size, rgb)?;
        // The camera turned as the world is; its centre moved and scaled with it.
        let turn = DMat3::from_mat4(*capture_from_truth);
        let turn = turn * (1.0 / turn.x_axis.length());
        let centre = capture_from_truth.transform_point3(f.world_from_camera.w_axis.truncate());
        let pose = DMat4::from_rotation_translation(DQuat::from_mat3(&(turn * DMat3::from_mat4(f.world_from_camera))), centre);
        let rows: Vec<Vec<f64>> = (0..4).map(|r| (0..4).map(|c| pose.row(r)[c]).collect()).collect();
        frames.push(serde_json::json!({ "file_path": format!("images/{name}"), "transform_matrix": rows, "sharpness": 212.5 }));
    }
    let k = first.k;
    let Distortion { k1, k2, p1, p2 } = DISTORTION;
    let json = serde_json::json!({
        "camera_model": "OPENCV",
        "fl_x": k.fx, "fl_y": k.fy, "cx": k.cx, "cy": k.cy,
        "w": first.size.0, "h": first.size.1,
        "k1": k1, "k2": k2, "p1": p1, "p2": p2,
        "aabb_scale": 16,
        "frames": frames,
    });
    let path = s.out.join("transforms.json");
    write_atomic(&path, &serde_json::to_vec_pretty(&json)?)?;
    Ok(path)
}
