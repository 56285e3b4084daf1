//! `arsynth export-webdataset`: a finished dataset as WebDataset tar shards.

use crate::config::WebDatasetConfig;
use crate::io::layout::WEBDATASET_DIR;
use crate::output::webdataset::export_dataset;
use anyhow::Result;
use std::path::PathBuf;

/// The export's command line.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// A dataset folder written by `generate`.
    pub dataset: PathBuf,
    pub settings: WebDatasetConfig,
    /// Replace an export already in the dataset.
    pub overwrite: bool,
}

/// The export; what to print.
pub fn export_command(opts: &ExportOptions) -> Result<String> {
    let s = export_dataset(&opts.dataset, &opts.settings, opts.overwrite)?;
    Ok(format!("exported {} samples in {} tar shards into {}", s.samples, s.shards.len(), opts.dataset.join(WEBDATASET_DIR).display()))
}
