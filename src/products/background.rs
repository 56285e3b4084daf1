//! A frame's background photo, decoded, with what the camera effects match on it.

use anyhow::{bail, Context, Result};
use std::path::Path;

/// A decoded background frame and what the camera effects need to know about it.
pub(crate) struct Background {
    pub image: image::RgbImage,
    /// Its noise level (8-bit σ), when camera effects are on.
    pub noise_sigma: f32,
    /// Its JPEG quality, when it is a JPEG.
    pub jpeg_quality: Option<u8>,
}

/// Reads and decodes a scene frame's image, which must be `width × height`.
pub(crate) fn decode(path: &Path, width: u32, height: u32, camera_effects: bool) -> Result<Background> {
    let bytes = std::fs::read(path).with_context(|| format!("reading frame image {}", path.display()))?;
    let img = image::load_from_memory(&bytes).with_context(|| format!("decoding frame image {}", path.display()))?.to_rgb8();
    if img.dimensions() != (width, height) {
        bail!("frame image {} is {}×{}, the scene says {width}×{height}", path.display(), img.width(), img.height());
    }
    let noise_sigma = if camera_effects { super::camera_effects::noise_sigma(img.as_raw(), width as usize, height as usize) } else { 0.0 };
    Ok(Background { image: img, noise_sigma, jpeg_quality: super::camera_effects::jpeg_quality(&bytes) })
}
