//! `arsynth merge DATASET`: once every shard has finished, checks that every unit is present
//! exactly once and that all shards ran the same config and tool version, then writes what
//! covers the whole dataset: for Synthetic-3D the manifest (and the exports the config asks
//! for), for Synthetic-2D `coco.json`, `rejected.json` and the manifest. Running it twice
//! changes nothing.

use super::generate::{self, JOB as GENERATE};
use crate::composite::{self, JOB as COMPOSITE};
use crate::io::ledger::Ledger;
use anyhow::{bail, Result};
use std::path::PathBuf;

/// `arsynth merge`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct MergeOptions {
    /// The dataset folder the shards wrote into.
    pub dataset: PathBuf,
    /// Also check every file's contents against the BLAKE3 hash its journal recorded (reads the whole dataset).
    #[arg(long)]
    pub verify_hashes: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The whole command: merges the dataset whatever job made it; what it wrote.
pub fn command(opts: &MergeOptions) -> Result<String> {
    if !opts.dataset.is_dir() {
        bail!("{}: no such folder", opts.dataset.display());
    }
    let ledger = Ledger::read(&opts.dataset)?;
    for note in ledger.notes() {
        eprintln!("note: {note}");
    }
    if let Some(why) = ledger.other_format(&opts.dataset) {
        bail!("{why}");
    }
    match ledger.kind() {
        None => bail!(
            "{} has no journal: it is not a dataset made by arsynth generate or composite (or none of its shards has finished a unit yet)",
            opts.dataset.display()
        ),
        Some(k) if k == GENERATE.name => generate::merge(&opts.dataset, opts.verify_hashes, !opts.quiet),
        Some(k) if k == COMPOSITE.name => composite::merge(&opts.dataset, opts.verify_hashes),
        Some(other) => bail!("{}: journals of an unknown kind {other:?}", opts.dataset.display()),
    }
}
