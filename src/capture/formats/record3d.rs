//! Record3D's `.r3d` export: a zip holding `metadata` (JSON: `K` column-major 3×3 for the RGB
//! image of `w` × `h`, `dw` × `dh` depth, `fps`, and `poses` as N × [qx qy qz qw tx ty tz],
//! camera-to-world in ARKit axes) and `rgbd/` (`N.jpg`, `N.depth`: LZFSE-compressed float32
//! metres, `N.conf`: LZFSE-compressed uint8 confidence 0–2).

use super::super::{poses, Capture, CaptureFrame, DepthMap, DepthSource, ImageSource};
use super::{numbers, Format};
use crate::conventions::Intrinsics;
use anyhow::{bail, Context, Result};
use std::io::Read;
use std::path::Path;

/// The bytes of `entry` of the zip `archive`.
pub(crate) fn read_entry(archive: &Path, entry: &str) -> Result<Vec<u8>> {
    let file = std::fs::File::open(archive).with_context(|| format!("opening {}", archive.display()))?;
    let mut zip = zip::ZipArchive::new(file).with_context(|| format!("{} is not a zip archive", archive.display()))?;
    let mut e = zip.by_name(entry).with_context(|| format!("{} has no {entry}", archive.display()))?;
    let mut bytes = Vec::with_capacity(e.size() as usize);
    e.read_to_end(&mut bytes).with_context(|| format!("reading {entry} of {}", archive.display()))?;
    Ok(bytes)
}

/// A Record3D depth map (and its confidence, where the export has it), decompressed.
pub(crate) fn read_depth(archive: &Path, depth: &str, confidence: Option<&str>, (w, h): (u32, u32)) -> Result<DepthMap> {
    let raw = lzfse(&read_entry(archive, depth)?).with_context(|| format!("decompressing {depth} of {}", archive.display()))?;
    let n = (w * h) as usize;
    if raw.len() != 4 * n {
        bail!("{depth} of {} holds {} bytes; {w}×{h} float32 depth is {}", archive.display(), raw.len(), 4 * n);
    }
    let metres: Vec<f32> =
        raw.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).map(|d| if d.is_finite() { d } else { 0.0 }).collect();
    let confidence = match confidence {
        Some(c) => {
            let conf = lzfse(&read_entry(archive, c)?).with_context(|| format!("decompressing {c} of {}", archive.display()))?;
            if conf.len() != n {
                bail!("{c} of {} holds {} values; the depth has {n}", archive.display(), conf.len());
            }
            conf
        }
        None => vec![2; n],
    };
    Ok(DepthMap { width: w, height: h, metres, confidence })
}

fn lzfse(bytes: &[u8]) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    lzfse_rust::decode_bytes(bytes, &mut out).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(out)
}

pub(crate) fn read(archive: &Path) -> Result<Capture> {
    let meta: serde_json::Value = serde_json::from_slice(&read_entry(archive, "metadata")?).context("parsing metadata")?;
    let k = numbers(&meta["K"], "metadata K")?;
    if k.len() != 9 {
        bail!("metadata K has {} numbers, expected 9 (column-major 3×3)", k.len());
    }
    // Column-major: [fx 0 0, 0 fy 0, cx cy 1].
    let intrinsics = Intrinsics { fx: k[0], fy: k[4], cx: k[6], cy: k[7] };
    let (w, h) = (meta["w"].as_u64().context("metadata has no w")? as u32, meta["h"].as_u64().context("metadata has no h")? as u32);
    if !intrinsics.is_valid() || w == 0 || h == 0 {
        bail!("{}: metadata K {k:?} for {w}×{h} is not a finite K for a non-empty image", archive.display());
    }
    let depth_size = (meta["dw"].as_u64().unwrap_or(0) as u32, meta["dh"].as_u64().unwrap_or(0) as u32);
    let fps = meta["fps"].as_f64().filter(|f| *f > 0.0).unwrap_or(30.0);
    let Some(list) = meta["poses"].as_array() else {
        bail!("metadata has no poses");
    };
    let names = entry_names(archive)?;
    let (mut frames, mut missing) = (Vec::with_capacity(list.len()), 0);
    for (i, p) in list.iter().enumerate() {
        let what = format!("{} pose {i}", archive.display());
        let v = numbers(p, &what)?;
        if v.len() != 7 {
            bail!("{what}: expected [qx qy qz qw tx ty tz], got {} numbers", v.len());
        }
        let pose = poses::clean(poses::from_quaternion([v[0], v[1], v[2], v[3]], [v[4], v[5], v[6]], &what)?, &what)?;
        let jpg = format!("rgbd/{i}.jpg");
        let has = |n: &str| names.iter().any(|e| e == n);
        if !has(&jpg) {
            missing += 1;
        }
        let depth = (depth_size.0 > 0 && has(&format!("rgbd/{i}.depth"))).then(|| DepthSource::Record3d {
            archive: archive.to_path_buf(),
            depth: format!("rgbd/{i}.depth"),
            confidence: has(&format!("rgbd/{i}.conf")).then(|| format!("rgbd/{i}.conf")),
            size: depth_size,
        });
        frames.push(CaptureFrame {
            image: has(&jpg).then(|| ImageSource::Zip { archive: archive.to_path_buf(), entry: jpg }),
            timestamp: i as f64 / fps,
            size: (w, h),
            k: intrinsics,
            distortion: None,
            world_from_camera: pose,
            depth,
            exposure_s: None,
        });
    }
    let notes = if missing > 0 { vec![format!("{missing} poses have no rgbd/N.jpg in the archive: not scene frames")] } else { vec![] };
    Ok(Capture {
        format: Format::Record3d,
        frames,
        arkit_world: true,
        points: None,
        notes,
        source: "Record3D capture".into(),
        seen_from: None,
        scratch: None,
    })
}

fn entry_names(archive: &Path) -> Result<Vec<String>> {
    let file = std::fs::File::open(archive).with_context(|| format!("opening {}", archive.display()))?;
    let zip = zip::ZipArchive::new(file).with_context(|| format!("{} is not a zip archive", archive.display()))?;
    Ok(zip.file_names().map(str::to_string).collect())
}
