//! Pixel codecs of the dataset's files: JPEG/PNG RGB, 16-bit mask PNG, half NOCS and float
//! depth EXR, 8-bit PNG, NumPy `.npy`; and the readers that load them (and HDR maps) back.

use anyhow::{Context, Result};
use exr::prelude::*;
use npyz::WriterBuilder;
use std::io::Cursor;
use std::path::Path;

/// How a frame's RGB is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RgbFormat {
    Jpeg,
    Png,
}

/// How NOCS and depth EXRs are compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExrCompression {
    None,
    Rle,
    Zip,
}

/// RGB8 as JPEG at `jpeg_quality` (1–100) or as PNG.
pub(crate) fn encode_rgb(rgb: &[u8], width: u32, height: u32, format: RgbFormat, jpeg_quality: u8) -> Result<Vec<u8>> {
    if format == RgbFormat::Jpeg {
        return encode_jpeg(rgb, width, height, jpeg_quality);
    }
    let mut out = Vec::with_capacity(rgb.len() / 4);
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    );
    image::ImageEncoder::write_image(enc, rgb, width, height, image::ExtendedColorType::Rgb8)?;
    Ok(out)
}

/// Baseline JPEG through libjpeg-turbo, chroma subsampled 4:2:0 below quality 90 and not at
/// all from 90 (jpeg-encoder's rule, which arsynth used before: the default 92 keeps object
/// edges' colour; a phone frame's own lower quality, matched by `camera.match_jpeg`, gets a
/// phone's subsampling too). The same size and error as jpeg-encoder's at a third of its CPU
/// (`tools/bench/encoders`). One compressor per thread.
fn encode_jpeg(rgb: &[u8], width: u32, height: u32, quality: u8) -> Result<Vec<u8>> {
    thread_local! {
        static COMPRESSOR: std::cell::RefCell<Option<turbojpeg::Compressor>> = const { std::cell::RefCell::new(None) };
    }
    COMPRESSOR.with(|cell| {
        let mut slot = cell.borrow_mut();
        let compressor = match slot.as_mut() {
            Some(c) => c,
            None => slot.insert(turbojpeg::Compressor::new().context("starting the JPEG encoder")?),
        };
        compressor.set_quality(i32::from(quality.clamp(1, 100))).context("setting the JPEG quality")?;
        let subsampling = if quality < 90 { turbojpeg::Subsamp::Sub2x2 } else { turbojpeg::Subsamp::None };
        compressor.set_subsamp(subsampling).context("setting JPEG subsampling")?;
        let (w, h) = (width as usize, height as usize);
        let image = turbojpeg::Image { pixels: rgb, width: w, pitch: 3 * w, height: h, format: turbojpeg::PixelFormat::RGB };
        compressor.compress_to_vec(image).context("encoding JPEG")
    })
}

/// 16-bit greyscale PNG: 0 = background, k = object k.
pub(crate) fn encode_mask(ids: &[u16], width: u32, height: u32) -> Result<Vec<u8>> {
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
pub(crate) fn encode_nocs(nocs: &[half::f16], width: u32, height: u32, c: ExrCompression) -> Result<Vec<u8>> {
    let w = width as usize;
    let channels = SpecificChannels::build().with_channel("R").with_channel("G").with_channel("B").with_pixel_fn(|p: Vec2<usize>| {
        let i = (p.y() * w + p.x()) * 4;
        (nocs[i], nocs[i + 1], nocs[i + 2])
    });
    let image = Image::from_encoded_channels((w, height as usize), encoding(c), channels);
    let component = |name: &str| ["R", "G", "B"].iter().position(|n| *n == name);
    write_scan_lines(image.write().non_parallel().infer_meta_data(), nocs, 4, component).context("encoding NOCS EXR")
}

/// Depth as float channel Z: −Z metres, 0 where nothing was rendered.
pub(crate) fn encode_depth(depth: &[f32], width: u32, height: u32, c: ExrCompression) -> Result<Vec<u8>> {
    let w = width as usize;
    let channels = SpecificChannels::build().with_channel("Z").with_pixel_fn(|p: Vec2<usize>| (depth[p.y() * w + p.x()],));
    let image = Image::from_encoded_channels((w, height as usize), encoding(c), channels);
    write_scan_lines(image.write().non_parallel().infer_meta_data(), depth, 1, |name| (name == "Z").then_some(0))
        .context("encoding depth EXR")
}

/// Writes a one-layer scan-line EXR with the exr crate's own headers, compression and chunk
/// writer, filling each block's lines straight from `pixels` (interleaved, `stride` samples
/// a pixel; `component` maps a channel name to its place in a pixel). `headers` come from
/// the same `Image` the crate would write (its pixel function is never called). The crate's
/// per-pixel path, which `encode_exr_generic` in the tests takes, cost more than its
/// compression (5.4 of 9.7 ms for a 640×480 NOCS map); the bytes are the same.
fn write_scan_lines<T: bytemuck::Pod>(
    headers: exr::meta::Headers,
    pixels: &[T],
    stride: usize,
    component: impl Fn(&str) -> Option<usize>,
) -> Result<Vec<u8>> {
    let header = headers.first().context("an EXR with no layer")?;
    let width = header.layer_size.width();
    anyhow::ensure!(
        pixels.len() == width * header.layer_size.height() * stride,
        "{} samples for a {}×{} image",
        pixels.len(),
        width,
        header.layer_size.height()
    );
    let sources: Vec<usize> = header
        .channels
        .list
        .iter()
        .map(|c| component(&c.name.to_string()).with_context(|| format!("no samples for channel {}", c.name)))
        .collect::<Result<_>>()?;
    let mut out = Cursor::new(Vec::with_capacity(std::mem::size_of_val(pixels) / 8));
    exr::block::write(&mut out, headers, true, |meta, chunks| {
        let blocks = meta.collect_ordered_block_data(|block| {
            let (x0, y0, w, h) = (block.pixel_position.x(), block.pixel_position.y(), block.pixel_size.x(), block.pixel_size.y());
            let mut line: Vec<T> = Vec::with_capacity(w);
            let mut data = Vec::with_capacity(w * h * sources.len() * std::mem::size_of::<T>());
            for y in y0..y0 + h {
                let row = &pixels[(y * width + x0) * stride..(y * width + x0 + w) * stride];
                for &k in &sources {
                    line.clear();
                    line.extend(row.chunks_exact(stride).map(|pixel| pixel[k]));
                    data.extend_from_slice(bytemuck::cast_slice(&line));
                }
            }
            data
        });
        use exr::block::writer::ChunksWriter;
        let header = &meta.headers[0];
        if header.compression != Compression::RLE || cfg!(target_endian = "big") {
            return chunks.on_progress(|_| ()).compress_all_blocks_sequential(&meta, blocks);
        }
        let layer_y = header.own_attributes.layer_position.y();
        let mut scratch = Vec::new();
        for (index, block) in blocks {
            let packed = rle_block(&block.data, &mut scratch);
            // As the crate does: compressed only where it is smaller.
            let compressed_pixels_le = if packed.len() < block.data.len() { packed } else { block.data };
            let y_coordinate = block.index.pixel_position.y() as i32 + layer_y;
            let compressed_block = exr::block::chunk::CompressedBlock::ScanLine(exr::block::chunk::CompressedScanLineBlock {
                y_coordinate,
                compressed_pixels_le,
            });
            chunks.write_chunk(index, exr::block::chunk::Chunk { layer_index: block.index.layer, compressed_block })?;
        }
        Ok(())
    })?;
    Ok(out.into_inner())
}

/// One block in OpenEXR's RLE, token for token as the exr crate writes it (`rle::compress_bytes`):
/// the little-endian bytes split into the even ones then the odd ones, each made the difference
/// to the one before (+128), then runs of 3–128 equal bytes as (length − 1, byte) and stretches
/// of others, up to 127, as (−length, bytes…). The crate's loop costs about a nanosecond a byte
/// on a frame's long runs of background; here runs are measured eight bytes at a time.
fn rle_block(data: &[u8], scratch: &mut Vec<u8>) -> Vec<u8> {
    let n = data.len();
    scratch.clear();
    scratch.resize(n, 0);
    split_and_difference(data, scratch);
    let d = &scratch[..];
    let mut out = Vec::with_capacity(n / 16 + 16);
    let mut start = 0;
    while start < n {
        let run = run_length(&d[start..n.min(start + 128)]);
        if run >= 3 {
            out.extend_from_slice(&[(run - 1) as u8, d[start]]);
            start += run;
            continue;
        }
        // A stretch: on until three equal bytes begin (or the end, or 127 bytes).
        let end = stretch_end(d, start, start + run);
        out.push((start as i64 - end as i64) as u8);
        out.extend_from_slice(&d[start..end]);
        start = end;
    }
    out
}

/// `out` = the even bytes of `data` then the odd ones, each the difference to the byte before
/// it in that order (+128), the first as it is: both steps in one pass over `data`.
fn split_and_difference(data: &[u8], out: &mut [u8]) {
    let n = data.len();
    if n == 0 {
        return;
    }
    let half = n.div_ceil(2);
    let (even, odd) = out.split_at_mut(half);
    even[0] = data[0];
    for (k, e) in even.iter_mut().enumerate().skip(1) {
        *e = data[2 * k].wrapping_sub(data[2 * k - 2]).wrapping_add(128);
    }
    if let Some(first) = odd.first_mut() {
        *first = data[1].wrapping_sub(data[2 * (half - 1)]).wrapping_add(128);
    }
    for (k, o) in odd.iter_mut().enumerate().skip(1) {
        *o = data[2 * k + 1].wrapping_sub(data[2 * k - 1]).wrapping_add(128);
    }
}

/// Where a stretch of literal bytes begun at `start` ends, scanning from `from`: at the first
/// place three equal bytes begin (with two more bytes after it), at 127 bytes, or at the end.
/// Eight places a step: a zero byte of (w ^ w»8) | (w ^ w»16) marks three equal bytes.
fn stretch_end(d: &[u8], start: usize, from: usize) -> usize {
    let n = d.len();
    let limit = n.min(start + 127);
    let mut end = from;
    while end + 10 <= n && end + 8 <= limit {
        let at = |i: usize| u64::from_le_bytes(d[i..i + 8].try_into().expect("eight bytes"));
        let three = (at(end) ^ at(end + 1)) | (at(end + 1) ^ at(end + 2));
        let zero = three.wrapping_sub(0x0101_0101_0101_0101) & !three & 0x8080_8080_8080_8080;
        if zero != 0 {
            return end + zero.trailing_zeros() as usize / 8;
        }
        end += 8;
    }
    while end < limit && !(end + 2 < n && d[end] == d[end + 1] && d[end + 1] == d[end + 2]) {
        end += 1;
    }
    end
}

/// How many of `bytes` (non-empty) from the first are equal to it.
fn run_length(bytes: &[u8]) -> usize {
    let first = bytes[0];
    let splat = u64::from_ne_bytes([first; 8]);
    let mut i = 0;
    while i + 8 <= bytes.len() {
        let word = u64::from_ne_bytes(bytes[i..i + 8].try_into().expect("eight bytes"));
        if word != splat {
            break;
        }
        i += 8;
    }
    i + bytes[i..].iter().take_while(|&&b| b == first).count()
}

/// 8-bit greyscale PNG (semantic masks: 0 = background, k = category k).
pub(crate) fn encode_grey8(values: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    );
    image::ImageEncoder::write_image(enc, values, width, height, image::ExtendedColorType::L8).context("encoding PNG")?;
    Ok(out)
}

/// A float32 array as NumPy's `.npy` (C order), for training targets.
pub(crate) fn encode_npy(data: &[f32], shape: &[u64]) -> Result<Vec<u8>> {
    anyhow::ensure!(shape.iter().product::<u64>() == data.len() as u64, "npy shape {shape:?} does not hold {} values", data.len());
    let mut out = Vec::with_capacity(data.len() * 4 + 128);
    let mut writer =
        npyz::WriteOptions::<f32>::new().default_dtype().shape(shape).writer(&mut out).begin_nd().context("writing npy header")?;
    writer.extend(data.iter().copied()).context("writing npy data")?;
    writer.finish().context("finishing npy")?;
    Ok(out)
}

/// Reads a NOCS EXR back (for tests, checks and previews): RGB per pixel.
pub fn read_nocs(path: &Path) -> Result<(usize, usize, Vec<[f32; 3]>)> {
    read_exr_rgb(path).with_context(|| format!("reading NOCS {}", path.display()))
}

/// The R, G, B channels of an EXR file's first valid layer, row-major.
pub(crate) fn read_exr_rgb(path: &Path) -> Result<(usize, usize, Vec<[f32; 3]>)> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    exr_rgb(&bytes)
}

/// The R, G, B channels of an EXR's first valid layer, row-major.
pub(crate) fn exr_rgb(bytes: &[u8]) -> Result<(usize, usize, Vec<[f32; 3]>)> {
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
        .from_buffered(Cursor::new(bytes))?;
    Ok(image.layer_data.channel_data.pixels)
}

/// Reads a depth EXR back: Z per pixel.
pub fn read_depth(path: &Path) -> Result<(usize, usize, Vec<f32>)> {
    let bytes = std::fs::read(path).with_context(|| format!("reading depth {}", path.display()))?;
    depth_from(&bytes).with_context(|| format!("reading depth {}", path.display()))
}

/// A depth EXR's Z per pixel.
pub(crate) fn depth_from(bytes: &[u8]) -> Result<(usize, usize, Vec<f32>)> {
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
        .from_buffered(Cursor::new(bytes))?;
    Ok(image.layer_data.channel_data.pixels)
}

/// Reads a 16-bit mask PNG back.
pub fn read_mask(path: &Path) -> Result<(u32, u32, Vec<u16>)> {
    let bytes = std::fs::read(path).with_context(|| format!("reading mask {}", path.display()))?;
    mask_from(&bytes).with_context(|| format!("reading mask {}", path.display()))
}

/// A 16-bit mask PNG's ids.
pub(crate) fn mask_from(bytes: &[u8]) -> Result<(u32, u32, Vec<u16>)> {
    let img = image::load_from_memory(bytes)?;
    let luma = match img {
        image::DynamicImage::ImageLuma16(l) => l,
        other => anyhow::bail!("expected 16-bit grey, found {:?}", other.color()),
    };
    Ok((luma.width(), luma.height(), luma.into_raw()))
}

/// Why an image file is cut short, if it is: a JPEG without its end-of-image marker, a PNG
/// without its IEND chunk, a WebP shorter than its RIFF header says. Decoders fill what is
/// missing of such files with grey without a word, so they are caught here, by the bytes.
/// Other formats: `None`.
pub(crate) fn truncation(path: &Path) -> Result<Option<String>> {
    use std::io::{Read, Seek, SeekFrom};
    let mut f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let len = f.metadata().with_context(|| format!("reading {}", path.display()))?.len();
    let mut head = [0u8; 12];
    let n = f.read(&mut head).with_context(|| format!("reading {}", path.display()))?;
    let head = &head[..n];
    let tail_len = len.min(64);
    let mut tail = vec![0u8; tail_len as usize];
    f.seek(SeekFrom::End(-(tail_len as i64)))
        .and_then(|_| f.read_exact(&mut tail))
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(why_truncated(head, &tail, len).map(|why| format!("{} is truncated: {why}", path.display())))
}

/// Why an image of `len` bytes that starts with `head` (its first 12 bytes) and ends with
/// `tail` (its last 64) is cut short, if it is (see [`truncation`]).
pub(crate) fn why_truncated(head: &[u8], tail: &[u8], len: u64) -> Option<String> {
    if head.starts_with(&[0xFF, 0xD8]) {
        // Encoders may pad after the marker; it must be among the last bytes.
        if !tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
            return Some("the JPEG has no end-of-image marker (FFD9)".into());
        }
    } else if head.starts_with(b"\x89PNG\r\n\x1a\n") {
        if !tail.ends_with(&[0x49, 0x45, 0x4E, 0x44, 0xAE, 0x42, 0x60, 0x82]) {
            return Some("the PNG does not end with its IEND chunk".into());
        }
    } else if head.len() == 12 && head.starts_with(b"RIFF") && &head[8..12] == b"WEBP" {
        let riff = u32::from_le_bytes([head[4], head[5], head[6], head[7]]) as u64 + 8;
        if len < riff {
            return Some(format!("the WebP's RIFF header says {riff} bytes, the file has {len}"));
        }
    }
    None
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
            crate::io::fs::write_atomic(&p, &encode_nocs(&nocs, w, h, c).unwrap()).unwrap();
            let (rw, rh, back) = read_nocs(&p).unwrap();
            assert_eq!((rw, rh), (5, 3));
            for (i, px) in back.iter().enumerate() {
                for k in 0..3 {
                    assert_eq!(px[k], nocs[i * 4 + k].to_f32());
                }
            }
            let p = dir.path().join("d.exr");
            crate::io::fs::write_atomic(&p, &encode_depth(&depth, w, h, c).unwrap()).unwrap();
            assert_eq!(read_depth(&p).unwrap().2, depth);
        }
        let p = dir.path().join("m.png");
        crate::io::fs::write_atomic(&p, &encode_mask(&ids, w, h).unwrap()).unwrap();
        assert_eq!(read_mask(&p).unwrap().2, ids);
        // No temporary file is left behind.
        assert!(std::fs::read_dir(dir.path()).unwrap().all(|e| !e.unwrap().file_name().to_string_lossy().ends_with(".partial")));
    }

    /// The exr crate's own per-pixel writer, which `write_scan_lines` must match byte for byte.
    fn encode_exr_generic(nocs: &[half::f16], depth: &[f32], w: usize, h: usize, c: ExrCompression) -> (Vec<u8>, Vec<u8>) {
        let n = SpecificChannels::build().with_channel("R").with_channel("G").with_channel("B").with_pixel_fn(|p: Vec2<usize>| {
            let i = (p.y() * w + p.x()) * 4;
            (nocs[i], nocs[i + 1], nocs[i + 2])
        });
        let d = SpecificChannels::build().with_channel("Z").with_pixel_fn(|p: Vec2<usize>| (depth[p.y() * w + p.x()],));
        let (mut a, mut b) = (Cursor::new(Vec::new()), Cursor::new(Vec::new()));
        Image::from_encoded_channels((w, h), encoding(c), n).write().non_parallel().to_buffered(&mut a).unwrap();
        Image::from_encoded_channels((w, h), encoding(c), d).write().non_parallel().to_buffered(&mut b).unwrap();
        (a.into_inner(), b.into_inner())
    }

    #[test]
    fn exr_lines_filled_directly_give_the_crates_own_bytes() {
        // Runs of zeros, smooth ramps and noise, at sizes that leave a partial ZIP block; the
        // wide one has runs past RLE's 128 bytes, runs of one to three bytes, stretches past
        // 127 and lines that do not compress (written raw).
        for (w, h) in [(37usize, 21usize), (640, 12)] {
            let mut state = 7u32;
            let mut noise = || {
                state = state.wrapping_mul(1664525).wrapping_add(1013904223);
                (state >> 8) as f32 / (1u32 << 24) as f32
            };
            let value = |x: usize, y: usize, noise: &mut dyn FnMut() -> f32| match (x, y) {
                (x, _) if x < 5 => 0.0,
                (_, y) if y > 17 => 0.0,
                (_, y) if y < 8 && w < 100 => x as f32 / w as f32,
                (x, y) if w > 100 && y % 4 == 0 => ((x / (y + 1)) % 3) as f32 * 0.25,
                (x, y) if w > 100 && y % 4 == 1 && x > 300 => 0.0,
                (x, y) if w > 100 && y % 4 == 2 => (x % 2) as f32,
                _ => noise(),
            };
            let nocs: Vec<half::f16> = (0..w * h * 4)
                .map(|i| {
                    let v = value((i / 4) % w, (i / 4) / w, &mut noise);
                    half::f16::from_f32(v + (i % 4) as f32 * 0.01)
                })
                .collect();
            let depth: Vec<f32> = (0..w * h).map(|i| if i % w < 9 || (w > 100 && i % w > 500) { 0.0 } else { 0.4 + noise() }).collect();
            for c in [ExrCompression::None, ExrCompression::Rle, ExrCompression::Zip] {
                let (n, d) = encode_exr_generic(&nocs, &depth, w, h, c);
                assert_eq!(encode_nocs(&nocs, w as u32, h as u32, c).unwrap(), n, "NOCS {c:?} {w}×{h}");
                assert_eq!(encode_depth(&depth, w as u32, h as u32, c).unwrap(), d, "depth {c:?} {w}×{h}");
            }
        }
        let depth = vec![0.0f32; 37 * 21];
        assert!(encode_depth(&depth[1..], 37, 21, ExrCompression::Rle).is_err());
    }

    /// The exr crate's RLE token loop (`rle::pack_rle_tokens`, private there), as the oracle.
    fn crate_tokens(data: &[u8]) -> Vec<u8> {
        let (mut out, mut run_start, mut run_end) = (Vec::new(), 0, 1);
        while run_start < data.len() {
            while run_end < data.len() && data[run_start] == data[run_end] && ((run_end - run_start) as i32) - 1 < 127 {
                run_end += 1;
            }
            if run_end - run_start >= 3 {
                out.push((((run_end - run_start) as i32) - 1) as u8);
                out.push(data[run_start]);
                run_start = run_end;
            } else {
                while run_end < data.len()
                    && (run_end + 1 >= data.len()
                        || data[run_end] != data[run_end + 1]
                        || run_end + 2 >= data.len()
                        || data[run_end + 1] != data[run_end + 2])
                    && run_end - run_start < 127
                {
                    run_end += 1;
                }
                out.push(((run_start as i32) - (run_end as i32)) as u8);
                out.extend_from_slice(&data[run_start..run_end]);
                run_start = run_end;
                run_end += 1;
            }
        }
        out
    }

    #[test]
    fn rle_tokens_are_the_crates_on_every_kind_of_run() {
        let mut state = 11u32;
        let mut next = move || {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            state >> 16
        };
        for case in 0..400 {
            // Stretches of repeated bytes with lengths around the token limits, and noise.
            let mut raw = Vec::new();
            while raw.len() < 50 + case * 7 {
                let len = [1, 2, 3, 4, 7, 8, 9, 126, 127, 128, 129, 200, 300][next() as usize % 13];
                let byte = if next() % 3 == 0 { 0 } else { next() as u8 };
                if next() % 4 == 0 {
                    raw.extend((0..len).map(|_| next() as u8));
                } else {
                    raw.extend(std::iter::repeat_n(byte, len));
                }
            }
            raw.truncate(raw.len() - (case % 3));
            // What rle_block codes: the even then odd bytes, delta-coded.
            let mut coded: Vec<u8> = raw.iter().step_by(2).chain(raw.iter().skip(1).step_by(2)).copied().collect();
            for i in (1..coded.len()).rev() {
                coded[i] = coded[i].wrapping_sub(coded[i - 1]).wrapping_add(128);
            }
            assert_eq!(rle_block(&raw, &mut Vec::new()), crate_tokens(&coded), "case {case}");
        }
    }

    #[test]
    fn truncated_jpegs_and_pngs_are_caught() {
        let dir = tempfile::tempdir().unwrap();
        let rgb: Vec<u8> = (0..32 * 24 * 3).map(|i| (i % 251) as u8).collect();
        for (name, bytes) in [
            ("a.jpg", encode_rgb(&rgb, 32, 24, RgbFormat::Jpeg, 90).unwrap()),
            ("a.png", encode_rgb(&rgb, 32, 24, RgbFormat::Png, 90).unwrap()),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, &bytes).unwrap();
            assert_eq!(truncation(&p).unwrap(), None, "{name} whole");
            std::fs::write(&p, &bytes[..bytes.len() * 2 / 3]).unwrap();
            let why = truncation(&p).unwrap().expect("cut short");
            assert!(why.contains(name) && why.contains("truncated"), "{why}");
        }
    }
}
