//! `arsynth export-bop`: a finished dataset in the BOP-scenewise layout.

use crate::io::layout::BOP_DIR;
use crate::output::bop::export_dataset;
use anyhow::Result;
use std::path::PathBuf;

/// `arsynth export-bop`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct ExportBopOptions {
    /// Dataset folder written by `generate`.
    pub dataset: PathBuf,
    /// Replace an export the dataset already holds.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The export; what to print.
pub fn export_command(opts: &ExportBopOptions) -> Result<String> {
    let s = export_dataset(&opts.dataset, opts.overwrite, !opts.quiet)?;
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    let adapter = s.adapter.as_ref().map(|a| format!("; silhouettes drawn by {} ({})", a.name, a.backend)).unwrap_or_default();
    Ok(format!(
        "exported {} ({} object instances, {}) as {} into {}{adapter}",
        crate::words::plural(s.images, "image"),
        s.instances,
        crate::words::plural(s.models.len(), "model"),
        crate::words::plural(s.scenes, "BOP scene"),
        opts.dataset.join(BOP_DIR).display()
    ))
}
