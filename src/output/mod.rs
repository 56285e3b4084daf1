//! Writers: a frame's files ([`frame_writer`]), the dataset's `manifest.json` written last
//! ([`manifest`]), and the exports read back from the written dataset ([`objectron`],
//! [`webdataset`], [`bop`]), each staged and moved into place whole. Names come from `io::layout`,
//! encodings from `io::codec`.

pub(crate) mod bop;
pub(crate) mod frame_arrays;
pub(crate) mod frame_writer;
pub(crate) mod manifest;
pub(crate) mod objectron;
pub(crate) mod webdataset;

use crate::io::dataset_files::DatasetFiles;
use crate::io::layout::{FrameFiles, EXPORT_STAGING_DIR, MANIFEST_FILE};
use anyhow::{bail, Context, Result};
use std::path::Path;

pub(crate) use crate::io::manifest_file::read_manifest;

/// A finished frame's labels, read from sequence folder `seq` (relative to the dataset) through
/// the dataset's records: what every export reads a frame by.
pub(crate) fn read_labels(files: &DatasetFiles, seq: &str, frame: &FrameFiles) -> Result<crate::products::labels::FrameLabels> {
    let rel = format!("{seq}/{}", frame.labels);
    let bytes = files.read(&rel)?;
    serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", files.path(&rel).display()))
}

/// The parts of a finished Synthetic-3D dataset's manifest an export reads (`T`): a
/// Synthetic-2D dataset is named as one (`export` says which export refused it).
pub(crate) fn read_3d_manifest<T: serde::de::DeserializeOwned>(dataset: &Path, export: &str) -> Result<T> {
    let value = crate::io::manifest_file::read_manifest_value(dataset)?;
    if value.get("cutouts").is_some() {
        bail!(
            "{} is a Synthetic-2D dataset (arsynth composite); {export} reads Synthetic-3D datasets (arsynth generate)",
            dataset.display()
        );
    }
    serde_json::from_value(value).with_context(|| format!("reading {}", dataset.join(MANIFEST_FILE).display()))
}

/// Refuses to replace the export `name` (a folder of the dataset) unless `overwrite`, when the
/// manifest lists it (`listed`). A folder the manifest does not list is stale (left by an
/// export that stopped before it was recorded): it is replaced, with a note.
pub(crate) fn refuse_existing(dataset: &Path, name: &str, what: &str, listed: bool, overwrite: bool) -> Result<()> {
    let target = dataset.join(name);
    if target.exists() && listed && !overwrite {
        bail!("{} already holds {what}; pass --overwrite to replace it", target.display());
    }
    if target.exists() && !listed {
        eprintln!("note: {} is not listed in the manifest (a stale export): replacing it", target.display());
    }
    Ok(())
}

/// Writes export `name` (a folder of the dataset) with `write`, which gets a staging root of
/// this process's own to write below (names as in the dataset: `name/…`), then swaps it into
/// place: the earlier export is moved aside first and put back if the swap fails, so readers
/// see the old export or the new one whole, and a failed export leaves the old one as it was.
pub(crate) fn staged_export<T>(dataset: &Path, name: &str, write: impl FnOnce(&Path) -> Result<T>) -> Result<T> {
    let staging_root = dataset.join(EXPORT_STAGING_DIR);
    std::fs::create_dir_all(&staging_root).with_context(|| format!("creating {}", staging_root.display()))?;
    // Removed when dropped, on every path out of here.
    let staging = tempfile::Builder::new()
        .prefix(&format!("{name}-"))
        .tempdir_in(&staging_root)
        .with_context(|| format!("creating a staging folder in {}", staging_root.display()))?;
    let written = write(staging.path());
    let swapped = written
        .and_then(|w| swap_into_place(&staging.path().join(name), &dataset.join(name), &staging.path().join("replaced")).map(|()| w));
    drop(staging);
    // The staging folder too, when no other export is staged there.
    let _ = std::fs::remove_dir(&staging_root);
    swapped
}

/// Moves `new` to `target`, the folder there first moved to `aside` (and back on failure).
fn swap_into_place(new: &Path, target: &Path, aside: &Path) -> Result<()> {
    let had_old = target.exists();
    if had_old {
        std::fs::rename(target, aside).with_context(|| format!("moving the earlier export {} aside", target.display()))?;
    }
    if let Err(e) = std::fs::rename(new, target) {
        if had_old {
            let _ = std::fs::rename(aside, target);
        }
        return Err(e).with_context(|| format!("moving the export from {} to {}", new.display(), target.display()));
    }
    Ok(())
}

/// Rewrites the finished dataset's manifest with `change` (an export made by its own
/// command records what it wrote, as one made by the merge does).
pub(crate) fn update_manifest(dataset: &Path, change: impl FnOnce(&mut manifest::Manifest)) -> Result<()> {
    let mut m: manifest::Manifest = read_manifest(dataset)?;
    change(&mut m);
    let json = serde_json::to_vec_pretty(&m).context("serializing the manifest")?;
    crate::io::fs::write_atomic(&dataset.join(MANIFEST_FILE), &json)
}
