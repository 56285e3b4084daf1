//! Which frames a check reads: those a finished dataset's manifest lists, or, for a dataset
//! still being made (no manifest yet), those of the units its journals record as finished,
//! with what is missing counted. Anything else is an error saying what was found: `check`
//! never walks an arbitrary folder.

use super::consistency::FramePaths;
use crate::io::layout::{self, FrameFiles, LABELS_SUFFIX, MANIFEST_FILE};
use crate::io::ledger::Ledger;
use crate::words::plural;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// The frames to check, and what is missing when the dataset is not finished.
pub(crate) struct DatasetFrames {
    pub frames: Vec<FramePaths>,
    pub unfinished: Option<Unfinished>,
}

/// What an unfinished dataset lacks: units (and their frames) no journal records as done.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub(crate) struct Unfinished {
    pub units: usize,
    pub units_done: usize,
    pub frames: usize,
    pub frames_done: usize,
}

impl std::fmt::Display for Unfinished {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let missing = self.units - self.units_done;
        write!(
            f,
            "{} of {} units ({} of {} frames) {} missing",
            missing,
            self.units,
            self.frames - self.frames_done,
            self.frames,
            if missing == 1 { "is" } else { "are" }
        )
    }
}

/// What `check` reads of a manifest's sequences.
#[derive(serde::Deserialize)]
struct ManifestSequence {
    scene: String,
    sequence: String,
    frames: usize,
}

/// The frames of the Synthetic-3D dataset in `dataset`, in order.
pub(crate) fn dataset_frames(dataset: &Path) -> Result<DatasetFrames> {
    if !dataset.is_dir() {
        bail!("{}: no such dataset folder", dataset.display());
    }
    let manifest = dataset.join(MANIFEST_FILE);
    if manifest.exists() {
        let m = crate::io::manifest_file::read_manifest_value(dataset)?;
        if m.get("cutouts").is_some() {
            bail!(
                "{} is a Synthetic-2D dataset (arsynth composite); check reads Synthetic-3D datasets (arsynth generate)",
                dataset.display()
            );
        }
        let sequences: Vec<ManifestSequence> = m
            .get("sequences")
            .cloned()
            .map(serde_json::from_value)
            .transpose()
            .with_context(|| format!("reading the sequences of {}", manifest.display()))?
            .with_context(|| format!("{} is not the manifest of an arsynth dataset (it lists no sequences)", manifest.display()))?;
        let mut frames = Vec::new();
        for s in &sequences {
            let dir = layout::sequence_dir(dataset, &s.scene, &s.sequence);
            frames.extend((0..s.frames).filter_map(|i| FramePaths::from_labels(dataset, dir.join(FrameFiles::new(i).labels))));
        }
        return Ok(DatasetFrames { frames, unfinished: None });
    }
    journaled_frames(dataset)
}

/// A dataset without a manifest: the frames of the units its journals record as done (their
/// files on disk at the recorded sizes), and what is missing.
fn journaled_frames(dataset: &Path) -> Result<DatasetFrames> {
    let ledger = Ledger::read(dataset)?;
    if let Some(why) = ledger.other_format(dataset) {
        bail!("{why}");
    }
    let Some(first) = ledger.journals.first() else {
        bail!(
            "no arsynth dataset in {}: it has no {MANIFEST_FILE} and no journal ({}); check reads the folder `arsynth generate` wrote",
            dataset.display(),
            crate::io::journal::journal_dir(dataset).display()
        );
    };
    let kind = first.header.kind.clone();
    if kind != crate::output::manifest::GENERATE_JOB.name {
        bail!("{} holds a {kind} dataset; check reads Synthetic-3D datasets (arsynth generate)", dataset.display());
    }
    let sizes = first.header.unit_sizes.clone();
    let (done, _) = ledger.done(dataset, false);
    let mut labels: Vec<PathBuf> =
        done.values().flat_map(|u| &u.files).filter(|f| f.path.ends_with(LABELS_SUFFIX)).map(|f| dataset.join(&f.path)).collect();
    labels.sort();
    let unfinished = Unfinished {
        units: sizes.len(),
        units_done: done.len(),
        frames: sizes.iter().sum(),
        frames_done: done.keys().map(|&u| sizes.get(u).copied().unwrap_or(0)).sum(),
    };
    let frames = labels.into_iter().filter_map(|l| FramePaths::from_labels(dataset, l)).collect();
    // Every unit done but not merged yet (shards all finished): a whole dataset.
    let unfinished = (unfinished.units_done < unfinished.units).then_some(unfinished);
    Ok(DatasetFrames { frames, unfinished })
}

impl Unfinished {
    /// What to tell the user who checks it without `--partial`.
    pub(crate) fn refusal(&self, dataset: &Path) -> String {
        format!(
            "{} is unfinished: {self}; run the command that made it again to finish it (then `arsynth merge` if it ran in shards), or pass --partial to check the {} that are there",
            dataset.display(),
            plural(self.frames_done, "frame")
        )
    }
}
