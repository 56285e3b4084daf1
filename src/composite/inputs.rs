//! Cut-outs and backgrounds: found recursively, decoded by content (not extension), the
//! cut-outs filtered for the trivial errors the paper removes before use, the backgrounds
//! checked (readable header, plausible size, not truncated) without decoding them all.
//! Verdicts are cached in the dataset folder (`cache`).

use super::cache::judge_all;
use super::config::FilterConfig;
use crate::io::fs::portable_path;
use anyhow::{bail, Context, Result};
use image::{DynamicImage, RgbImage, RgbaImage};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const CUTOUT_EXTENSIONS: [&str; 2] = ["png", "webp"];
const BACKGROUND_EXTENSIONS: [&str; 4] = ["jpg", "jpeg", "png", "webp"];

/// Files under `root` with one of `extensions` (case-insensitive), sorted.
pub(crate) fn find_images(root: &Path, extensions: &[&str]) -> Result<Vec<PathBuf>> {
    if !root.exists() {
        bail!("{}: no such folder", root.display());
    }
    if !root.is_dir() {
        bail!("{} is a file, not a folder of images", root.display());
    }
    crate::io::fs::files_below(root, |p| {
        p.extension().and_then(|e| e.to_str()).is_some_and(|e| extensions.contains(&e.to_ascii_lowercase().as_str()))
    })
}

/// Decodes by the file's content: a JPEG renamed `.png` is still read (and then judged).
pub(crate) fn decode(path: &Path) -> Result<DynamicImage> {
    let img = image::ImageReader::open(path)
        .with_context(|| format!("opening {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("reading {}", path.display()))?
        .decode()
        .with_context(|| format!("decoding {}", path.display()))?;
    if img.width() == 0 || img.height() == 0 {
        bail!("{} is an empty (zero-size) image", path.display());
    }
    Ok(img)
}

/// Why a cut-out or background was not used. Codes are stable (they appear in `rejected.json`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Rejection {
    Unreadable,
    /// No alpha channel at all (e.g. a JPEG saved as .png).
    NoAlpha,
    /// Alpha present but (nearly) everywhere opaque: no real cut-out.
    Opaque,
    TooSmall,
    NearlyEmpty,
    /// The object covers most of the image border: cut from a larger picture.
    TouchesBorder,
    /// Alpha is noise: no dominant connected object, or mostly partial values.
    NoisyAlpha,
    /// A background larger than `filter.max_background_megapixels` (a decompression bomb?).
    TooLarge,
    /// The file ends before its image does (a JPEG without its end marker, a PNG without IEND).
    Truncated,
}

/// What judging an input found (cached per file in the dataset, `cache`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) enum Verdict {
    /// Usable; its size.
    Accepted {
        width: u32,
        height: u32,
    },
    Rejected {
        reason: Rejection,
        detail: String,
    },
}

impl Verdict {
    /// Whether the verdict holds until the file changes: not a file that could not be read
    /// (it may be a passing I/O error; judging it again is cheap).
    fn lasts(&self) -> bool {
        !matches!(self, Verdict::Rejected { reason: Rejection::Unreadable, .. })
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Rejected {
    /// Which input it was in (`cutouts`, `distractors`, `backgrounds`) …
    pub input: String,
    /// … and its path there (relative to that input's root, which the manifest records).
    pub file: String,
    pub reason: Rejection,
    pub detail: String,
}

/// A usable cut-out: where it is and its category.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Cutout {
    pub file: PathBuf,
    pub category: String,
    pub width: u32,
    pub height: u32,
}

/// Judges one decoded image; `Ok` with the RGBA pixels when usable.
pub(crate) fn judge(img: DynamicImage, f: &FilterConfig) -> std::result::Result<RgbaImage, (Rejection, String)> {
    let (w, h) = (img.width(), img.height());
    if !img.color().has_alpha() {
        return Err((Rejection::NoAlpha, format!("{:?} has no alpha channel", img.color())));
    }
    if w < f.min_size || h < f.min_size {
        return Err((Rejection::TooSmall, format!("{w}×{h} is below the minimum side of {} px", f.min_size)));
    }
    let rgba = img.to_rgba8();
    let alpha: Vec<u8> = rgba.pixels().map(|p| p.0[3]).collect();
    let n = alpha.len() as f64;
    let solid = alpha.iter().filter(|&&a| a >= 128).count();
    let opaque = alpha.iter().filter(|&&a| a >= 250).count();
    let visible = alpha.iter().filter(|&&a| a > 0).count();
    let partial = alpha.iter().filter(|&&a| (13..=242).contains(&a)).count();
    if (solid as f64) < f.min_object_fraction * n {
        return Err((
            Rejection::NearlyEmpty,
            format!(
                "{:.2} % of pixels are object (alpha ≥ 0.5), at least {:.2} % needed",
                100.0 * solid as f64 / n,
                100.0 * f.min_object_fraction
            ),
        ));
    }
    if opaque as f64 >= f.max_opaque_fraction * n {
        return Err((Rejection::Opaque, format!("{:.1} % of pixels are opaque: no real transparency", 100.0 * opaque as f64 / n)));
    }
    let border: Vec<u8> = (0..w)
        .flat_map(|x| [alpha[x as usize], alpha[((h - 1) * w + x) as usize]])
        .chain((0..h).flat_map(|y| [alpha[(y * w) as usize], alpha[(y * w + w - 1) as usize]]))
        .collect();
    let on_border = border.iter().filter(|&&a| a >= 128).count() as f64 / border.len() as f64;
    if on_border > f.max_border_fraction {
        return Err((Rejection::TouchesBorder, format!("the object covers {:.0} % of the image border", 100.0 * on_border)));
    }
    let largest = largest_component(&alpha, w as usize, h as usize);
    if (largest as f64) < f.min_main_component * solid as f64 || partial as f64 > f.max_partial_fraction * visible as f64 {
        return Err((
            Rejection::NoisyAlpha,
            format!(
                "largest connected part holds {:.0} % of the object, {:.0} % of visible pixels are partly transparent",
                100.0 * largest as f64 / solid as f64,
                100.0 * partial as f64 / visible.max(1) as f64
            ),
        ));
    }
    Ok(rgba)
}

/// Pixels in the largest 8-connected region of alpha ≥ 0.5.
fn largest_component(alpha: &[u8], w: usize, h: usize) -> usize {
    let mut seen = vec![false; alpha.len()];
    let mut best = 0;
    let mut stack = vec![];
    for start in 0..alpha.len() {
        if seen[start] || alpha[start] < 128 {
            continue;
        }
        let mut size = 0;
        seen[start] = true;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            let (x, y) = ((i % w) as i64, (i / w) as i64);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if !seen[j] && alpha[j] >= 128 {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        best = best.max(size);
    }
    best
}

/// The category of a cut-out: its folder below the root (mapped through `categories`),
/// `default_category` for files directly in the root.
pub(crate) fn category(root: &Path, file: &Path, categories: &BTreeMap<String, String>, default_category: &str) -> String {
    let folder =
        file.parent().and_then(|p| p.strip_prefix(root).ok()).and_then(|p| p.components().next()).and_then(|c| c.as_os_str().to_str());
    match folder {
        Some(f) => categories.get(f).cloned().unwrap_or_else(|| f.to_string()),
        None => default_category.to_string(),
    }
}

/// Every cut-out under `root`, judged in parallel (in path order), through the cache in
/// `dataset`; also how many verdicts came from the cache.
pub(crate) fn load_cutouts(
    dataset: &Path,
    input: &str,
    root: &Path,
    f: &FilterConfig,
    categories: &BTreeMap<String, String>,
    default_category: &str,
) -> Result<(Vec<Cutout>, Vec<Rejected>, usize)> {
    let files = find_images(root, &CUTOUT_EXTENSIONS)?;
    if files.is_empty() {
        bail!("no cut-outs (.png or .webp) under {}", root.display());
    }
    let settings = serde_json::to_value(f).expect("filters serialize");
    let judged = judge_all(
        dataset,
        "cutouts",
        root,
        &settings,
        files,
        |p| match decode(p) {
            Ok(img) => match judge(img, f) {
                Ok(rgba) => Verdict::Accepted { width: rgba.width(), height: rgba.height() },
                Err((reason, detail)) => Verdict::Rejected { reason, detail },
            },
            Err(e) => Verdict::Rejected { reason: Rejection::Unreadable, detail: format!("{e:#}") },
        },
        Verdict::lasts,
    )?;
    let mut ok = vec![];
    let mut rejected = vec![];
    for (p, v) in judged.verdicts {
        match v {
            Verdict::Accepted { width, height } => {
                ok.push(Cutout { category: category(root, &p, categories, default_category), file: p, width, height })
            }
            Verdict::Rejected { reason, detail } => {
                rejected.push(Rejected { input: input.into(), file: portable_path(root, &p), reason, detail })
            }
        }
    }
    Ok((ok, rejected, judged.cached))
}

/// Every background under `root`, checked without decoding: a readable header, a non-zero
/// size no larger than `filter.max_background_megapixels`, a complete file. Through the cache
/// in `dataset`; the usable ones, the rejected ones, how many verdicts came from the cache.
pub(crate) fn load_backgrounds(dataset: &Path, root: &Path, f: &FilterConfig) -> Result<(Vec<PathBuf>, Vec<Rejected>, usize)> {
    let files = find_images(root, &BACKGROUND_EXTENSIONS)?;
    if files.is_empty() {
        bail!("no background photos (.jpg, .png, .webp) under {}", root.display());
    }
    let settings = serde_json::json!({ "max_background_megapixels": f.max_background_megapixels });
    let judged =
        judge_all(dataset, "backgrounds", root, &settings, files, |p| judge_background(p, f.max_background_megapixels), Verdict::lasts)?;
    let (mut ok, mut rejected) = (vec![], vec![]);
    for (p, v) in judged.verdicts {
        match v {
            Verdict::Accepted { .. } => ok.push(p),
            Verdict::Rejected { reason, detail } => {
                rejected.push(Rejected { input: "backgrounds".into(), file: portable_path(root, &p), reason, detail })
            }
        }
    }
    Ok((ok, rejected, judged.cached))
}

fn judge_background(p: &Path, max_megapixels: f64) -> Verdict {
    let reject = |reason, detail: String| Verdict::Rejected { reason, detail };
    let dims = image::ImageReader::open(p)
        .map_err(anyhow::Error::from)
        .and_then(|r| r.with_guessed_format().map_err(anyhow::Error::from))
        .and_then(|r| r.into_dimensions().map_err(anyhow::Error::from));
    let (w, h) = match dims {
        Ok(d) => d,
        Err(e) => return reject(Rejection::Unreadable, format!("not a readable image: {e:#}")),
    };
    if w == 0 || h == 0 {
        return reject(Rejection::Unreadable, format!("an empty ({w}×{h}) image"));
    }
    let megapixels = w as f64 * h as f64 / 1e6;
    if megapixels > max_megapixels {
        return reject(
            Rejection::TooLarge,
            format!("{w}×{h} is {megapixels:.0} MP, above filter.max_background_megapixels = {max_megapixels}"),
        );
    }
    match crate::io::codec::truncation(p) {
        Ok(None) => {}
        Ok(Some(why)) => return reject(Rejection::Truncated, why),
        Err(e) => return reject(Rejection::Unreadable, format!("{e:#}")),
    }
    // Whole at both ends but perhaps not between: decoded once here (the verdict is cached),
    // so that a background which would fail mid-run is rejected instead.
    match decode(p) {
        Ok(_) => Verdict::Accepted { width: w, height: h },
        Err(e) => reject(Rejection::Unreadable, format!("does not decode: {e:#}")),
    }
}

/// A background decoded to RGB.
pub(crate) fn decode_background(p: &Path) -> Result<RgbImage> {
    Ok(decode(p).with_context(|| format!("background {}", p.display()))?.to_rgb8())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> FilterConfig {
        FilterConfig::default()
    }

    fn disc(w: u32, h: u32, r: f64) -> RgbaImage {
        RgbaImage::from_fn(w, h, |x, y| {
            let d = ((x as f64 + 0.5 - w as f64 / 2.0).powi(2) + (y as f64 + 0.5 - h as f64 / 2.0).powi(2)).sqrt();
            image::Rgba([200, 50, 50, if d < r { 255 } else { 0 }])
        })
    }

    #[test]
    fn a_clean_cutout_passes_and_trivial_errors_are_named() {
        assert!(judge(DynamicImage::ImageRgba8(disc(64, 48, 20.0)), &cfg()).is_ok());
        let rgb = DynamicImage::ImageRgb8(RgbImage::new(64, 64));
        assert_eq!(judge(rgb, &cfg()).unwrap_err().0, Rejection::NoAlpha);
        assert_eq!(judge(DynamicImage::ImageRgba8(disc(3, 3, 1.0)), &cfg()).unwrap_err().0, Rejection::TooSmall);
        assert_eq!(judge(DynamicImage::ImageRgba8(RgbaImage::new(64, 64)), &cfg()).unwrap_err().0, Rejection::NearlyEmpty);
        let full = RgbaImage::from_pixel(64, 64, image::Rgba([1, 2, 3, 255]));
        assert_eq!(judge(DynamicImage::ImageRgba8(full), &cfg()).unwrap_err().0, Rejection::Opaque);
        assert_eq!(judge(DynamicImage::ImageRgba8(disc(64, 64, 40.0)), &cfg()).unwrap_err().0, Rejection::TouchesBorder);
        // Salt-and-pepper alpha: no dominant component.
        let noise =
            RgbaImage::from_fn(64, 64, |x, y| image::Rgba([9, 9, 9, if (x * 7 + y * 13) % 5 == 0 && (x + y) % 2 == 0 { 255 } else { 0 }]));
        assert_eq!(judge(DynamicImage::ImageRgba8(noise), &cfg()).unwrap_err().0, Rejection::NoisyAlpha);
    }

    #[test]
    fn category_from_folder_or_map() {
        let root = Path::new("/c");
        let map: BTreeMap<String, String> = [("sneakers".to_string(), "shoe".to_string())].into();
        assert_eq!(category(root, Path::new("/c/sneakers/a.png"), &map, "x"), "shoe");
        assert_eq!(category(root, Path::new("/c/mugs/b/a.png"), &map, "x"), "mugs");
        assert_eq!(category(root, Path::new("/c/a.png"), &map, "x"), "x");
    }
}
