//! Stray Scanner's export: `rgb.mp4` (or its frames already extracted into `rgb/`),
//! `depth/NNNNNN.png` (uint16 millimetres), `confidence/NNNNNN.png` (0–2), `odometry.csv`
//! (`timestamp, frame, x, y, z, qx, qy, qz, qw`: camera-to-world in ARKit axes) and
//! `camera_matrix.csv` (K at the video's size). The video is decoded by `ffmpeg` when its
//! frames are not there (into a scratch folder, PNG, one per video frame).

use super::super::{poses, Capture, CaptureFrame, DepthSource, ImageSource};
use super::{image_size, Format};
use crate::conventions::Intrinsics;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

pub(crate) fn read(dir: &Path) -> Result<Capture> {
    let k = read_k(&dir.join("camera_matrix.csv"))?;
    let odometry = dir.join("odometry.csv");
    let text = std::fs::read_to_string(&odometry).with_context(|| format!("reading {}", odometry.display()))?;
    let (rgb, scratch) = frames_dir(dir)?;
    let (mut frames, mut notes, mut missing) = (Vec::new(), Vec::new(), 0);
    for (line_no, line) in text.lines().enumerate() {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.first().is_some_and(|c| c.parse::<f64>().is_err()) || line.trim().is_empty() {
            continue; // the header
        }
        let what = format!("{}:{}", odometry.display(), line_no + 1);
        let v: Vec<f64> = cells
            .iter()
            .map(|c| c.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("{what}: not a number"))?;
        if v.len() != 9 {
            bail!("{what}: expected timestamp, frame, x, y, z, qx, qy, qz, qw; got {} values", v.len());
        }
        let index = v[1] as usize;
        let pose = poses::clean(poses::from_quaternion([v[5], v[6], v[7], v[8]], [v[2], v[3], v[4]], &what)?, &what)?;
        let image = rgb.join(format!("{index:06}.png"));
        let image = if image.exists() { Some(image) } else { Some(rgb.join(format!("{index:06}.jpg"))).filter(|p| p.exists()) };
        missing += image.is_none() as usize;
        let depth = dir.join("depth").join(format!("{index:06}.png"));
        let conf = dir.join("confidence").join(format!("{index:06}.png"));
        let size = match &image {
            Some(p) => image_size(p)?,
            None => (0, 0),
        };
        frames.push(CaptureFrame {
            image: image.map(ImageSource::File),
            timestamp: v[0],
            size,
            k,
            distortion: None,
            world_from_camera: pose,
            depth: depth.exists().then(|| DepthSource::PngMm { depth, confidence: conf.exists().then_some(conf) }),
            exposure_s: None,
        });
    }
    if missing > 0 {
        notes.push(format!("{missing} odometry rows have no video frame: not scene frames"));
    }
    // Frames without an image still give depth: at the imaged frames' size, K's.
    if let Some(size) = frames.iter().find(|f| f.image.is_some()).map(|f| f.size) {
        for f in frames.iter_mut().filter(|f| f.image.is_none()) {
            f.size = size;
        }
        if (k.cx - size.0 as f64 / 2.0).abs() > 0.15 * size.0 as f64 || (k.cy - size.1 as f64 / 2.0).abs() > 0.15 * size.1 as f64 {
            bail!(
                "{}: its principal point ({:.0}, {:.0}) is far from the centre of the {}×{} frames: are they extracted at another size than the video's?",
                dir.join("camera_matrix.csv").display(),
                k.cx,
                k.cy,
                size.0,
                size.1
            );
        }
    }
    if frames.is_empty() {
        bail!("{}: no poses", odometry.display());
    }
    Ok(Capture {
        format: Format::Stray,
        frames,
        arkit_world: true,
        points: None,
        notes,
        source: "Stray Scanner capture".into(),
        seen_from: None,
        scratch,
    })
}

fn read_k(path: &Path) -> Result<Intrinsics> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: Vec<f64> = text
        .split([',', '\n', ' '])
        .filter(|t| !t.trim().is_empty())
        .map(|t| t.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("{}: not a 3×3 matrix of numbers", path.display()))?;
    if v.len() != 9 {
        bail!("{}: {} numbers, expected a 3×3 matrix", path.display(), v.len());
    }
    let k = Intrinsics { fx: v[0], fy: v[4], cx: v[2], cy: v[5] };
    if !k.is_valid() {
        bail!("{}: {v:?} is not a finite K with fx, fy > 0", path.display());
    }
    Ok(k)
}

/// The folder of the video's frames: `rgb/` when it is there, else a scratch folder that
/// ffmpeg decodes `rgb.mp4` into, one PNG per video frame (a clear error when ffmpeg is not
/// installed). The capture itself is never written to.
fn frames_dir(dir: &Path) -> Result<(PathBuf, Option<tempfile::TempDir>)> {
    let frames = dir.join("rgb");
    if frames.is_dir() && std::fs::read_dir(&frames)?.next().is_some() {
        return Ok((frames, None));
    }
    let video = dir.join("rgb.mp4");
    if !video.exists() {
        bail!("{}: neither rgb.mp4 nor extracted frames in rgb/", dir.display());
    }
    let scratch =
        tempfile::Builder::new().prefix("arsynth-stray-frames-").tempdir().context("creating a folder to decode the video into")?;
    let out = std::process::Command::new("ffmpeg")
        .args(["-loglevel", "error", "-i"])
        .arg(&video)
        .args(["-start_number", "0", "-vsync", "0"])
        .arg(scratch.path().join("%06d.png"))
        .output();
    match out {
        Err(e) => bail!(
            "decoding {} needs ffmpeg ({e}): install it (apt-get install ffmpeg, brew install ffmpeg), or extract the frames yourself into rgb/ beside it: ffmpeg -i {} -start_number 0 {}/%06d.png",
            video.display(),
            video.display(),
            frames.display()
        ),
        Ok(o) if !o.status.success() => bail!("ffmpeg could not decode {}: {}", video.display(), String::from_utf8_lossy(&o.stderr)),
        Ok(_) => Ok((scratch.path().to_path_buf(), Some(scratch))),
    }
}
