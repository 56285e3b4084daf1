//! `arsynth merge DATASET`: once every shard has finished, checks that every unit is present
//! exactly once and that all shards ran the same config and tool version, then writes what
//! covers the whole dataset: for Synthetic-3D the manifest (and the Objectron export when the
//! config asks for it), for Synthetic-2D `coco.json`, `rejected.json` and the manifest.
//! Running it twice changes nothing.

use crate::composite;
use crate::config::Config;
use crate::io::fs::write_atomic;
use crate::io::journal::{read_all, Ledger, GENERATE_KIND as GENERATE};
use crate::io::layout::MANIFEST_FILE;
use crate::output::manifest::{Manifest, RunInputs, SequenceUnit};
use crate::output::{bop, objectron, webdataset};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The command line's choices.
#[derive(Clone, Debug)]
pub struct MergeOptions {
    pub dataset: PathBuf,
    /// Also check every file's contents against its recorded hash (reads the whole dataset).
    pub verify_hashes: bool,
}

/// The whole command: merges the dataset whatever job made it; what it wrote.
pub fn command(opts: &MergeOptions) -> Result<String> {
    let journals = read_all(&opts.dataset)?;
    for note in journals.notes() {
        eprintln!("note: {note}");
    }
    match journals.read.first().map(|j| j.header.kind.as_str()) {
        None => bail!(
            "{} has no journal: it is not a dataset made by arsynth generate or composite (or none of its shards has finished a unit yet)",
            opts.dataset.display()
        ),
        Some(GENERATE) => merge_generate(&opts.dataset, opts.verify_hashes, true),
        Some(composite::KIND) => composite::merge(&opts.dataset, opts.verify_hashes),
        Some(other) => bail!("{}: journals of an unknown kind {other:?}", opts.dataset.display()),
    }
}

/// Merges a Synthetic-3D dataset: the manifest from the journals, the Objectron export.
pub fn merge_generate(dataset: &Path, hashes: bool, progress: bool) -> Result<String> {
    let all = Ledger::read(dataset, GENERATE)?.assemble(dataset, hashes)?;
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
    let export = manifest.config.output.objectron.clone();
    if export.export {
        let categories = manifest.meshes.iter().map(|m| (m.id.clone(), m.category.clone())).collect();
        let s = objectron::export(dataset, &manifest.sequences, &categories, &export)
            .with_context(|| format!("Objectron export into {}; {MANIFEST_FILE} was not written", dataset.display()))?;
        manifest.objectron = Some(s);
    }
    if let Some(settings) = manifest.config.output.webdataset.clone() {
        let s = webdataset::export(dataset, &manifest.sequences, &settings)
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
    Ok(format!(
        "merged {} sequences ({} frames) from {} journal{} into {}",
        manifest.counts.sequences,
        manifest.counts.frames,
        all.headers.len(),
        if all.headers.len() == 1 { "" } else { "s" },
        dataset.join(MANIFEST_FILE).display()
    ))
}
