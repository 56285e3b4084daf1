//! Writers: a frame's files ([`frame_writer`]), the dataset's `manifest.json` written last
//! ([`manifest`]), and the exports read back from the written dataset ([`objectron`],
//! [`webdataset`]), each staged and moved into place whole. Names come from `io::layout`,
//! encodings from `io::codec`.

pub mod frame_writer;
pub mod manifest;
pub mod objectron;
pub mod webdataset;

use crate::io::layout::{export_staging, MANIFEST_FILE};
use anyhow::{bail, Context, Result};
use std::path::Path;

/// The parts of a finished dataset's `manifest.json` an export reads (`T`); a dataset without
/// one did not finish, and is refused.
pub(crate) fn read_manifest<T: serde::de::DeserializeOwned>(dataset: &Path) -> Result<T> {
    let path = dataset.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("reading {} (a dataset without a manifest did not finish)", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Refuses to replace the export `name` (a folder of the dataset) unless `overwrite`.
pub(crate) fn refuse_existing(dataset: &Path, name: &str, what: &str, overwrite: bool) -> Result<()> {
    let target = dataset.join(name);
    if target.exists() && !overwrite {
        bail!("{} already holds {what}; pass --overwrite to replace it", target.display());
    }
    Ok(())
}

/// Writes export `name` (a folder of the dataset) with `write`, which gets a staging root to
/// write below (names as in the dataset: `name/…`), then moves it into place over any earlier
/// one: a failed export leaves no half of one, and the earlier one as it was.
pub(crate) fn staged_export<T>(dataset: &Path, name: &str, write: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    let staging = dataset.join(export_staging(name));
    remove_dir_if_present(&staging)?;
    let staged = staging.parent().expect("has a parent");
    let written = write(&staging).inspect_err(|_| {
        let _ = std::fs::remove_dir_all(&staging);
        let _ = std::fs::remove_dir(staged);
    })?;
    let target = dataset.join(name);
    remove_dir_if_present(&target)?;
    std::fs::rename(staging.join(name), &target)
        .with_context(|| format!("moving the export from {} to {}", staging.display(), target.display()))?;
    remove_dir_if_present(&staging)?;
    // The staging folder's parent too, when nothing else is staged there.
    let _ = std::fs::remove_dir(staged);
    Ok(written)
}

fn remove_dir_if_present(dir: &Path) -> Result<()> {
    match std::fs::remove_dir_all(dir) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e).with_context(|| format!("removing {}", dir.display())),
        _ => Ok(()),
    }
}
