//! `arsynth import-objectron` (an Objectron / ARKit session as a scene) and
//! `arsynth export-objectron` (a finished dataset as Objectron annotations and TFRecords).

use crate::config::ObjectronExportConfig;
use crate::conventions::ImageRotation;
use crate::io::layout::OBJECTRON_DIR;
use crate::output::objectron::export_dataset;
use crate::scene::objectron::{import, ImportOptions};
use anyhow::Result;
use std::path::PathBuf;

/// `arsynth import-objectron`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct ImportObjectronOptions {
    /// The session's `geometry.pbdata` (length-prefixed ARFrame records).
    #[arg(long)]
    pub geometry: PathBuf,
    /// Folder of the video's frames, one image per record, in order (by number when the names are numbers)
    /// (`ffmpeg -i video.MOV -start_number 0 -q:v 2 DIR/%06d.jpg`).
    #[arg(long)]
    pub frames: PathBuf,
    /// Scene folder to write (scene.json + frames/).
    #[arg(long)]
    pub out: PathBuf,
    /// Scene name [default: the folder's name].
    #[arg(long)]
    pub name: Option<String>,
    /// Keep every N-th record.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// How the stored frames are turned from the sensor's image [default: detected from the size and gravity].
    #[arg(long)]
    pub rotate: Option<ImageRotation>,
}

/// `arsynth export-objectron`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct ExportObjectronOptions {
    /// Dataset folder written by `generate`.
    pub dataset: PathBuf,
    /// Frames per TFRecord shard.
    #[arg(long, default_value_t = 500)]
    pub shard_frames: usize,
    /// Also write one tf.train.SequenceExample per sequence, into DATASET/objectron/sequences/.
    #[arg(long)]
    pub sequence_examples: bool,
    /// Replace an export the dataset already holds.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `arsynth import-objectron`: the import, its warnings on stderr; what to print.
pub fn import_command(opts: &ImportObjectronOptions) -> Result<String> {
    let o = opts.clone();
    let import_options =
        ImportOptions { geometry: o.geometry, frames: o.frames, out: o.out, name: o.name, every: o.every, rotation: o.rotate };
    let r = import(&import_options)?;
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
pub fn export_command(opts: &ExportObjectronOptions) -> Result<String> {
    let dataset = &opts.dataset;
    let settings = ObjectronExportConfig { export: true, shard_frames: opts.shard_frames, sequence_examples: opts.sequence_examples };
    let s = export_dataset(dataset, &settings, opts.overwrite, !opts.quiet)?;
    let sequence_records = match s.sequence_records.len() {
        0 => String::new(),
        n => format!(", {}", crate::words::plural(n, "SequenceExample shard")),
    };
    Ok(format!(
        "exported {} of {}: {}, {}{sequence_records} in {}",
        crate::words::plural(s.frames, "frame"),
        crate::words::plural(s.sequences, "sequence"),
        crate::words::plural(s.annotations.len(), "annotation file"),
        crate::words::plural(s.tfrecords.len(), "TFRecord shard"),
        dataset.join(OBJECTRON_DIR).display()
    ))
}
