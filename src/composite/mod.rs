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

pub mod blend;
mod cache;
pub mod config;
pub mod inputs;
pub mod layout;
mod make;
mod merge;
mod run;

use crate::io::fs::ensure_writable_dir;
use crate::io::journal::Header;
use crate::io::layout::{MANIFEST_FILE, REJECTED_FILE};
use crate::io::prior::{self, ThisRun};
use crate::shard::{self, Shard};
use crate::signals::StopFlag;
use anyhow::{bail, Context, Result};
use config::CompositeConfig;
use inputs::{Cutout, Rejected};
use layout::{BackgroundCrop, Paste};
pub use merge::merge;
use merge::{CompositeInputs, RunConfig};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The journal kind of a Synthetic-2D dataset.
pub const KIND: &str = crate::io::journal::COMPOSITE_KIND;

/// The command line's choices; each `Some` overrides the config.
#[derive(Clone, Debug)]
pub struct CommandOptions {
    pub cutouts: PathBuf,
    pub backgrounds: PathBuf,
    pub distractors: Option<PathBuf>,
    pub count: Option<usize>,
    pub out: PathBuf,
    pub config: Option<PathBuf>,
    pub seed: Option<u64>,
    pub blend: Option<config::Blend>,
    /// Worker threads, 0 = all cores.
    pub threads: usize,
    pub progress: bool,
    /// This process's shard; `None`: from the environment, else the whole dataset.
    pub shard: Option<Shard>,
    pub shards: Option<usize>,
    /// Judge the inputs (filling the cache) and say how many units and composites there are.
    pub dry_run: bool,
    /// Replace a dataset made with another config in the folder.
    pub overwrite: bool,
}

impl CommandOptions {
    fn config(&self) -> Result<CompositeConfig> {
        let mut cfg = match &self.config {
            Some(p) => CompositeConfig::load(p)?,
            None => CompositeConfig::default(),
        };
        cfg.count = self.count.unwrap_or(cfg.count);
        cfg.seed = self.seed.unwrap_or(cfg.seed);
        cfg.blend = self.blend.unwrap_or(cfg.blend);
        cfg.validate()?;
        Ok(cfg)
    }
}

/// The whole command: config, shard, inputs judged (rejected ones on stderr), what earlier
/// runs finished, this shard's units, and for a one-process run the merge; what to print.
pub fn command(c: &CommandOptions) -> Result<String> {
    if c.threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(c.threads).build_global().context("starting the thread pool")?;
    }
    let cfg = c.config()?;
    let resolved = shard::resolve(c.shard, c.shards, |k| std::env::var(k).ok())?;
    eprintln!("shard {} ({})", resolved.shard, resolved.source);
    ensure_writable_dir(&c.out)?;
    let job = prepare(cfg, &c.out, &c.cutouts, &c.backgrounds, c.distractors.as_deref())?;
    for r in &job.rejected {
        eprintln!("rejected {}: {:?}, {}", r.file, r.reason, r.detail);
    }
    let units = run::units(job.config.count, job.config.unit_composites);
    let mine: Vec<usize> = (0..units.len()).filter(|&u| resolved.shard.owns(u)).collect();
    if c.dry_run {
        let composites: usize = mine.iter().map(|&u| units[u].len()).sum();
        return Ok(format!(
            "{} units of up to {} composites, {} composites ({} images); shard {}: {} units, {composites} composites; inputs judged ({} verdicts from the cache)",
            units.len(),
            job.config.unit_composites,
            job.config.count,
            job.config.count * job.config.blend.modes().len(),
            resolved.shard,
            mine.len(),
            job.cached
        ));
    }
    let stop = StopFlag::on_signals().context("installing the SIGTERM handler")?;
    let run_config = serde_json::to_value(job.run_config()).context("recording the config in the journal (are the paths valid UTF-8?)")?;
    let inputs = serde_json::to_value(job.inputs()).context("recording the inputs in the journal")?;
    let this_run =
        ThisRun { kind: KIND, config: &run_config, inputs: &inputs, shard: resolved.shard, overwrite: c.overwrite, merged: &MERGED };
    let prior = prior::read(&c.out, &this_run)?;
    for n in &prior.notes {
        eprintln!("note: {n}");
    }
    let todo: Vec<usize> = mine.iter().copied().filter(|u| !prior.done.contains(u)).collect();
    if mine.is_empty() {
        eprintln!("note: shard {} has no units (the dataset has {}); nothing to do", resolved.shard, units.len());
    }
    if !todo.is_empty() {
        prior::invalidate_merged(&c.out, &MERGED)?;
        let stems: std::collections::BTreeSet<String> =
            todo.iter().flat_map(|&u| units[u].clone()).map(crate::io::layout::frame_stem).collect();
        prior::remove_partial_files(&c.out, |file| file.split('.').next().is_some_and(|stem| stems.contains(stem)))?;
    }
    let header = Header::new(KIND, resolved.shard, units.len(), run_config, inputs);
    let s = run::run_shard(&job, &c.out, header, &todo, prior.kept, c.progress, &stop)?;
    let mut text = format!(
        "wrote {} composites ({} images, {} objects, {} dropped as covered) to {} in {:.1} s ({:.1} images/s); {} of {} inputs rejected (see {REJECTED_FILE})",
        s.composites,
        s.images,
        s.objects,
        s.dropped,
        c.out.display(),
        s.seconds,
        s.images_per_second(),
        s.rejected,
        s.rejected + job.cutouts.len() + job.distractors.len() + job.backgrounds.len()
    );
    if mine.len() > todo.len() {
        text += &format!("; {} units were already finished and checked, so skipped", mine.len() - todo.len());
    }
    text += &match resolved.shard.count {
        1 => format!("\n{}", merge(&c.out, false)?),
        _ => format!("\nshard {} done; run `arsynth merge {}` once every shard has finished", resolved.shard, c.out.display()),
    };
    Ok(text)
}

/// The dataset-wide files of a Synthetic-2D dataset: written by the merge only.
const MERGED: [&str; 3] = [MANIFEST_FILE, crate::io::layout::COCO_FILE, REJECTED_FILE];

/// Everything validated before the first composite is made.
pub struct CompositeJob {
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
    fn run_config(&self) -> RunConfig {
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
    fn inputs(&self) -> CompositeInputs {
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
pub fn prepare(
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
pub struct ObjectRecord {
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
pub struct DistractorRecord {
    pub cutout: String,
    pub paste: Paste,
}

#[derive(Clone, Debug, Serialize)]
pub struct CompositeLabels {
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
pub mod output_labels {
    use serde::Serialize;
    #[derive(Clone, Debug, Serialize)]
    pub struct ImageRef {
        pub width: u32,
        pub height: u32,
        pub file: String,
    }
    #[derive(Clone, Debug, Serialize)]
    pub struct BlendImage {
        pub blend: String,
        pub file: String,
    }
    #[derive(Clone, Debug, Serialize)]
    pub struct FrameRef {
        pub index: usize,
        pub background: String,
        pub background_crop: super::BackgroundCrop,
        pub mask: String,
        pub semantic: String,
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub composites: usize,
    pub images: usize,
    pub objects: usize,
    pub dropped: usize,
    pub rejected: usize,
    pub seconds: f64,
}

impl Summary {
    pub fn images_per_second(&self) -> f64 {
        self.images as f64 / self.seconds.max(1e-9)
    }
}
