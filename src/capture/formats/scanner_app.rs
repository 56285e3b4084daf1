//! 3D Scanner App's "All Data" export (iOS, ARKit + LiDAR), as it really exports:
//! `frame_NNNNN.json` per ARKit frame (`intrinsics`: row-major 3×3 at the JPEG's size;
//! `cameraPoseARFrame`: row-major 4×4 camera-to-world in ARKit axes, world y up, metres;
//! `time`, `exposureDuration`, `motionQuality`, and GPS fields, which are never read),
//! `frame_NNNNN.jpg` for only some frames (1920×1440, landscape), `depth_NNNNN.png` (uint16
//! millimetres, 256×192), `conf_NNNNN.png` (0/1/2) and `info.json`.

use super::super::{poses, Capture, CaptureFrame, DepthSource, ImageSource};
use super::{image_size, numbers, Format};
use crate::conventions::Intrinsics;
use anyhow::{bail, Context, Result};
use std::path::Path;

pub(crate) fn read(dir: &Path) -> Result<Capture> {
    let mut jsons: Vec<(String, std::path::PathBuf)> = std::fs::read_dir(dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| {
            let n = p.file_name()?.to_str()?.to_string();
            let id = n.strip_prefix("frame_")?.strip_suffix(".json")?.to_string();
            Some((id, p))
        })
        .collect();
    jsons.sort();
    if jsons.is_empty() {
        bail!("{}: no frame_NNNNN.json", dir.display());
    }
    let mut frames = Vec::with_capacity(jsons.len());
    let (mut without_image, mut notes) = (0, Vec::new());
    for (id, path) in &jsons {
        let frame = read_frame(dir, id, path).with_context(|| format!("{}", path.display()))?;
        without_image += frame.image.is_none() as usize;
        frames.push(frame);
    }
    frames.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
    // Frames without a JPEG take the size the others have (K is at it in every frame).
    if let Some(size) = frames.iter().find(|f| f.image.is_some()).map(|f| f.size) {
        for f in frames.iter_mut().filter(|f| f.image.is_none()) {
            f.size = size;
        }
    }
    if without_image > 0 {
        notes.push(format!(
            "{without_image} of {} frames have no JPEG (the app keeps one for only some frames): their depth is used for the planes, they are not scene frames",
            frames.len()
        ));
    }
    Ok(Capture {
        format: Format::Scannerapp,
        frames,
        arkit_world: true,
        points: None,
        notes,
        source: "3D Scanner App export".into(),
        seen_from: None,
        scratch: None,
    })
}

fn read_frame(dir: &Path, id: &str, path: &Path) -> Result<CaptureFrame> {
    let meta: serde_json::Value = serde_json::from_slice(&std::fs::read(path)?).context("parsing")?;
    let k = numbers(&meta["intrinsics"], "intrinsics")?;
    if k.len() != 9 {
        bail!("intrinsics has {} numbers, expected 9 (row-major 3×3)", k.len());
    }
    let intrinsics = Intrinsics { fx: k[0], fy: k[4], cx: k[2], cy: k[5] };
    if !intrinsics.is_valid() {
        bail!("intrinsics {k:?} are not a finite K with fx, fy > 0");
    }
    let pose = poses::from_row_major(&numbers(&meta["cameraPoseARFrame"], "cameraPoseARFrame")?)
        .context("cameraPoseARFrame must be 16 numbers (row-major 4×4)")?;
    let world_from_camera = poses::clean(pose, &path.display().to_string())?;
    let timestamp = meta["time"].as_f64().context("no `time`")?;
    let jpg = dir.join(format!("frame_{id}.jpg"));
    let (image, size) = if jpg.exists() {
        let size = image_size(&jpg)?;
        (Some(ImageSource::File(jpg)), size)
    } else {
        // Set from the frames that have one (see `read`).
        (None, (0, 0))
    };
    let depth = dir.join(format!("depth_{id}.png"));
    let conf = dir.join(format!("conf_{id}.png"));
    let depth = depth.exists().then(|| DepthSource::PngMm { depth, confidence: conf.exists().then_some(conf) });
    Ok(CaptureFrame {
        image,
        timestamp,
        size,
        k: intrinsics,
        distortion: None,
        world_from_camera,
        depth,
        exposure_s: meta["exposureDuration"].as_f64().filter(|e| *e > 0.0),
    })
}
