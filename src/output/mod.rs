//! Writers: per-frame files (RGB, 16-bit mask, half NOCS EXR, float depth EXR, labels JSON)
//! and the dataset manifest. Every file is written to a temporary name in the same folder
//! and renamed, so a stopped run never leaves a file that looks complete but is not.

pub mod manifest;
pub mod objectron;

use crate::config::{ExrCompression, OutputConfig, RgbFormat};
use anyhow::{Context, Result};
use npyz::WriterBuilder;
use exr::prelude::*;
use std::io::{Cursor, Write};
use std::path::{Path, PathBuf};

/// The file names of frame `index` (DESIGN.md: 6-digit zero-padded).
pub struct FrameFiles {
    pub rgb: String,
    pub mask: String,
    pub nocs: String,
    pub depth: String,
    pub labels: String,
    pub heatmap: String,
    pub offsets: String,
    pub shape: String,
}

impl FrameFiles {
    pub fn new(index: usize, rgb: RgbFormat) -> Self {
        let ext = match rgb {
            RgbFormat::Jpeg => "jpg",
            RgbFormat::Png => "png",
        };
        FrameFiles {
            rgb: format!("{index:06}.rgb.{ext}"),
            mask: format!("{index:06}.mask.png"),
            nocs: format!("{index:06}.nocs.exr"),
            depth: format!("{index:06}.depth.exr"),
            labels: format!("{index:06}.labels.json"),
            heatmap: format!("{index:06}.heatmap.npy"),
            offsets: format!("{index:06}.offsets.npy"),
            shape: format!("{index:06}.shape.npy"),
        }
    }
}

/// Writes `data` to `path` atomically (temp file in the same folder, fsync-free rename).
pub fn write_atomic(path: &Path, data: &[u8]) -> Result<()> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let tmp = path.with_file_name(format!(".{name}.partial"));
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(data)?;
        f.flush()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e).with_context(|| format!("writing {}", path.display()));
    }
    Ok(())
}

/// Creates `dir` and proves it is writable, before any long work starts.
pub fn ensure_writable_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating output folder {}", dir.display()))?;
    let probe = dir.join(".arsynth-write-test");
    std::fs::write(&probe, b"ok").with_context(|| format!("output folder {} is not writable", dir.display()))?;
    std::fs::remove_file(&probe).with_context(|| format!("cleaning up {}", probe.display()))?;
    Ok(())
}

pub fn encode_rgb(rgb: &[u8], width: u32, height: u32, cfg: &OutputConfig) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(rgb.len() / 4);
    match cfg.rgb_format {
        RgbFormat::Jpeg => {
            // jpeg-encoder (SIMD) is several times faster than image's own encoder.
            let (w, h) = (u16::try_from(width)?, u16::try_from(height)?);
            jpeg_encoder::Encoder::new(&mut out, cfg.jpeg_quality)
                .encode(rgb, w, h, jpeg_encoder::ColorType::Rgb)
                .context("encoding JPEG")?;
        }
        RgbFormat::Png => {
            let enc = image::codecs::png::PngEncoder::new_with_quality(
                &mut out,
                image::codecs::png::CompressionType::Fast,
                image::codecs::png::FilterType::Adaptive,
            );
            image::ImageEncoder::write_image(enc, rgb, width, height, image::ExtendedColorType::Rgb8)?;
        }
    }
    Ok(out)
}

/// 16-bit greyscale PNG: 0 = background, k = object k.
pub fn encode_mask(ids: &[u16], width: u32, height: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    // The encoder takes native-endian samples and writes PNG's big-endian itself.
    let bytes: &[u8] = bytemuck::cast_slice(ids);
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    );
    image::ImageEncoder::write_image(enc, bytes, width, height, image::ExtendedColorType::L16)?;
    Ok(out)
}

fn encoding(c: ExrCompression) -> Encoding {
    let compression = match c {
        ExrCompression::None => Compression::Uncompressed,
        ExrCompression::Rle => Compression::RLE,
        ExrCompression::Zip => Compression::ZIP16,
    };
    Encoding { compression, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing }
}

/// NOCS as half-float R, G, B; `nocs` is RGBA half from the renderer, zero where uncovered.
pub fn encode_nocs(nocs: &[half::f16], width: u32, height: u32, c: ExrCompression) -> Result<Vec<u8>> {
    let w = width as usize;
    let channels = SpecificChannels::build().with_channel("R").with_channel("G").with_channel("B").with_pixel_fn(|p: Vec2<usize>| {
        let i = (p.y() * w + p.x()) * 4;
        (nocs[i], nocs[i + 1], nocs[i + 2])
    });
    let image = Image::from_encoded_channels((w, height as usize), encoding(c), channels);
    let mut cursor = Cursor::new(Vec::new());
    image.write().non_parallel().to_buffered(&mut cursor).context("encoding NOCS EXR")?;
    Ok(cursor.into_inner())
}

/// Depth as float channel Z: −Z metres, 0 where nothing was rendered.
pub fn encode_depth(depth: &[f32], width: u32, height: u32, c: ExrCompression) -> Result<Vec<u8>> {
    let w = width as usize;
    let channels = SpecificChannels::build().with_channel("Z").with_pixel_fn(|p: Vec2<usize>| (depth[p.y() * w + p.x()],));
    let image = Image::from_encoded_channels((w, height as usize), encoding(c), channels);
    let mut cursor = Cursor::new(Vec::new());
    image.write().non_parallel().to_buffered(&mut cursor).context("encoding depth EXR")?;
    Ok(cursor.into_inner())
}

/// 8-bit greyscale PNG (semantic masks: 0 = background, k = category k).
pub fn encode_grey8(values: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let enc = image::codecs::png::PngEncoder::new_with_quality(&mut out, image::codecs::png::CompressionType::Fast, image::codecs::png::FilterType::Adaptive);
    image::ImageEncoder::write_image(enc, values, width, height, image::ExtendedColorType::L8).context("encoding PNG")?;
    Ok(out)
}

/// A float32 array as NumPy's `.npy` (C order), for training targets.
pub fn encode_npy(data: &[f32], shape: &[u64]) -> Result<Vec<u8>> {
    anyhow::ensure!(shape.iter().product::<u64>() == data.len() as u64, "npy shape {shape:?} does not hold {} values", data.len());
    let mut out = Vec::with_capacity(data.len() * 4 + 128);
    let mut writer = npyz::WriteOptions::<f32>::new().default_dtype().shape(shape).writer(&mut out).begin_nd().context("writing npy header")?;
    writer.extend(data.iter().copied()).context("writing npy data")?;
    writer.finish().context("finishing npy")?;
    Ok(out)
}

/// Reads a NOCS EXR back (for tests, checks and previews): RGB per pixel.
pub fn read_nocs(path: &Path) -> Result<(usize, usize, Vec<[f32; 3]>)> {
    read_exr_rgb(path).with_context(|| format!("reading NOCS {}", path.display()))
}

/// The R, G, B channels of an EXR's first valid layer, row-major.
pub fn read_exr_rgb(path: &Path) -> Result<(usize, usize, Vec<[f32; 3]>)> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |res, _| (res.width(), res.height(), vec![[0f32; 3]; res.width() * res.height()]),
            |img: &mut (usize, usize, Vec<[f32; 3]>), pos, (r, g, b): (f32, f32, f32)| {
                let w = img.0;
                img.2[pos.y() * w + pos.x()] = [r, g, b];
            },
        )
        .first_valid_layer()
        .all_attributes()
        // Callers read many files in parallel: one thread per file avoids contention.
        .non_parallel()
        .from_file(path)?;
    Ok(image.layer_data.channel_data.pixels)
}

/// Reads a depth EXR back: Z per pixel.
pub fn read_depth(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .specific_channels()
        .required("Z")
        .collect_pixels(
            |res, _| (res.width(), res.height(), vec![0f32; res.width() * res.height()]),
            |img: &mut (usize, usize, Vec<f32>), pos, (z,): (f32,)| {
                let w = img.0;
                img.2[pos.y() * w + pos.x()] = z;
            },
        )
        .first_valid_layer()
        .all_attributes()
        // Callers read many files in parallel: one thread per file avoids contention.
        .non_parallel()
        .from_file(path)
        .with_context(|| format!("reading depth {}", path.display()))?;
    Ok(image.layer_data.channel_data.pixels)
}

/// Reads a 16-bit mask PNG back.
pub fn read_mask(path: &Path) -> Result<(u32, u32, Vec<u16>)> {
    let img = image::open(path).with_context(|| format!("reading mask {}", path.display()))?;
    let luma = match img {
        image::DynamicImage::ImageLuma16(l) => l,
        other => anyhow::bail!("mask {} is {:?}, expected 16-bit grey", path.display(), other.color()),
    };
    Ok((luma.width(), luma.height(), luma.into_raw()))
}

/// Every file below `root` (recursively) that `keep` accepts, in path order.
pub fn files_below(root: &Path, keep: impl Fn(&Path) -> bool) -> Result<Vec<PathBuf>> {
    let mut out = vec![];
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).with_context(|| format!("listing {}", dir.display()))? {
            let p = entry.with_context(|| format!("listing {}", dir.display()))?.path();
            if p.is_dir() {
                stack.push(p);
            } else if keep(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Total size of the files under `dir`.
pub fn folder_size(dir: &Path) -> u64 {
    let mut total = 0;
    let mut stack: Vec<PathBuf> = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        if let Ok(entries) = std::fs::read_dir(&d) {
            for e in entries.flatten() {
                match e.metadata() {
                    Ok(m) if m.is_dir() => stack.push(e.path()),
                    Ok(m) => total += m.len(),
                    Err(_) => {}
                }
            }
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_and_mask_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (5u32, 3u32);
        let nocs: Vec<half::f16> = (0..w * h * 4).map(|i| half::f16::from_f32((i % 7) as f32 / 7.0)).collect();
        let depth: Vec<f32> = (0..w * h).map(|i| i as f32 * 0.25).collect();
        let ids: Vec<u16> = (0..w * h).map(|i| (i * 4099) as u16).collect();
        for c in [ExrCompression::None, ExrCompression::Rle, ExrCompression::Zip] {
            let p = dir.path().join("n.exr");
            write_atomic(&p, &encode_nocs(&nocs, w, h, c).unwrap()).unwrap();
            let (rw, rh, back) = read_nocs(&p).unwrap();
            assert_eq!((rw, rh), (5, 3));
            for (i, px) in back.iter().enumerate() {
                for k in 0..3 {
                    assert_eq!(px[k], nocs[i * 4 + k].to_f32());
                }
            }
            let p = dir.path().join("d.exr");
            write_atomic(&p, &encode_depth(&depth, w, h, c).unwrap()).unwrap();
            assert_eq!(read_depth(&p).unwrap().2, depth);
        }
        let p = dir.path().join("m.png");
        write_atomic(&p, &encode_mask(&ids, w, h).unwrap()).unwrap();
        assert_eq!(read_mask(&p).unwrap().2, ids);
        // No temporary file is left behind.
        assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".partial")));
    }

    #[test]
    fn failed_write_names_the_file() {
        let err = write_atomic(Path::new("/nonexistent-dir/x.json"), b"{}").unwrap_err();
        assert!(format!("{err:#}").contains("/nonexistent-dir/x.json"));
    }
}
