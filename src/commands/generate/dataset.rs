//! How a Synthetic-3D run identifies itself to the dataset folder's journals
//! (`io::earlier_runs`): its config and what it read, as the journal header records them; the
//! files only the merge writes, and the merge that writes them.

use crate::config::Config;
use crate::io::dataset_files::write_checksums;
use crate::io::fs::write_atomic;
use crate::io::layout::{
    BOP_DIR, CHECKSUMS_FILE, CHECK_DIR, DATASET_FORMAT_VERSION, MANIFEST_FILE, OBJECTRON_DIR, STATS_DIR, WEBDATASET_DIR,
};
use crate::io::ledger::Ledger;
use crate::output::manifest::{Manifest, RunInputs, SequenceUnit};
use crate::output::{bop, objectron, webdataset};
use crate::plan::load::Inputs;
use crate::words::plural;
use anyhow::{Context, Result};
use serde_json::Value;
use std::path::Path;

/// The dataset-wide files of a Synthetic-3D dataset: written by the merge only.
pub(super) const MERGED: [&str; 7] = [MANIFEST_FILE, CHECKSUMS_FILE, OBJECTRON_DIR, WEBDATASET_DIR, BOP_DIR, CHECK_DIR, STATS_DIR];

/// The config as journals record it (and compare it).
pub(super) fn config_value(config: &Config) -> Result<Value> {
    serde_json::to_value(config).context("recording the config in the journal (is every path in it valid UTF-8?)")
}

/// What the run reads, as journals compare it (the adapter is known only once rendering starts).
pub(super) fn read_inputs(config: &Config, inputs: &Inputs) -> Result<Value> {
    serde_json::to_value(RunInputs::read(config, &inputs.scenes, &inputs.catalog.meshes, &inputs.warnings))
        .context("recording the inputs in the journal (is every path valid UTF-8?)")
}

/// Merges a Synthetic-3D dataset: the manifest from the journals, the exports.
pub(crate) fn merge(dataset: &Path, hashes: bool, progress: bool) -> Result<String> {
    let all = Ledger::read_of(dataset, &super::JOB)?.assemble(dataset, &super::JOB, hashes)?;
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
    // Before the exports: they read the frames through it.
    write_checksums(dataset, &all.units)?;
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
    let journals = plural(all.headers.len(), "journal");
    Ok(format!(
        "merged {} ({}) from {journals} into {}",
        plural(manifest.counts.sequences, "sequence"),
        plural(manifest.counts.frames, "frame"),
        dataset.join(MANIFEST_FILE).display()
    ))
}
