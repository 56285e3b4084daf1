//! `arsynth merge DATASET`: once every shard has finished, checks that every unit is present
//! exactly once and that all shards ran the same config and tool version, then writes what
//! covers the whole dataset: for Synthetic-3D the manifest (and the exports the config asks
//! for), for Synthetic-2D `coco.json`, `rejected.json` and the manifest. Running it twice
//! changes nothing.

use super::generate::JOB as GENERATE;
use crate::composite::{self, JOB as COMPOSITE};
use crate::config::Config;
use crate::io::fs::write_atomic;
use crate::io::layout::{DATASET_FORMAT_VERSION, MANIFEST_FILE};
use crate::io::ledger::Ledger;
use crate::output::manifest::{Manifest, RunInputs, SequenceUnit};
use crate::output::{bop, objectron, webdataset};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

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
        Some(k) if k == GENERATE.name => merge_generate(&opts.dataset, opts.verify_hashes, !opts.quiet),
        Some(k) if k == COMPOSITE.name => composite::merge(&opts.dataset, opts.verify_hashes),
        Some(other) => bail!("{}: journals of an unknown kind {other:?}", opts.dataset.display()),
    }
}

/// Merges a Synthetic-3D dataset: the manifest from the journals, the exports.
pub fn merge_generate(dataset: &Path, hashes: bool, progress: bool) -> Result<String> {
    let all = Ledger::read_of(dataset, &GENERATE)?.assemble(dataset, &GENERATE, hashes)?;
    let config: Config = serde_json::from_value(all.header.config.clone()).context("reading the config a journal recorded")?;
    let shards: Vec<RunInputs> = all
        .headers
        .iter()
        .map(|h| serde_json::from_value(h.inputs.clone()))
        .collect::<std::result::Result<_, _>>()
        .context("reading the inputs a journal recorded")?;
    let units: Vec<SequenceUnit> = all
        .units
        .iter()
        .map(|u| serde_json::from_value(u.data.clone()).with_context(|| format!("reading unit {} of a journal", u.unit)))
        .collect::<Result<_>>()?;
    let mut manifest = Manifest::assemble(config, &shards, &units);
    debug_assert_eq!(manifest.format_version, DATASET_FORMAT_VERSION);
    let export = manifest.config.output.objectron.clone();
    if export.export {
        let categories = manifest.meshes.iter().map(|m| (m.id.clone(), m.category.clone())).collect();
        let s = objectron::export(dataset, &manifest.sequences, &categories, &export, progress)
            .with_context(|| format!("Objectron export into {}; {MANIFEST_FILE} was not written", dataset.display()))?;
        manifest.objectron = Some(s);
    }
    if let Some(settings) = manifest.config.output.webdataset.clone() {
        let s = webdataset::export(dataset, &manifest.sequences, &settings, progress)
            .with_context(|| format!("WebDataset export into {}; {MANIFEST_FILE} was not written", dataset.display()))?;
        manifest.webdataset = Some(s);
    }
    if manifest.config.output.bop {
        let s = bop::export(dataset, &manifest, progress)
            .with_context(|| format!("BOP export into {}; {MANIFEST_FILE} was not written", dataset.display()))?;
        manifest.bop = Some(s);
    }
    let json = serde_json::to_vec_pretty(&manifest).context("serializing the manifest")?;
    write_atomic(&dataset.join(MANIFEST_FILE), &json)?;
    let journals = super::shard_run::plural(all.headers.len(), "journal");
    Ok(format!(
        "merged {} ({}) from {journals} into {}",
        super::shard_run::plural(manifest.counts.sequences, "sequence"),
        super::shard_run::plural(manifest.counts.frames, "frame"),
        dataset.join(MANIFEST_FILE).display()
    ))
}
