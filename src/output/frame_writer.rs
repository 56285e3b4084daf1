//! Writes one frame's files: RGB, 16-bit mask, half NOCS EXR, float depth EXR, the
//! training targets when asked for, and the labels last, so a frame with labels has all
//! its files. Every file is written atomically.

use crate::config::OutputConfig;
use crate::io::codec::{encode_depth, encode_mask, encode_nocs, encode_npy, encode_rgb};
use crate::io::fs::write_atomic;
use crate::io::layout::FrameFiles;
use crate::products::{mobilepose::NUM_OFFSETS, FrameProducts};
use crate::render::RenderOutput;
use anyhow::{Context, Result};
use std::path::Path;
use std::time::Instant;

/// Milliseconds spent encoding and writing one frame.
#[derive(Clone, Copy, Debug, Default)]
pub struct WriteTimes {
    pub encode_ms: f64,
    pub write_ms: f64,
}

/// Encodes and writes the frame into its sequence folder `dir`.
pub fn write_frame(
    dir: &Path,
    files: &FrameFiles,
    products: &FrameProducts,
    render: &RenderOutput,
    cfg: &OutputConfig,
) -> Result<WriteTimes> {
    let (w, h) = (render.width, render.height);
    let t0 = Instant::now();
    let rgb = encode_rgb(&products.rgb, w, h, cfg.rgb_format, products.jpeg_quality.unwrap_or(cfg.jpeg_quality))?;
    let mask = encode_mask(&render.ids, w, h)?;
    let nocs = encode_nocs(&render.nocs, w, h, cfg.exr_compression)?;
    let depth = encode_depth(&render.depth, w, h, cfg.exr_compression)?;
    let json = serde_json::to_vec_pretty(&products.labels).context("serializing labels")?;
    let targets = match &products.targets {
        None => None,
        Some(t) => Some([
            encode_npy(&t.heatmap, &[t.rows as u64, t.cols as u64])?,
            encode_npy(&t.offsets, &[t.rows as u64, t.cols as u64, NUM_OFFSETS as u64])?,
            encode_npy(&t.shape, &[t.shape_rows as u64, t.shape_cols as u64, 4])?,
        ]),
    };
    let t1 = Instant::now();
    write_atomic(&dir.join(files.rgb(cfg.rgb_format)), &rgb)?;
    write_atomic(&dir.join(&files.mask), &mask)?;
    write_atomic(&dir.join(&files.nocs), &nocs)?;
    write_atomic(&dir.join(&files.depth), &depth)?;
    if let Some([heatmap, offsets, shape]) = targets {
        write_atomic(&dir.join(&files.heatmap), &heatmap)?;
        write_atomic(&dir.join(&files.offsets), &offsets)?;
        write_atomic(&dir.join(&files.shape), &shape)?;
    }
    // Labels last: a frame with labels has all its files.
    write_atomic(&dir.join(&files.labels), &json)?;
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok(WriteTimes { encode_ms: ms(t0, t1), write_ms: ms(t1, Instant::now()) })
}
