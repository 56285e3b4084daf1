//! Writes one frame's files: RGB, 16-bit mask, half NOCS EXR, float depth EXR, the
//! training targets when asked for, and the labels last, so a frame with labels has all
//! its files. Every file is written atomically.

use crate::config::OutputConfig;
use crate::cpu_time::{thread_ms, CpuStages};
use crate::io::codec::{encode_depth, encode_mask, encode_nocs, encode_npy, encode_rgb};
use crate::io::fs::write_atomic;
use crate::io::journal::FileRecord;
use crate::io::layout::FrameFiles;
use crate::products::{mobilepose::NUM_OFFSETS, FrameProducts};
use crate::render::RenderOutput;
use anyhow::Result;
use std::path::Path;
use std::time::Instant;

/// Milliseconds spent encoding and writing one frame, wall and (`cpu`) this thread's CPU.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct WriteTimes {
    pub encode_ms: f64,
    pub write_ms: f64,
    pub cpu: CpuStages,
}

/// `encode()`'s result and the thread CPU milliseconds it took.
fn timed(encode: impl FnOnce() -> Result<Vec<u8>>) -> Result<(Vec<u8>, f64)> {
    let start = thread_ms();
    let bytes = encode()?;
    Ok((bytes, thread_ms() - start))
}

/// Encodes and writes the frame into its sequence folder `dataset/rel_dir`; the records of
/// the files written (paths relative to the dataset), for the journal.
pub(crate) fn write_frame(
    dataset: &Path,
    rel_dir: &str,
    files: &FrameFiles,
    products: &FrameProducts,
    render: &RenderOutput,
    cfg: &OutputConfig,
) -> Result<(WriteTimes, Vec<FileRecord>)> {
    let (w, h) = (render.width, render.height);
    let t0 = Instant::now();
    let mut cpu = CpuStages::default();
    // The image planes two at a time (frames are already encoded side by side, at most
    // `output.max_in_flight` of them: on many cores that alone leaves cores idle).
    let quality = products.jpeg_quality.unwrap_or(cfg.jpeg_quality);
    let (colour, geometry) = rayon::join(
        || {
            Ok::<_, anyhow::Error>((
                timed(|| encode_rgb(&products.rgb, w, h, cfg.rgb_format, quality))?,
                timed(|| encode_mask(&render.ids, w, h))?,
            ))
        },
        || {
            Ok::<_, anyhow::Error>((
                timed(|| encode_nocs(&render.nocs, w, h, cfg.exr_compression))?,
                timed(|| encode_depth(&render.depth, w, h, cfg.exr_compression))?,
            ))
        },
    );
    let (((rgb, rgb_ms), (mask, mask_ms)), ((nocs, nocs_ms), (depth, depth_ms))) = (colour?, geometry?);
    (cpu.encode_rgb, cpu.encode_mask, cpu.encode_nocs, cpu.encode_depth) = (rgb_ms, mask_ms, nocs_ms, depth_ms);
    let mut clock = thread_ms();
    let mut lap = |slot: &mut f64| {
        let now = thread_ms();
        *slot += now - clock;
        clock = now;
    };
    let mut out: Vec<(String, Vec<u8>)> =
        vec![(files.rgb(cfg.rgb_format), rgb), (files.mask.clone(), mask), (files.nocs.clone(), nocs), (files.depth.clone(), depth)];
    if let Some(t) = &products.targets {
        out.push((files.heatmap.clone(), encode_npy(&t.heatmap, &[t.rows as u64, t.cols as u64])?));
        out.push((files.offsets.clone(), encode_npy(&t.offsets, &[t.rows as u64, t.cols as u64, NUM_OFFSETS as u64])?));
        out.push((files.shape.clone(), encode_npy(&t.shape, &[t.shape_rows as u64, t.shape_cols as u64, 4])?));
    }
    // Labels last: a frame with labels has all its files.
    out.push((files.labels.clone(), super::frame_arrays::labels_json(&products.labels)?));
    let records: Vec<FileRecord> = out.iter().map(|(name, bytes)| FileRecord::of(format!("{rel_dir}/{name}"), bytes)).collect();
    lap(&mut cpu.encode_other);
    let t1 = Instant::now();
    let dir = dataset.join(rel_dir);
    for (name, bytes) in &out {
        write_atomic(&dir.join(name), bytes)?;
    }
    lap(&mut cpu.write);
    let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
    Ok((WriteTimes { encode_ms: ms(t0, t1), write_ms: ms(t1, Instant::now()), cpu }, records))
}
