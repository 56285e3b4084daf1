//! `arsynth export-webdataset`: a finished dataset as WebDataset tar shards.

use crate::config::WebDatasetConfig;
use crate::io::layout::WEBDATASET_DIR;
use crate::output::webdataset::export_dataset;
use anyhow::Result;
use std::path::PathBuf;

/// `arsynth export-webdataset`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct ExportWebdatasetOptions {
    /// Dataset folder written by `generate`.
    pub dataset: PathBuf,
    /// Frames (samples) per tar shard.
    #[arg(long, default_value_t = 1000)]
    pub shard_frames: usize,
    /// Replace an export the dataset already holds.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The export; what to print.
pub fn export_command(opts: &ExportWebdatasetOptions) -> Result<String> {
    let settings = WebDatasetConfig { shard_frames: opts.shard_frames };
    let s = export_dataset(&opts.dataset, &settings, opts.overwrite, !opts.quiet)?;
    Ok(format!(
        "exported {} in {} into {}",
        crate::words::plural(s.samples, "sample"),
        crate::words::plural(s.shards.len(), "tar shard"),
        opts.dataset.join(WEBDATASET_DIR).display()
    ))
}
