//! One shard-run lifecycle for the jobs that write datasets in units (`generate`,
//! `composite`): resolve this process's shard, read what earlier runs left in the folder
//! (refusing another run's dataset unless `--overwrite`), work out the units left to make,
//! invalidate the merged files before any unit is remade, and once the units are made, merge
//! when this process is the whole dataset. What a unit is, how it is made and how the journal
//! header describes the run come from the job.

use crate::io::earlier_runs::{self, Prior, ThisRun};
use crate::io::journal::UnitRecord;
use crate::io::ledger::JobKind;
use crate::shard::{self, Shard};
use anyhow::Result;
use serde_json::Value;
use std::path::Path;

/// Running one shard of a dataset, resuming, overwriting (docs/at-scale.md).
#[derive(Clone, Debug, Default, clap::Args)]
pub struct BatchArgs {
    /// This process's shard, INDEX/COUNT (e.g. 3/8). Without it the shard comes from the
    /// array job's environment (Slurm, Kubernetes, AWS Batch, Google Batch), else the whole dataset.
    #[arg(long)]
    pub shard: Option<Shard>,
    /// The shard count, where the engine gives only an index (a Kubernetes Indexed Job's
    /// JOB_COMPLETION_INDEX, a Slurm task resubmitted alone); or set ARSYNTH_SHARDS. It wins
    /// over the engine's count, and the array task's index is then the shard index.
    #[arg(long)]
    pub shards: Option<usize>,
    /// Only print how many units and frames the dataset and this shard have.
    #[arg(long)]
    pub dry_run: bool,
    /// Replace a dataset made with another config, other inputs or another tool version in
    /// the folder (only in a run without shards).
    #[arg(long)]
    pub overwrite: bool,
}

impl BatchArgs {
    /// This process's shard (from the flags, else the environment); said on stderr when the
    /// dataset is split, silent for one process.
    pub fn shard(&self) -> Result<Shard> {
        let resolved = shard::resolve(self.shard, self.shards, |k| std::env::var(k).ok())?;
        if resolved.shard.count > 1 {
            eprintln!("shard {} ({})", resolved.shard, resolved.source);
        }
        Ok(resolved.shard)
    }
}

/// A run of a job over a dataset folder, as its journal header will record it.
pub(crate) struct DatasetRun<'a> {
    pub out: &'a Path,
    pub kind: &'a JobKind,
    pub config: &'a Value,
    pub inputs: &'a Value,
    /// The dataset-wide files and folders only the merge writes, relative to the dataset.
    pub merged: &'a [&'a str],
}

/// This shard's part of the dataset once earlier runs are accounted for.
pub(crate) struct ShardWork {
    /// This shard's units no earlier run finished, in order.
    pub todo: Vec<usize>,
    /// Units of this shard's own journal that are still whole (kept in it).
    pub kept: Vec<UnitRecord>,
    /// This shard's units an earlier run finished (skipped).
    pub skipped: usize,
}

impl DatasetRun<'_> {
    /// Reads what earlier runs left (notes on stderr), and when units are left to make,
    /// removes the merged files they would make stale.
    pub(crate) fn begin(&self, shard: Shard, units: usize, overwrite: bool) -> Result<ShardWork> {
        let this = ThisRun { kind: self.kind, config: self.config, inputs: self.inputs, shard, overwrite, merged: self.merged };
        let Prior { done, kept, notes } = earlier_runs::read(self.out, &this)?;
        for note in &notes {
            eprintln!("note: {note}");
        }
        let mine: Vec<usize> = (0..units).filter(|&u| shard.owns(u)).collect();
        if mine.is_empty() {
            eprintln!("note: shard {shard} has no units (the dataset has {units}); nothing to do");
        }
        let todo: Vec<usize> = mine.iter().copied().filter(|u| !done.contains(u)).collect();
        if !todo.is_empty() {
            earlier_runs::invalidate_merged(self.out, self.merged)?;
        }
        Ok(ShardWork { skipped: mine.len() - todo.len(), todo, kept })
    }
}

/// The last line of a run: the merge's report when this process is the whole dataset
/// (`merge` runs then), else what to do once every shard has finished.
pub(crate) fn finish(shard: Shard, out: &Path, merge: impl FnOnce() -> Result<String>) -> Result<String> {
    if shard.count == 1 {
        merge()
    } else {
        Ok(format!("shard {shard} done; run `arsynth merge {}` once every shard has finished", out.display()))
    }
}
