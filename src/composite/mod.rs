//! Synthetic-2D (`arsynth composite`): alpha-cut photos pasted onto background photos,
//! as the paper's second synthetic set. Cut-outs are filtered for trivial errors first and
//! backgrounds checked (`inputs`, verdicts cached in the dataset folder); each composite's
//! layout (background crop, pastes, occlusion) is drawn once and rendered with one or every
//! blending mode (`make`); labels come from the layout, never from the blending.
//!
//! Per composite: `<index>.<blend>.rgb.jpg` per mode, `<index>.mask.png` (16-bit
//! instances), `<index>.semantic.png` (8-bit category index), `<index>.labels.json`. The
//! composites come in units (`run`) that shards make and journal; `merge` then writes
//! `coco.json`, `rejected.json` and `manifest.json` (a one-process run merges at its end).

pub(crate) mod blend;
mod cache;
pub(crate) mod config;
pub(crate) mod inputs;
mod make;
mod merge;
pub(crate) mod paste;
pub(crate) mod run;

use crate::io::layout::{CHECKSUMS_FILE, COCO_FILE, MANIFEST_FILE, REJECTED_FILE};
use crate::io::ledger::JobKind;
use anyhow::{bail, Context, Result};
use config::CompositeConfig;
use inputs::{Cutout, Rejected};
pub(crate) use merge::merge;
use merge::{CompositeInputs, RunConfig};
use paste::{BackgroundCrop, Paste};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// How a Synthetic-2D dataset identifies itself to its journals.
pub(crate) const JOB: JobKind = JobKind { name: "composite", config_ignored: &["out"], inputs_ignored: &[] };

/// The dataset-wide files of a Synthetic-2D dataset: written by the merge only.
pub(crate) const MERGED: [&str; 4] = [MANIFEST_FILE, CHECKSUMS_FILE, COCO_FILE, REJECTED_FILE];

/// Everything validated before the first composite is made.
pub(crate) struct CompositeJob {
    pub config: CompositeConfig,
    pub cutouts_root: PathBuf,
    pub backgrounds_root: PathBuf,
    pub distractors_root: Option<PathBuf>,
    pub cutouts: Vec<Cutout>,
    pub distractors: Vec<Cutout>,
    pub backgrounds: Vec<PathBuf>,
    /// Rejected cut-outs, distractors and backgrounds.
    pub rejected: Vec<Rejected>,
    pub rejected_backgrounds: usize,
    /// Sorted; a category's COCO id and semantic value is its index + 1.
    pub categories: Vec<String>,
    pub attributions: Vec<String>,
    /// Input verdicts that came from the dataset's cache.
    pub cached: usize,
}

impl CompositeJob {
    /// What a journal records as the run's config.
    pub(crate) fn run_config(&self) -> RunConfig {
        RunConfig {
            config: self.config.clone(),
            cutouts: self.cutouts_root.display().to_string(),
            backgrounds: self.backgrounds_root.display().to_string(),
            distractors: self.distractors_root.as_ref().map(|d| d.display().to_string()),
        }
    }

    /// The fingerprint of the usable inputs ([`CompositeInputs::listing`]).
    fn listing(&self) -> String {
        let mut h = blake3::Hasher::new();
        let size = |p: &Path| std::fs::metadata(p).map_or(0, |m| m.len());
        for (kind, list) in [("cutout", &self.cutouts), ("distractor", &self.distractors)] {
            for c in list.iter() {
                h.update(format!("{kind}\t{}\t{}\t{}\n", c.file.display(), size(&c.file), c.category).as_bytes());
            }
        }
        for b in &self.backgrounds {
            h.update(format!("background\t{}\t{}\n", b.display(), size(b)).as_bytes());
        }
        h.finalize().to_hex().to_string()
    }

    /// What a journal records of the inputs, for the merge.
    pub(crate) fn inputs(&self) -> CompositeInputs {
        CompositeInputs {
            cutouts_root: self.cutouts_root.display().to_string(),
            backgrounds_root: self.backgrounds_root.display().to_string(),
            cutouts: self.cutouts.len(),
            distractors: self.distractors.len(),
            backgrounds: self.backgrounds.len(),
            rejected: self.rejected.clone(),
            rejected_cutouts: self.rejected.len() - self.rejected_backgrounds,
            rejected_backgrounds: self.rejected_backgrounds,
            categories: self.categories.clone(),
            attributions: self.attributions.clone(),
            listing: self.listing(),
        }
    }
}

/// `SOURCE.txt` / `LICENSE*` texts found in the input roots (licences must reach users).
fn attributions(roots: &[&Path]) -> Vec<String> {
    let mut out = vec![];
    for root in roots {
        for name in ["SOURCE.txt", "LICENSE", "LICENSE.txt", "NOTICE"] {
            if let Ok(text) = std::fs::read_to_string(root.join(name)) {
                out.push(format!("{}: {}", root.join(name).display(), text.trim()));
            }
        }
    }
    out
}

/// Judges the inputs (through the cache in `dataset`) and lists the categories.
pub(crate) fn prepare(
    config: CompositeConfig,
    dataset: &Path,
    cutouts_root: &Path,
    backgrounds_root: &Path,
    distractors_root: Option<&Path>,
) -> Result<CompositeJob> {
    config.validate()?;
    // Absolute: the manifest records the roots, the labels their files relative to them.
    let absolute = crate::io::fs::absolute_path;
    let (cutouts_root, backgrounds_root) = (&absolute(cutouts_root), &absolute(backgrounds_root));
    let distractors_root = distractors_root.map(absolute);
    let distractors_root = distractors_root.as_deref();
    let (filter, cats, default) = (&config.filter, &config.categories, &config.default_category);
    let (cutouts, mut rejected, mut cached) = inputs::load_cutouts(dataset, "cutouts", cutouts_root, filter, cats, default)
        .with_context(|| format!("cut-outs {}", cutouts_root.display()))?;
    if cutouts.is_empty() {
        bail!("every cut-out under {} was rejected ({} files; reasons in the error list above)", cutouts_root.display(), rejected.len());
    }
    let distractors = match distractors_root {
        Some(d) => {
            let (ok, rej, hits) = inputs::load_cutouts(dataset, "distractors", d, filter, cats, default)
                .with_context(|| format!("distractors {}", d.display()))?;
            rejected.extend(rej);
            cached += hits;
            ok
        }
        None => vec![],
    };
    let (backgrounds, bad_backgrounds, hits) = inputs::load_backgrounds(dataset, backgrounds_root, filter)?;
    if backgrounds.is_empty() {
        let why: Vec<String> = bad_backgrounds.iter().take(5).map(|r| format!("{}: {}", r.file, r.detail)).collect();
        bail!("every background under {} was rejected ({} files: {})", backgrounds_root.display(), bad_backgrounds.len(), why.join("; "));
    }
    let rejected_backgrounds = bad_backgrounds.len();
    rejected.extend(bad_backgrounds);
    let mut categories: Vec<String> = cutouts.iter().map(|c| c.category.clone()).collect();
    categories.sort();
    categories.dedup();
    if categories.len() > 255 {
        bail!("{} categories; the semantic mask holds at most 255", categories.len());
    }
    let mut roots: Vec<&Path> = vec![cutouts_root, backgrounds_root];
    roots.extend(distractors_root);
    Ok(CompositeJob {
        attributions: attributions(&roots),
        config,
        cutouts_root: cutouts_root.to_path_buf(),
        backgrounds_root: backgrounds_root.to_path_buf(),
        distractors_root: distractors_root.map(Path::to_path_buf),
        cutouts,
        distractors,
        backgrounds,
        rejected,
        rejected_backgrounds,
        categories,
        cached: cached + hits,
    })
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct ObjectRecord {
    pub id: u16,
    pub category: String,
    pub cutout: String,
    /// [u0, v0, u1, v1] pixel edges of the visible mask.
    pub bbox_mask: [f64; 4],
    pub pixels: u32,
    /// Pixels it covers when drawn alone.
    pub full_pixels: u32,
    pub visibility: f64,
    pub truncated: bool,
    pub paste: Paste,
}

/// An unlabelled distractor: it covers objects but is background in the masks.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct DistractorRecord {
    pub cutout: String,
    pub paste: Paste,
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct CompositeLabels {
    pub image: output_labels::ImageRef,
    /// Every rendering of this layout, one per blending mode.
    pub images: Vec<output_labels::BlendImage>,
    pub frame: output_labels::FrameRef,
    pub objects: Vec<ObjectRecord>,
    pub distractors: Vec<DistractorRecord>,
    /// Objects drawn but dropped for being covered beyond `min_visibility`.
    pub dropped: usize,
}

/// The parts of the Synthetic-3D label layout that apply here.
pub(crate) mod output_labels {
    use serde::Serialize;
    #[derive(Clone, Debug, Serialize)]
    pub(crate) struct ImageRef {
        pub width: u32,
        pub height: u32,
        pub file: String,
    }
    #[derive(Clone, Debug, Serialize)]
    pub(crate) struct BlendImage {
        pub blend: String,
        pub file: String,
    }
    #[derive(Clone, Debug, Serialize)]
    pub(crate) struct FrameRef {
        pub index: usize,
        pub background: String,
        pub background_crop: super::BackgroundCrop,
        pub mask: String,
        pub semantic: String,
    }
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct Summary {
    pub composites: usize,
    pub images: usize,
    pub objects: usize,
    pub dropped: usize,
    pub rejected: usize,
    pub seconds: f64,
}

impl Summary {
    pub(crate) fn images_per_second(&self) -> f64 {
        self.images as f64 / self.seconds.max(1e-9)
    }
}
