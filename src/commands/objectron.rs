//! `arsynth import-objectron` (an Objectron / ARKit session as a scene) and
//! `arsynth export-objectron` (a finished dataset as Objectron annotations and TFRecords).

use crate::config::ObjectronExportConfig;
use crate::io::layout::OBJECTRON_DIR;
use crate::output::objectron::export_dataset;
use crate::scene::objectron::{import, ImportOptions};
use anyhow::Result;
use std::path::PathBuf;

/// The export's command line.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// A dataset folder written by `generate`.
    pub dataset: PathBuf,
    /// Frames per TFRecord shard, and whether to write SequenceExamples too.
    pub settings: ObjectronExportConfig,
    /// Replace an export already in the dataset.
    pub overwrite: bool,
}

/// `arsynth import-objectron`: the import, its warnings on stderr; what to print.
pub fn import_command(opts: &ImportOptions) -> Result<String> {
    let r = import(opts)?;
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    Ok(format!(
        "imported {} of {} records as {} frames of {}×{} (turned {:?} from the sensor image, scaled ×{:.4}), {} planes ({} horizontal) into {}",
        r.frames,
        r.records,
        r.frames,
        r.width,
        r.height,
        r.rotation,
        r.scale,
        r.planes,
        r.horizontal_planes,
        opts.out.display()
    ))
}

/// `arsynth export-objectron`: the export of a finished dataset; what to print.
pub fn export_command(opts: &ExportOptions) -> Result<String> {
    let dataset = &opts.dataset;
    let s = export_dataset(dataset, &opts.settings, opts.overwrite)?;
    let sequence_records = match s.sequence_records.len() {
        0 => String::new(),
        n => format!(", {n} SequenceExample shards"),
    };
    Ok(format!(
        "exported {} frames of {} sequences: {} annotation files, {} TFRecord shards{sequence_records} in {}",
        s.frames,
        s.sequences,
        s.annotations.len(),
        s.tfrecords.len(),
        dataset.join(OBJECTRON_DIR).display()
    ))
}
