//! The dataset folder before a run: what earlier runs (any shard, any shard count) finished
//! and still find on disk as their journals record it, a refusal when they ran another config
//! or tool version (unless `--overwrite`, which removes what they wrote), and the temporary
//! files a killed process left.

use super::KIND;
use crate::config::Config;
use crate::io::journal::{journal_dir, journal_path, Ledger, UnitRecord};
use crate::io::layout::{MANIFEST_FILE, OBJECTRON_DIR};
use crate::shard::Shard;
use anyhow::{Context, Result};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

/// What earlier runs left in the folder.
#[derive(Debug, Default)]
pub struct Prior {
    /// Units finished by any earlier run, with their files as recorded.
    pub done: BTreeSet<usize>,
    /// Those of them this shard's own journal holds (kept in it).
    pub kept: Vec<UnitRecord>,
    /// What was found wanting (torn journal lines, changed files), for the user.
    pub notes: Vec<String>,
}

/// The config as journals record it (and compare it).
pub fn config_value(config: &Config) -> Value {
    serde_json::to_value(config).expect("a config serializes")
}

/// Reads the folder's journals for a run of `config` as `shard`.
pub fn prepare(out: &Path, config: &Config, overwrite: bool, shard: Shard) -> Result<Prior> {
    let ledger = Ledger::read(out, KIND)?;
    if overwrite {
        remove_dataset(out, &ledger)?;
        return Ok(Prior::default());
    }
    ledger.check_same_run(out, &config_value(config))?;
    let (done, notes) = ledger.done(out, false);
    let own = journal_path(out, shard);
    let kept: Vec<UnitRecord> = ledger
        .journals
        .iter()
        .filter(|j| j.path == own)
        .flat_map(|j| j.units.iter())
        .filter(|u| done.get(&u.unit) == Some(*u))
        .cloned()
        .collect();
    Ok(Prior { done: done.into_keys().collect(), kept, notes })
}

/// Removes the manifest before units are (re)made: the dataset is incomplete from then until
/// it is merged again.
pub fn invalidate_manifest(out: &Path) -> Result<()> {
    let manifest = out.join(MANIFEST_FILE);
    if manifest.exists() {
        std::fs::remove_file(&manifest).with_context(|| format!("removing the old {}", manifest.display()))?;
    }
    Ok(())
}

/// `--overwrite`: removes every file the folder's journals record, the journals, the
/// manifest and the Objectron export; other files are left alone.
fn remove_dataset(out: &Path, ledger: &Ledger) -> Result<()> {
    for j in &ledger.journals {
        for f in j.units.iter().flat_map(|u| &u.files) {
            let p = out.join(&f.path);
            if p.exists() {
                std::fs::remove_file(&p).with_context(|| format!("removing {} (--overwrite)", p.display()))?;
            }
        }
    }
    for dir in [journal_dir(out), out.join(OBJECTRON_DIR)] {
        if dir.exists() {
            std::fs::remove_dir_all(&dir).with_context(|| format!("removing {} (--overwrite)", dir.display()))?;
        }
    }
    let manifest = out.join(MANIFEST_FILE);
    if manifest.exists() {
        std::fs::remove_file(&manifest).with_context(|| format!("removing {} (--overwrite)", manifest.display()))?;
    }
    Ok(())
}

/// Removes the temporary files (`.<name>.partial`) a killed process left in `dir`.
pub fn remove_partial_files(dir: &Path) -> Result<()> {
    for entry in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let p = entry.with_context(|| format!("listing {}", dir.display()))?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.starts_with('.') && name.ends_with(".partial") {
            std::fs::remove_file(&p).with_context(|| format!("removing the stale {}", p.display()))?;
        }
    }
    Ok(())
}
