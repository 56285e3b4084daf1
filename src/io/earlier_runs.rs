//! What earlier runs left in a dataset folder, read before a run starts: the units any shard
//! (of any shard count) finished that are still on disk as journaled, the ones this shard's
//! own journal keeps, and a refusal when the folder holds another run's dataset (another job,
//! tool version, config or inputs), naming what differs, unless `--overwrite` in a run
//! without shards, which removes what that run wrote. `generate` and `composite` share it.

use super::fs::{remove_any, remove_if_present};
use super::journal::{journal_dir, journal_path, UnitRecord};
use super::ledger::{JobKind, Ledger};
use crate::shard::Shard;
use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::collections::BTreeSet;
use std::path::Path;

/// This run, as its journal header will record it.
pub(crate) struct ThisRun<'a> {
    pub kind: &'a JobKind,
    pub config: &'a Value,
    pub inputs: &'a Value,
    pub shard: Shard,
    pub overwrite: bool,
    /// The dataset-wide files and folders only the merge writes (manifest, COCO, exports),
    /// relative to the dataset: stale once units are remade, removed with an old dataset.
    pub merged: &'a [&'a str],
}

/// What earlier runs left in the folder.
#[derive(Debug, Default)]
pub(crate) struct Prior {
    /// Units finished by any earlier run, with their files as recorded.
    pub done: BTreeSet<usize>,
    /// Those of them this shard's own journal holds (kept in it).
    pub kept: Vec<UnitRecord>,
    /// What was found wanting (unreadable journals, torn lines, changed files), for the user.
    pub notes: Vec<String>,
}

/// Reads the folder's journals for `run`.
pub(crate) fn read(out: &Path, run: &ThisRun) -> Result<Prior> {
    let ledger = Ledger::read(out)?;
    if let Some(why) = ledger.differs(out, run.kind, run.config, run.inputs) {
        if !run.overwrite {
            bail!("{why}. Pass --overwrite to replace it, or choose another folder");
        }
        if run.shard.count > 1 {
            bail!(
                "{why}. --overwrite replaces an old dataset only in a run without shards (with shards each would delete what the others write): remove the old dataset first (rm -r {}), then start the shards",
                out.display()
            );
        }
        remove_dataset(out, &ledger, run.merged)?;
        let note = format!("--overwrite: removed the old dataset in {}", out.display());
        return Ok(Prior { notes: vec![note], ..Prior::default() });
    }
    let (done, mut notes) = ledger.done(out, false);
    if run.overwrite && !ledger.journals.is_empty() {
        notes.push(format!("--overwrite: {} holds this same run (config, inputs, version), so finished units are kept", out.display()));
    }
    let own = journal_path(out, run.shard);
    let kept = ledger
        .journals
        .iter()
        .filter(|j| j.path == own)
        .flat_map(|j| j.units.iter())
        .filter(|u| done.get(&u.unit) == Some(*u))
        .cloned()
        .collect();
    Ok(Prior { done: done.into_keys().collect(), kept, notes })
}

/// Removes the dataset-wide files and everything derived from the frames (exports, the check
/// report) before units are (re)made: they would describe frames that are about to change,
/// and the dataset is incomplete from then until it is merged again. Another shard removing
/// them first is no error.
pub(crate) fn invalidate_merged(out: &Path, merged: &[&str]) -> Result<()> {
    for name in merged {
        remove_any(&out.join(name))
            .context("removing what was made from the frames before (the merge's files, exports, the check report)")?;
    }
    Ok(())
}

/// `--overwrite`: removes every file the folder's journals record, the journals and the merged
/// files; other files are left alone.
fn remove_dataset(out: &Path, ledger: &Ledger, merged: &[&str]) -> Result<()> {
    for f in ledger.journals.iter().flat_map(|j| &j.units).flat_map(|u| &u.files) {
        remove_if_present(&out.join(&f.path)).context("--overwrite")?;
    }
    for name in merged {
        remove_any(&out.join(name)).context("--overwrite")?;
    }
    let journals = journal_dir(out);
    if journals.exists() {
        std::fs::remove_dir_all(&journals).with_context(|| format!("removing {} (--overwrite)", journals.display()))?;
    }
    Ok(())
}

/// Removes the temporary files (`.<name>.partial`) a killed writer left in `dir` among the
/// files of `owned` (this shard's to write; others' writers may be at work beside them).
pub(crate) fn remove_partial_files(dir: &Path, owned: impl Fn(&str) -> bool) -> Result<()> {
    for entry in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let p = entry.with_context(|| format!("listing {}", dir.display()))?.path();
        let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if let Some(file) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".partial")) {
            if owned(file) {
                remove_if_present(&p).context("removing a stale temporary file")?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::journal::{FileRecord, Header, Journal};
    use serde_json::json;

    const KIND: JobKind = JobKind { name: "generate", config_ignored: &["out"], inputs_ignored: &["adapter"] };

    fn run<'a>(config: &'a Value, inputs: &'a Value, shard: Shard, overwrite: bool) -> ThisRun<'a> {
        ThisRun { kind: &KIND, config, inputs, shard, overwrite, merged: &["manifest.json"] }
    }

    /// A dataset of one finished unit (file `a/u0.bin`) made with `config`.
    fn dataset(dir: &Path, config: &Value, inputs: &Value) {
        std::fs::create_dir_all(dir.join("a")).unwrap();
        std::fs::write(dir.join("a/u0.bin"), b"data").unwrap();
        std::fs::write(dir.join("manifest.json"), b"{}").unwrap();
        let header = Header::new("generate", Shard::WHOLE, vec![1, 1], config.clone(), inputs.clone());
        let mut j = Journal::start(dir, header, vec![]).unwrap();
        j.append(UnitRecord { unit: 0, files: vec![FileRecord::of("a/u0.bin".into(), b"data")], data: json!({}) }).unwrap();
        j.finish().unwrap();
    }

    #[test]
    fn the_same_run_resumes_and_another_is_refused_by_field() {
        let dir = tempfile::tempdir().unwrap();
        let (config, inputs) = (json!({"seed": 1, "sequences": {"frames": 4}}), json!({"meshes": [{"triangles": 10}], "adapter": "x"}));
        dataset(dir.path(), &config, &inputs);
        // The same config and inputs (on another adapter): unit 0 is done, kept in the journal.
        let other_adapter = json!({"meshes": [{"triangles": 10}], "adapter": "y"});
        let p = read(dir.path(), &run(&config, &other_adapter, Shard::WHOLE, false)).unwrap();
        assert_eq!(p.done.into_iter().collect::<Vec<_>>(), [0]);
        assert_eq!(p.kept.len(), 1);
        // Another config, other inputs: refused, naming the field.
        let e = format!(
            "{:#}",
            read(dir.path(), &run(&json!({"seed": 1, "sequences": {"frames": 6}}), &inputs, Shard::WHOLE, false)).unwrap_err()
        );
        assert!(e.contains("sequences.frames: 4 → 6") && e.contains("--overwrite"), "{e}");
        let changed = json!({"meshes": [{"triangles": 12}], "adapter": "x"});
        let e = format!("{:#}", read(dir.path(), &run(&config, &changed, Shard::WHOLE, false)).unwrap_err());
        assert!(e.contains("other inputs") && e.contains("meshes[0].triangles: 10 → 12"), "{e}");
        // --overwrite with shards is refused; nothing is removed.
        let e = format!("{:#}", read(dir.path(), &run(&config, &changed, Shard { index: 0, count: 2 }, true)).unwrap_err());
        assert!(e.contains("without shards") && e.contains("rm -r"), "{e}");
        assert!(dir.path().join("a/u0.bin").exists());
        // --overwrite of the same run keeps it; of another run removes what it wrote.
        let p = read(dir.path(), &run(&config, &inputs, Shard::WHOLE, true)).unwrap();
        assert_eq!(p.done.len(), 1);
        let p = read(dir.path(), &run(&config, &changed, Shard::WHOLE, true)).unwrap();
        assert!(p.done.is_empty());
        for gone in ["a/u0.bin", "manifest.json", ".arsynth/journal"] {
            assert!(!dir.path().join(gone).exists(), "{gone} is left");
        }
    }

    #[test]
    fn only_owned_partial_files_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        for name in [".000001.mask.png.partial", ".000002.mask.png.partial", "000001.mask.png"] {
            std::fs::write(dir.path().join(name), b"x").unwrap();
        }
        remove_partial_files(dir.path(), |f| f.starts_with("000001.")).unwrap();
        let mut left: Vec<String> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        left.sort();
        assert_eq!(left, [".000002.mask.png.partial", "000001.mask.png"]);
    }
}
