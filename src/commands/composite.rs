//! `arsynth composite`, the Synthetic-2D job (`composite/`): config and inputs judged
//! (rejected ones on stderr), this shard's units through the shard-run lifecycle, and for a
//! one-process run the merge (`coco.json`, `rejected.json`, the manifest).

use super::shard_run::{self, BatchArgs, DatasetRun};
use crate::composite::config::{Blend, CompositeConfig};
use crate::composite::{self, CompositeJob, JOB, MERGED};
use crate::io::fs::ensure_writable_dir;
use crate::io::journal::Header;
use crate::io::layout::REJECTED_FILE;
use crate::signals::StopFlag;
use crate::words::{plural, were};
use anyhow::{Context, Result};
use std::path::PathBuf;

/// `arsynth composite`: the command line's choices; each one given overrides the config.
#[derive(Clone, Debug, clap::Args)]
pub struct CompositeOptions {
    /// Folder of cut-outs (PNG/WebP with alpha), searched recursively; a cut-out's folder is its category.
    #[arg(long)]
    pub cutouts: PathBuf,
    /// Folder of background photos (JPEG/PNG/WebP), searched recursively.
    #[arg(long)]
    pub backgrounds: PathBuf,
    /// Cut-outs of other categories pasted as unlabelled distractors.
    #[arg(long)]
    pub distractors: Option<PathBuf>,
    /// Composites (layouts) to make [default: the config's `count`, 100].
    #[arg(long)]
    pub count: Option<usize>,
    /// Dataset folder.
    #[arg(long, default_value = "composites")]
    pub out: PathBuf,
    /// TOML config; every field has a default (docs/composite.md).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Master seed [default: the config's `seed`, 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Blending mode (sets the config's `blend`); `all` renders each layout once per mode.
    #[arg(long)]
    pub blend: Option<Blend>,
    /// Worker threads, 0 = all cores; outputs do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    #[command(flatten)]
    pub batch: BatchArgs,
}

impl CompositeOptions {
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

/// The whole command; what to print.
pub fn command(c: &CompositeOptions, stop: &StopFlag) -> Result<String> {
    if c.threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(c.threads).build_global().context("starting the thread pool")?;
    }
    let cfg = c.config()?;
    let shard = c.batch.shard()?;
    let fresh = !c.out.exists();
    ensure_writable_dir(&c.out)?;
    let job = match composite::prepare(cfg, &c.out, &c.cutouts, &c.backgrounds, c.distractors.as_deref()) {
        Ok(job) => job,
        Err(e) => {
            // A first run that fails while judging its inputs leaves nothing behind, not even
            // the verdicts it cached there.
            if fresh {
                let _ = std::fs::remove_dir_all(&c.out);
            }
            return Err(e);
        }
    };
    for r in &job.rejected {
        eprintln!("rejected {}: {:?}, {}", r.file, r.reason, r.detail);
    }
    let units = composite::run::units(job.config.count, job.config.unit_composites);
    if c.batch.dry_run {
        return Ok(dry_run(&job, &units, shard));
    }
    let run_config = serde_json::to_value(job.run_config()).context("recording the config in the journal (are the paths valid UTF-8?)")?;
    let inputs = serde_json::to_value(job.inputs()).context("recording the inputs in the journal")?;
    let run = DatasetRun { out: &c.out, kind: &JOB, config: &run_config, inputs: &inputs, merged: &MERGED };
    let work = run.begin(shard, units.len(), c.batch.overwrite)?;
    if !work.todo.is_empty() {
        let stems: std::collections::BTreeSet<String> =
            work.todo.iter().flat_map(|&u| units[u].clone()).map(crate::io::layout::frame_stem).collect();
        crate::io::earlier_runs::remove_partial_files(&c.out, |file| file.split('.').next().is_some_and(|stem| stems.contains(stem)))?;
    }
    let header = Header::new(JOB.name, shard, units.iter().map(|u| u.len()).collect(), run_config, inputs);
    let s = composite::run::run_shard(&job, &c.out, header, &work.todo, work.kept, !c.quiet, stop)?;
    let mut text = format!(
        "wrote {} ({} images, {}, {} dropped as covered) to {} in {:.1} s ({:.1} images/s); {} of {} inputs rejected (see {REJECTED_FILE})",
        plural(s.composites, "composite"),
        s.images,
        plural(s.objects, "object"),
        s.dropped,
        c.out.display(),
        s.seconds,
        s.images_per_second(),
        s.rejected,
        s.rejected + job.cutouts.len() + job.distractors.len() + job.backgrounds.len()
    );
    if work.skipped > 0 {
        text += &format!("; {} {} already finished and checked, so skipped", plural(work.skipped, "unit"), were(work.skipped));
    }
    let last = shard_run::finish(shard, &c.out, || composite::merge(&c.out, false))?;
    Ok(format!("{text}\n{last}"))
}

/// `--dry-run`: the dataset's and this shard's units and composites, once the inputs are judged.
fn dry_run(job: &CompositeJob, units: &[std::ops::Range<usize>], shard: crate::shard::Shard) -> String {
    let mine: Vec<usize> = (0..units.len()).filter(|&u| shard.owns(u)).collect();
    let composites: usize = mine.iter().map(|&u| units[u].len()).sum();
    format!(
        "{} of up to {} composites, {} ({} images); shard {shard}: {}, {composites} composites; inputs judged ({} verdicts from the cache)",
        plural(units.len(), "unit"),
        job.config.unit_composites,
        plural(job.config.count, "composite"),
        job.config.count * job.config.blend.modes().len(),
        plural(mine.len(), "unit"),
        job.cached
    )
}
