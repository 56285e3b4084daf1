//! `arsynth export-bop`: a finished dataset in the BOP-scenewise layout.

use crate::io::layout::BOP_DIR;
use crate::output::bop::export_dataset;
use anyhow::Result;
use std::path::PathBuf;

/// The export's command line.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// A dataset folder written by `generate`.
    pub dataset: PathBuf,
    /// Replace an export already in the dataset.
    pub overwrite: bool,
    /// A progress bar on stderr.
    pub progress: bool,
}

/// The export; what to print.
pub fn export_command(opts: &ExportOptions) -> Result<String> {
    let s = export_dataset(&opts.dataset, opts.overwrite, opts.progress)?;
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    let adapter = s.adapter.as_ref().map(|a| format!("; silhouettes drawn by {} ({})", a.name, a.backend)).unwrap_or_default();
    Ok(format!(
        "exported {} images ({} object instances, {} models) as {} BOP scenes into {}{adapter}",
        s.images,
        s.instances,
        s.models.len(),
        s.scenes,
        opts.dataset.join(BOP_DIR).display()
    ))
}
