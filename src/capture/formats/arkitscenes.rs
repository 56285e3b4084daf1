//! Apple's ARKitScenes, raw (`<video_id>/<video_id>_frames/`): `lowres_wide/<id>_<t>.png`,
//! `lowres_wide_intrinsics/<id>_<t>.pincam` (`w h fx fy cx cy`), `lowres_wide.traj` (per line
//! `t` then the world-to-camera rotation as an axis-angle and its translation; the camera
//! OpenCV's, x right, y down, looking along +z, as ARKitScenes' own loaders read it),
//! `lowres_depth/<id>_<t>.png` (uint16 millimetres) and `confidence/`. Frames are matched to
//! poses by timestamp (within 5 ms, as ARKitScenes' loaders do). Its world is metric; which
//! axis is up is found from the data (see `gravity`).

use super::super::{poses, Capture, CaptureFrame, DepthSource, ImageSource};
use super::{image_size, Format};
use crate::conventions::Intrinsics;
use anyhow::{bail, Context, Result};
use glam::{DMat3, DMat4, DVec3};
use std::path::{Path, PathBuf};

/// The folder holding `lowres_wide.traj`: the path itself or its `*_frames/` child.
pub(crate) fn frames_dir(path: &Path) -> Option<PathBuf> {
    if path.join("lowres_wide.traj").exists() {
        return Some(path.to_path_buf());
    }
    std::fs::read_dir(path).ok()?.filter_map(|e| e.ok().map(|e| e.path())).find(|p| p.join("lowres_wide.traj").exists())
}

pub(crate) fn read(path: &Path) -> Result<Capture> {
    let dir = frames_dir(path).with_context(|| format!("{}: no lowres_wide.traj (here or in a *_frames folder)", path.display()))?;
    let traj = read_traj(&dir.join("lowres_wide.traj"))?;
    let images_dir = dir.join("lowres_wide");
    let mut images: Vec<(f64, PathBuf)> = std::fs::read_dir(&images_dir)
        .with_context(|| format!("listing {}", images_dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| Some((timestamp_of(&p)?, p)))
        .collect();
    images.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut frames, mut unposed) = (Vec::new(), 0);
    for (t, image) in images {
        let Some((_, pose)) =
            traj.iter().min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs())).filter(|(tp, _)| (tp - t).abs() < 0.005)
        else {
            unposed += 1;
            continue;
        };
        let stem = image.file_stem().and_then(|s| s.to_str()).unwrap_or("").to_string();
        let k = read_pincam(&dir.join("lowres_wide_intrinsics").join(format!("{stem}.pincam")))?;
        let depth = dir.join("lowres_depth").join(format!("{stem}.png"));
        let conf = dir.join("confidence").join(format!("{stem}.png"));
        frames.push(CaptureFrame {
            size: image_size(&image)?,
            image: Some(ImageSource::File(image)),
            timestamp: t,
            k,
            distortion: None,
            world_from_camera: *pose,
            depth: depth.exists().then(|| DepthSource::PngMm { depth, confidence: conf.exists().then_some(conf) }),
            exposure_s: None,
        });
    }
    let notes = if unposed > 0 { vec![format!("{unposed} frames have no pose within 5 ms in lowres_wide.traj: dropped")] } else { vec![] };
    Ok(Capture {
        format: Format::Arkitscenes,
        frames,
        arkit_world: false,
        points: None,
        notes,
        source: "ARKitScenes capture".into(),
        seen_from: None,
        scratch: None,
    })
}

/// `<video_id>_<timestamp>.png` → the timestamp.
fn timestamp_of(p: &Path) -> Option<f64> {
    p.file_stem()?.to_str()?.rsplit('_').next()?.parse().ok()
}

/// (timestamp, world_from_camera in ARKit camera axes) per line.
fn read_traj(path: &Path) -> Result<Vec<(f64, DMat4)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let what = format!("{}:{}", path.display(), n + 1);
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("{what}: not a number"))?;
        if v.len() != 7 {
            bail!("{what}: expected timestamp, axis-angle (3), translation (3); got {} values", v.len());
        }
        let axis = DVec3::new(v[1], v[2], v[3]);
        let angle = axis.length();
        let r = if angle > 1e-12 { DMat3::from_axis_angle(axis / angle, angle) } else { DMat3::IDENTITY };
        let camera_from_world =
            DMat4::from_cols(r.x_axis.extend(0.0), r.y_axis.extend(0.0), r.z_axis.extend(0.0), DVec3::new(v[4], v[5], v[6]).extend(1.0));
        let world_from_opencv = poses::clean(camera_from_world.inverse(), &what)?;
        out.push((v[0], poses::from_opencv_camera(world_from_opencv)));
    }
    if out.is_empty() {
        bail!("{}: no poses", path.display());
    }
    Ok(out)
}

fn read_pincam(path: &Path) -> Result<Intrinsics> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: Vec<f64> = text
        .split_whitespace()
        .map(str::parse)
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("{}: not numbers", path.display()))?;
    if v.len() != 6 {
        bail!("{}: expected w h fx fy cx cy, got {} numbers", path.display(), v.len());
    }
    let k = Intrinsics { fx: v[2], fy: v[3], cx: v[4], cy: v[5] };
    if !k.is_valid() {
        bail!("{}: {v:?} is not a finite K", path.display());
    }
    Ok(k)
}
