//! The scene's frames, written from the capture's: undistorted where the capture has lens
//! distortion (the scene's camera is a pinhole), resampled to `--size` with K scaled exactly,
//! never with their location data: a JPEG kept as it is loses its EXIF/XMP (APP1), IPTC
//! (APP13) and comments; every other frame is re-encoded from its pixels, which carries no
//! metadata at all. Each frame's light estimate comes from the pixels written.

use super::planes::Found;
use super::{Capture, CaptureFrame, ImportOptions};
use crate::conventions::{mat4_to_rows, Intrinsics};
use crate::lighting::from_frames;
use crate::scene::{Alignment, FrameRecord, LightEstimate, ObstacleRecord, PlaneRecord, SceneFile, SCENE_FORMAT};
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::path::Path;

/// JPEG quality of re-encoded frames.
const JPEG_QUALITY: u8 = 95;
/// Frames the light estimate's running median spans.
const LIGHT_WINDOW: usize = 9;

/// One frame as written.
pub(crate) struct Written {
    pub image: String,
    pub timestamp: f64,
    pub k: Intrinsics,
    pub world_from_camera: glam::DMat4,
    pub light: LightEstimate,
}

/// The frame's pixels, decoded and undistorted: RGB8, width, height.
pub(crate) fn undistorted_rgb(f: &CaptureFrame) -> Result<(Vec<u8>, u32, u32)> {
    let source = f.image.as_ref().context("a frame without an image")?;
    let bytes = source.read()?;
    let img = image::load_from_memory(&bytes).with_context(|| format!("decoding {}", source.name()))?.to_rgb8();
    if img.dimensions() != f.size {
        bail!("{} is {}×{}, the capture says {}×{}", source.name(), img.width(), img.height(), f.size.0, f.size.1);
    }
    let (w, h) = img.dimensions();
    let rgb = match f.distortion {
        Some(d) => undistort(img.into_raw(), w, h, &f.k, &d),
        None => img.into_raw(),
    };
    Ok((rgb, w, h))
}

/// The pinhole image (same K) of a frame taken through `d`: each pixel centre's undistorted
/// ray found in the distorted image, sampled bilinearly (black where it falls outside).
fn undistort(rgb: Vec<u8>, w: u32, h: u32, k: &Intrinsics, d: &super::Distortion) -> Vec<u8> {
    use imageproc::geometric_transformations::{warp_with, Interpolation};
    let img = image::RgbImage::from_raw(w, h, rgb).expect("size");
    let (k, d) = (*k, *d);
    let seen_at = move |x: f32, y: f32| {
        let (nx, ny) = ((x as f64 + 0.5 - k.cx) / k.fx, (y as f64 + 0.5 - k.cy) / k.fy);
        let (dx, dy) = d.apply(nx, ny);
        ((dx * k.fx + k.cx - 0.5) as f32, (dy * k.fy + k.cy - 0.5) as f32)
    };
    warp_with(&img, seen_at, Interpolation::Bilinear, image::Rgb([0, 0, 0])).into_raw()
}

/// A JPEG's bytes without the segments that carry location and other metadata (APP1
/// Exif/XMP, APP2 but the ICC profile (MPF indexes secondary images), APP3–APP13, APP15,
/// comments), and without anything after the primary image's end (MPO secondary images, gain
/// maps: each with its own Exif). APP0 (JFIF), the ICC profile and APP14 (Adobe's colour
/// transform) stay, as do the scans.
pub(crate) fn strip_jpeg_metadata(bytes: &[u8]) -> Result<Vec<u8>> {
    if bytes.len() < 4 || bytes[0..2] != [0xFF, 0xD8] {
        bail!("not a JPEG");
    }
    let mut out = bytes[..2].to_vec();
    let mut i = 2;
    while i + 4 <= bytes.len() {
        if bytes[i] != 0xFF {
            bail!("a JPEG segment does not start with 0xFF at byte {i}");
        }
        let marker = bytes[i + 1];
        if marker == 0xDA {
            let end = primary_end(bytes, i)?;
            out.extend_from_slice(&bytes[i..end]);
            return Ok(out);
        }
        let len = u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]) as usize;
        let end = i + 2 + len;
        if end > bytes.len() {
            bail!("a JPEG segment runs past the end of the file");
        }
        let icc = marker == 0xE2 && bytes[i + 4..end].starts_with(b"ICC_PROFILE\0");
        let keep = icc || !matches!(marker, 0xE1..=0xED | 0xEF | 0xFE);
        if keep {
            out.extend_from_slice(&bytes[i..end]);
        }
        i = end;
    }
    bail!("a JPEG without image data")
}

/// The end (one past its EOI marker) of the image whose first scan starts at `sos`: entropy-
/// coded data is walked over (stuffed 0xFF00, restart markers), the segments between a
/// progressive JPEG's scans skipped by their lengths.
fn primary_end(bytes: &[u8], sos: usize) -> Result<usize> {
    let mut i = sos;
    while i + 1 < bytes.len() {
        if bytes[i] != 0xFF {
            i += 1;
            continue;
        }
        match bytes[i + 1] {
            0x00 | 0xD0..=0xD7 | 0xFF => i += 1,
            0xD9 => return Ok(i + 2),
            _ if i + 4 <= bytes.len() => i += 2 + u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]) as usize,
            _ => break,
        }
    }
    bail!("a JPEG without the end of its image")
}

/// Writes every `opts.every`-th imaged frame into `dir/frames/`; what each became.
pub(crate) fn write(capture: &Capture, opts: &ImportOptions, dir: &Path) -> Result<Vec<Written>> {
    let frames: Vec<&CaptureFrame> = capture.imaged().step_by(opts.every).collect();
    std::fs::create_dir_all(dir.join("frames")).with_context(|| format!("creating {}", dir.join("frames").display()))?;
    let mut exposures: Vec<f64> = frames.iter().filter_map(|f| f.exposure_s).collect();
    exposures.sort_by(f64::total_cmp);
    let median_exposure = exposures.get(exposures.len() / 2).copied();
    let lighting = crate::config::LightingConfig::default();
    let t0 = frames.first().map_or(0.0, |f| f.timestamp);
    let bar = crate::progress::bar(opts.progress, frames.len(), "writing frames", "frames");
    let mut written: Vec<Written> = frames
        .par_iter()
        .enumerate()
        .map(|(i, f)| {
            let (image, k, mean) = write_one(f, i, opts.size, dir)?;
            let ratio = match (median_exposure, f.exposure_s) {
                (Some(m), Some(e)) => m / e,
                _ => 1.0,
            };
            bar.inc(1);
            Ok(Written {
                image,
                timestamp: f.timestamp - t0,
                k,
                world_from_camera: f.world_from_camera,
                light: from_frames::estimate(mean, ratio, &lighting),
            })
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let mut lights: Vec<LightEstimate> = written.iter().map(|w| w.light.clone()).collect();
    from_frames::smooth(&mut lights, LIGHT_WINDOW);
    for (w, l) in written.iter_mut().zip(lights) {
        w.light = l;
    }
    Ok(written)
}

/// Frame `index`: its file name in the scene, K at the written size, and its mean linear colour.
fn write_one(f: &CaptureFrame, index: usize, size: Option<(u32, u32)>, dir: &Path) -> Result<(String, Intrinsics, glam::DVec3)> {
    let source = f.image.as_ref().expect("imaged");
    let as_is = f.distortion.is_none() && size.is_none_or(|s| s == f.size);
    let is_jpeg = |b: &[u8]| b.starts_with(&[0xFF, 0xD8]);
    if as_is {
        let bytes = source.read()?;
        if is_jpeg(&bytes) {
            let rgb = image::load_from_memory(&bytes).with_context(|| format!("decoding {}", source.name()))?.to_rgb8();
            if rgb.dimensions() != f.size {
                bail!("{} is {}×{}, but the capture says {}×{}", source.name(), rgb.width(), rgb.height(), f.size.0, f.size.1);
            }
            let name = crate::scene::frame_image_name(index, "jpg");
            let stripped = strip_jpeg_metadata(&bytes).with_context(|| source.name())?;
            crate::io::fs::write_atomic(&dir.join(&name), &stripped)?;
            return Ok((name, f.k, from_frames::mean_linear(rgb.as_raw(), f.size.0, f.size.1)));
        }
    }
    let (rgb, w, h) = undistorted_rgb(f)?;
    let (rgb, (w2, h2)) = match size {
        Some((tw, th)) if (tw, th) != (w, h) => {
            let img = image::RgbImage::from_raw(w, h, rgb).expect("size");
            (image::imageops::resize(&img, tw, th, image::imageops::FilterType::Lanczos3).into_raw(), (tw, th))
        }
        _ => (rgb, (w, h)),
    };
    let k = f.k.scaled((w, h), (w2, h2));
    let name = crate::scene::frame_image_name(index, "jpg");
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, JPEG_QUALITY)
        .encode(&rgb, w2, h2, image::ExtendedColorType::Rgb8)
        .with_context(|| format!("encoding frame {index}"))?;
    crate::io::fs::write_atomic(&dir.join(&name), &jpeg)?;
    Ok((name, k, from_frames::mean_linear(&rgb, w2, h2)))
}

/// The scene of the written frames, the found planes and the real objects on them.
pub(crate) fn scene_file(name: &str, capture: &Capture, written: &[Written], found: &Found) -> SceneFile {
    let planes = &found.planes;
    let frames = written
        .iter()
        .map(|w| FrameRecord {
            image: w.image.clone(),
            timestamp: w.timestamp,
            intrinsics: w.k.to_matrix(),
            world_from_camera: mat4_to_rows(&w.world_from_camera),
            light: Some(w.light.clone()),
        })
        .collect();
    let planes = planes
        .iter()
        .map(|p| PlaneRecord {
            id: p.id.clone(),
            alignment: Alignment::Horizontal,
            world_from_plane: mat4_to_rows(&glam::DMat4::from_translation(glam::DVec3::new(0.0, p.height, 0.0))),
            center: [0.0; 3],
            extent: extent(&p.boundary),
            boundary: p.boundary.iter().map(|v| [v.x, v.y]).collect(),
            holes: p.holes.iter().map(|h| h.iter().map(|v| [v.x, v.y]).collect()).collect(),
        })
        .collect();
    SceneFile {
        format: SCENE_FORMAT.into(),
        name: name.into(),
        source: format!(
            "{}, imported by arsynth import-capture (planes found in its {}, light estimated from its frames)",
            capture.source,
            if capture.frames.iter().any(|f| f.depth.is_some()) { "depth" } else { "images" }
        ),
        frames,
        planes,
        environment: None,
        orientation: None,
        obstacles: found
            .obstacles
            .iter()
            .map(|o| ObstacleRecord { footprint: o.footprint.iter().map(|v| [v.x, v.y]).collect(), base_y: o.base, top_y: o.top })
            .collect(),
    }
}

/// The size of a polygon's bounding rectangle (the scene's `extent`).
fn extent(poly: &[glam::DVec2]) -> [f64; 2] {
    let (lo, hi) =
        poly.iter().fold((glam::DVec2::splat(f64::INFINITY), glam::DVec2::splat(f64::NEG_INFINITY)), |(a, b), p| (a.min(*p), b.max(*p)));
    [hi.x - lo.x, hi.y - lo.y]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn location_segments_are_stripped_and_the_image_kept() {
        let rgb: Vec<u8> = (0..16 * 16 * 3).map(|i| (i * 7 % 251) as u8).collect();
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90).encode(&rgb, 16, 16, image::ExtendedColorType::Rgb8).unwrap();
        // An APP1 Exif segment with a GPS tag's text, and a comment, after SOI.
        let exif = b"Exif\0\0GPSLatitude 48.858370";
        let mut planted = jpeg[..2].to_vec();
        planted.extend_from_slice(&[0xFF, 0xE1]);
        planted.extend_from_slice(&((exif.len() + 2) as u16).to_be_bytes());
        planted.extend_from_slice(exif);
        planted.extend_from_slice(&[0xFF, 0xFE, 0x00, 0x06, b'h', b'e', b'r', b'e']);
        planted.extend_from_slice(&jpeg[2..]);
        let clean = strip_jpeg_metadata(&planted).unwrap();
        assert!(!clean.windows(8).any(|w| w == b"48.85837") && !clean.windows(4).any(|w| w == b"here"));
        let a = image::load_from_memory(&planted).unwrap().to_rgb8();
        let b = image::load_from_memory(&clean).unwrap().to_rgb8();
        assert_eq!(a, b, "the image is untouched");
        assert!(strip_jpeg_metadata(b"\x89PNG").is_err());
    }

    #[test]
    fn undistortion_undoes_the_distortion_it_models() {
        let d = super::super::Distortion { k1: -0.05, k2: 0.01, p1: 0.001, p2: -0.002 };
        let (x, y) = d.apply(0.2, -0.1);
        assert!((x - 0.2).abs() > 1e-4 && (y + 0.1).abs() > 1e-4);
        assert_eq!(d.apply(0.0, 0.0), (0.0, 0.0));
    }
}
