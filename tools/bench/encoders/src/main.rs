//! Issue 28, item 3: what each of a frame's encoders costs per core, against the other crates
//! that could do its job, at equal output: the same pixels in (a dataset's own frames), the
//! sizes and (for JPEG) the error out. Not part of arsynth's build or CI:
//!
//!   cargo run --release --manifest-path tools/bench/encoders/Cargo.toml [--features turbojpeg] -- DATASET [FRAMES] [QUALITY]
//!
//! DATASET: frames written with `output.rgb_format = "png"` (lossless RGB to encode), e.g.
//! `arsynth generate --config png.toml --out DATASET`. The turbojpeg feature links the
//! system's libturbojpeg (Debian: libturbojpeg0-dev). Each candidate encodes every frame on
//! one thread; the figure is that thread's CPU time per frame (`CLOCK_THREAD_CPUTIME_ID`),
//! the best of three rounds.

use std::io::Cursor;
use std::path::{Path, PathBuf};

struct Frame {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    /// The RGB as arsynth writes it by default (its JPEG), for the decoders.
    jpeg: Vec<u8>,
    mask: Vec<u16>,
    nocs: Vec<half::f16>,
    depth: Vec<f32>,
}

fn thread_cpu_ms() -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid clock id and a timespec to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 * 1e3 + t.tv_nsec as f64 * 1e-6
}

/// Best of three rounds: CPU ms per frame and mean bytes per frame.
fn time(frames: &[Frame], encode: impl Fn(&Frame) -> Vec<u8>) -> (f64, f64) {
    let mut best = f64::INFINITY;
    let mut bytes = 0usize;
    for _ in 0..3 {
        let start = thread_cpu_ms();
        bytes = frames.iter().map(|f| encode(f).len()).sum();
        best = best.min(thread_cpu_ms() - start);
    }
    (best / frames.len() as f64, bytes as f64 / frames.len() as f64)
}

fn report(what: &str, (ms, bytes): (f64, f64), extra: &str) {
    println!("  {what:<44} {ms:>7.2} ms-core  {:>8.1} KiB{extra}", bytes / 1024.0);
}

/// PSNR of decoded JPEGs against the source frames, dB.
fn psnr(frames: &[Frame], encode: &dyn Fn(&Frame) -> Vec<u8>) -> f64 {
    let (mut se, mut n) = (0f64, 0usize);
    for f in frames {
        let back = image::load_from_memory(&encode(f)).unwrap().to_rgb8().into_raw();
        se += f.rgb.iter().zip(&back).map(|(a, b)| (*a as f64 - *b as f64).powi(2)).sum::<f64>();
        n += f.rgb.len();
    }
    10.0 * (255.0f64 * 255.0 / (se / n as f64)).log10()
}

fn read_frames(dataset: &Path, count: usize, quality: u8) -> Vec<Frame> {
    let mut stems: Vec<PathBuf> = Vec::new();
    let mut stack = vec![dataset.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() && !p.ends_with(".arsynth") {
                stack.push(p);
            } else if let Some(s) = p.to_str().and_then(|s| s.strip_suffix(".rgb.png")) {
                stems.push(PathBuf::from(s));
            }
        }
    }
    stems.sort();
    assert!(!stems.is_empty(), "no *.rgb.png under {}: write the dataset with output.rgb_format = \"png\"", dataset.display());
    stems
        .iter()
        .take(count)
        .map(|s| {
            let stem = s.to_str().unwrap();
            let rgb = image::open(format!("{stem}.rgb.png")).unwrap().to_rgb8();
            let (width, height) = rgb.dimensions();
            let mask = image::open(format!("{stem}.mask.png")).unwrap().to_luma16().into_raw();
            let nocs_img = exr::prelude::read_first_rgba_layer_from_file(
                format!("{stem}.nocs.exr"),
                |r, _| vec![half::f16::ZERO; r.width() * r.height() * 4],
                move |px: &mut Vec<half::f16>, p, (r, g, b, _a): (f32, f32, f32, f32)| {
                    let i = (p.y() * width as usize + p.x()) * 4;
                    px[i..i + 4].copy_from_slice(&[half::f16::from_f32(r), half::f16::from_f32(g), half::f16::from_f32(b), half::f16::ONE]);
                },
            )
            .unwrap();
            let depth_img = exr::prelude::read_first_flat_layer_from_file(format!("{stem}.depth.exr")).unwrap();
            let depth = depth_img.layer_data.channel_data.list[0].sample_data.values_as_f32().collect();
            let rgb = rgb.into_raw();
            let mut jpeg = Vec::new();
            jpeg_encoder::Encoder::new(&mut jpeg, quality).encode(&rgb, width as u16, height as u16, jpeg_encoder::ColorType::Rgb).unwrap();
            Frame { width, height, rgb, jpeg, mask, nocs: nocs_img.layer_data.channel_data.pixels, depth }
        })
        .collect()
}

fn jpeg_candidates(frames: &[Frame], quality: u8) {
    println!("JPEG at quality {quality} (arsynth: jpeg-encoder, SIMD)");
    let ours = |f: &Frame| {
        let mut out = Vec::new();
        jpeg_encoder::Encoder::new(&mut out, quality)
            .encode(&f.rgb, f.width as u16, f.height as u16, jpeg_encoder::ColorType::Rgb)
            .unwrap();
        out
    };
    let image_crate = |f: &Frame| {
        let mut out = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
            .encode(&f.rgb, f.width, f.height, image::ExtendedColorType::Rgb8)
            .unwrap();
        out
    };
    report("jpeg-encoder 0.6 (simd)", time(frames, ours), &format!("  PSNR {:.2} dB", psnr(frames, &ours)));
    report("image 0.25 JpegEncoder", time(frames, image_crate), &format!("  PSNR {:.2} dB", psnr(frames, &image_crate)));
    let subsampled = |f: &Frame| {
        let mut out = Vec::new();
        let mut e = jpeg_encoder::Encoder::new(&mut out, quality);
        e.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_2_0);
        e.encode(&f.rgb, f.width as u16, f.height as u16, jpeg_encoder::ColorType::Rgb).unwrap();
        out
    };
    report("jpeg-encoder (4:2:0)", time(frames, subsampled), &format!("  PSNR {:.2} dB", psnr(frames, &subsampled)));
    #[cfg(feature = "turbojpeg")]
    {
        for (name, subsamp) in
            [("turbojpeg (libjpeg-turbo 3, 4:4:4)", turbojpeg::Subsamp::None), ("turbojpeg (4:2:0)", turbojpeg::Subsamp::Sub2x2)]
        {
            let turbo = |f: &Frame| {
                let mut c = turbojpeg::Compressor::new().unwrap();
                c.set_quality(quality as i32).unwrap();
                c.set_subsamp(subsamp).unwrap();
                let image = turbojpeg::Image {
                    pixels: &f.rgb[..],
                    width: f.width as usize,
                    pitch: 3 * f.width as usize,
                    height: f.height as usize,
                    format: turbojpeg::PixelFormat::RGB,
                };
                c.compress_to_vec(image).unwrap()
            };
            let same = frames.iter().filter(|f| turbo(f) == ours(f)).count();
            report(
                name,
                time(frames, turbo),
                &format!("  PSNR {:.2} dB, {same} of {} frames byte-identical to jpeg-encoder's", psnr(frames, &turbo), frames.len()),
            );
        }
    }
    println!("JPEG decode (the background photos; arsynth: image 0.25 = zune-jpeg)");
    let dec = |f: &Frame| image::load_from_memory(&f.jpeg).unwrap().to_rgb8().into_raw();
    report("image 0.25 (zune-jpeg)", time(frames, dec), "  (size: decoded)");
    #[cfg(feature = "turbojpeg")]
    {
        let turbo = |f: &Frame| turbojpeg::decompress(&f.jpeg, turbojpeg::PixelFormat::RGB).unwrap().pixels;
        report("turbojpeg", time(frames, turbo), "  (size: decoded)");
    }
}

fn png_with(data: &[u8], f: &Frame, color: png::ColorType, depth: png::BitDepth, c: png::Compression, filter: png::Filter) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, f.width, f.height);
    enc.set_color(color);
    enc.set_depth(depth);
    enc.set_compression(c);
    enc.set_filter(filter);
    enc.write_header().unwrap().write_image_data(data).unwrap();
    out
}

fn png_candidates(frames: &[Frame]) {
    println!("PNG RGB (arsynth: image 0.25, CompressionType::Fast, FilterType::Adaptive)");
    let ours = |f: &Frame| {
        let mut out = Vec::new();
        let enc = image::codecs::png::PngEncoder::new_with_quality(
            &mut out,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Adaptive,
        );
        image::ImageEncoder::write_image(enc, &f.rgb, f.width, f.height, image::ExtendedColorType::Rgb8).unwrap();
        out
    };
    report("image Fast + Adaptive", time(frames, ours), "");
    use png::{BitDepth, ColorType, Compression, Filter};
    for (name, c, filter) in [
        ("png 0.18 Fastest + Up", Compression::Fastest, Filter::Up),
        ("png 0.18 Fastest + Paeth", Compression::Fastest, Filter::Paeth),
        ("png 0.18 Fast + Up", Compression::Fast, Filter::Up),
        ("png 0.18 Fast + Adaptive", Compression::Fast, Filter::Adaptive),
    ] {
        report(name, time(frames, |f| png_with(&f.rgb, f, ColorType::Rgb, BitDepth::Eight, c, filter)), "");
    }
    println!("PNG 16-bit mask (arsynth: image 0.25, Fast, Sub)");
    let be = |f: &Frame| f.mask.iter().flat_map(|v| v.to_be_bytes()).collect::<Vec<u8>>();
    let ours = |f: &Frame| {
        let mut out = Vec::new();
        let enc = image::codecs::png::PngEncoder::new_with_quality(
            &mut out,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Sub,
        );
        image::ImageEncoder::write_image(enc, bytemuck_u16(&f.mask), f.width, f.height, image::ExtendedColorType::L16).unwrap();
        out
    };
    report("image Fast + Sub", time(frames, ours), "");
    for (name, c, filter) in [
        ("png 0.18 Fastest + Sub", Compression::Fastest, Filter::Sub),
        ("png 0.18 Fastest + Up", Compression::Fastest, Filter::Up),
        ("png 0.18 Fast + NoFilter", Compression::Fast, Filter::NoFilter),
    ] {
        report(name, time(frames, |f| png_with(&be(f), f, ColorType::Grayscale, BitDepth::Sixteen, c, filter)), "");
    }
    let ours_cost = time(frames, |f| be(f));
    println!("  (the big-endian copy the png crate needs costs {:.2} ms-core of those)", ours_cost.0);
}

fn bytemuck_u16(v: &[u16]) -> &[u8] {
    // SAFETY: u16 has no padding; the slice's bytes, native order, as image's encoder takes them.
    unsafe { std::slice::from_raw_parts(v.as_ptr() as *const u8, v.len() * 2) }
}

fn exr_candidates(frames: &[Frame]) {
    use exr::prelude::*;
    println!("EXR NOCS (half RGB) and depth (float Z), the exr crate per compression (arsynth: RLE, its own run finder, same bytes)");
    for (name, c) in [
        ("none", Compression::Uncompressed),
        ("RLE", Compression::RLE),
        ("ZIP1", Compression::ZIP1),
        ("ZIP16", Compression::ZIP16),
        ("PIZ", Compression::PIZ),
    ] {
        let encoding = Encoding { compression: c, blocks: Blocks::ScanLines, line_order: LineOrder::Increasing };
        let nocs = |f: &Frame| {
            let w = f.width as usize;
            let channels =
                SpecificChannels::build().with_channel("R").with_channel("G").with_channel("B").with_pixel_fn(|p: Vec2<usize>| {
                    let i = (p.y() * w + p.x()) * 4;
                    (f.nocs[i], f.nocs[i + 1], f.nocs[i + 2])
                });
            let mut out = Cursor::new(Vec::new());
            Image::from_encoded_channels((w, f.height as usize), encoding.clone(), channels)
                .write()
                .non_parallel()
                .to_buffered(&mut out)
                .unwrap();
            out.into_inner()
        };
        let depth = |f: &Frame| {
            let w = f.width as usize;
            let channels = SpecificChannels::build().with_channel("Z").with_pixel_fn(|p: Vec2<usize>| (f.depth[p.y() * w + p.x()],));
            let mut out = Cursor::new(Vec::new());
            Image::from_encoded_channels((w, f.height as usize), encoding.clone(), channels)
                .write()
                .non_parallel()
                .to_buffered(&mut out)
                .unwrap();
            out.into_inner()
        };
        report(&format!("exr 1.74 NOCS {name}"), time(frames, nocs), "");
        report(&format!("exr 1.74 depth {name}"), time(frames, depth), "");
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dataset = PathBuf::from(args.get(1).expect("usage: encoders DATASET [FRAMES] [QUALITY]"));
    let count = args.get(2).map_or(24, |s| s.parse().unwrap());
    let quality = args.get(3).map_or(92, |s| s.parse().unwrap());
    let frames = read_frames(&dataset, count, quality);
    println!("{} frames of {}×{} from {}, one thread each", frames.len(), frames[0].width, frames[0].height, dataset.display());
    jpeg_candidates(&frames, quality);
    png_candidates(&frames);
    exr_candidates(&frames);
}
