//! Reading a dataset's `manifest.json` back: what is wrong said plainly (no such folder, an
//! unfinished dataset, another dataset format) before its fields are read.

use super::layout::{DATASET_FORMAT_VERSION, MANIFEST_FILE};
use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::path::Path;

/// The manifest of the finished dataset in `dataset`, as JSON, checked to be of this format.
pub(crate) fn read_manifest_value(dataset: &Path) -> Result<Value> {
    if !dataset.is_dir() {
        bail!("{}: no such dataset folder", dataset.display());
    }
    let path = dataset.join(MANIFEST_FILE);
    if !path.exists() {
        bail!(
            "{} has no {MANIFEST_FILE}: the dataset did not finish (run the same command again to resume it, or `arsynth merge` once every shard is done)",
            dataset.display()
        );
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let value: Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    // Format 1 manifests had no version field.
    let version = value.get("format_version").map_or(Some(1), Value::as_u64);
    if version != Some(u64::from(DATASET_FORMAT_VERSION)) {
        let found = version.map_or_else(|| value["format_version"].to_string(), |v| v.to_string());
        bail!(
            "{} is of dataset format {found}; this arsynth reads format {DATASET_FORMAT_VERSION}: read it with the arsynth that made it (manifest `version`), or generate it again",
            path.display()
        );
    }
    Ok(value)
}

/// The parts of a finished dataset's manifest a reader needs (`T`).
pub(crate) fn read_manifest<T: serde::de::DeserializeOwned>(dataset: &Path) -> Result<T> {
    let value = read_manifest_value(dataset)?;
    serde_json::from_value(value).with_context(|| format!("reading {}", dataset.join(MANIFEST_FILE).display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_folder_an_unfinished_dataset_and_another_format_are_told_apart() {
        let dir = tempfile::tempdir().unwrap();
        let e = read_manifest_value(&dir.path().join("nowhere")).unwrap_err().to_string();
        assert!(e.contains("no such dataset folder"), "{e}");
        let e = read_manifest_value(dir.path()).unwrap_err().to_string();
        assert!(e.contains("did not finish"), "{e}");
        std::fs::write(dir.path().join(MANIFEST_FILE), r#"{"tool": "arsynth"}"#).unwrap();
        let e = read_manifest_value(dir.path()).unwrap_err().to_string();
        assert!(e.contains("dataset format 1") && e.contains(&format!("format {DATASET_FORMAT_VERSION}")), "{e}");
        std::fs::write(dir.path().join(MANIFEST_FILE), format!(r#"{{"format_version": {DATASET_FORMAT_VERSION}}}"#)).unwrap();
        read_manifest_value(dir.path()).unwrap();
    }
}
