//! Journals: what each process of a dataset finished. A process (one shard) appends one line
//! per finished unit to its own journal, `<dataset>/.arsynth/journal/shard-IIIII-of-NNNNN.jsonl`,
//! after every file of the unit is in place: its files' sizes and BLAKE3 hashes and what the
//! merge needs of the unit. The first line is the header: the dataset format version, tool
//! version, job kind, the resolved config, the shard, the unit count, and what the merge
//! needs of the inputs. `ledger` reads every journal of a dataset together.
//!
//! Appends are flushed and synced line by line, so a process killed at any point leaves every
//! earlier line whole; a torn or corrupt line is dropped on reading (its unit counts as not
//! done). When a shard finishes, its journal is rewritten sorted by unit, so a resumed run
//! ends with the same journal as an uninterrupted one. Shards never write each other's journals.

use super::layout::{DATASET_FORMAT_VERSION, STATE_DIR};
use crate::shard::Shard;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Where the journals of a dataset live.
pub(crate) fn journal_dir(dataset: &Path) -> PathBuf {
    dataset.join(STATE_DIR).join("journal")
}

/// The journal of one shard.
pub(crate) fn journal_path(dataset: &Path, shard: Shard) -> PathBuf {
    journal_dir(dataset).join(format!("shard-{:05}-of-{:05}.jsonl", shard.index, shard.count))
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Header {
    /// The dataset format this journal belongs to (`io::layout::DATASET_FORMAT_VERSION`).
    pub format_version: u32,
    pub tool: String,
    pub version: String,
    /// Which job made the dataset (`ledger::JobKind::name`).
    pub kind: String,
    pub shard: Shard,
    /// Units in the whole dataset …
    pub units: usize,
    /// … and what each holds (frames of a sequence, composites of a block), to say how much
    /// of an unfinished dataset is missing.
    pub unit_sizes: Vec<usize>,
    /// The resolved config, as the manifest writes it.
    pub config: Value,
    /// What the merge needs to know of the inputs (the job's own layout).
    pub inputs: Value,
}

impl Header {
    pub(crate) fn new(kind: &str, shard: Shard, unit_sizes: Vec<usize>, config: Value, inputs: Value) -> Header {
        Header {
            format_version: DATASET_FORMAT_VERSION,
            tool: "arsynth".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            kind: kind.into(),
            shard,
            units: unit_sizes.len(),
            unit_sizes,
            config,
            inputs,
        }
    }
}

/// One file of a unit, relative to the dataset.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct FileRecord {
    pub path: String,
    pub size: u64,
    pub blake3: String,
}

impl FileRecord {
    /// The record of `bytes` about to be written to `path` (relative to the dataset).
    pub(crate) fn of(path: String, bytes: &[u8]) -> FileRecord {
        FileRecord { path, size: bytes.len() as u64, blake3: blake3::hash(bytes).to_hex().to_string() }
    }
}

/// A finished unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct UnitRecord {
    pub unit: usize,
    /// Every file the unit wrote, sorted by path.
    pub files: Vec<FileRecord>,
    /// What the merge needs of the unit (the job's own layout).
    pub data: Value,
}

/// A journal as read back: its header and its whole unit lines; what was dropped and why.
#[derive(Clone, Debug)]
pub(crate) struct ReadJournal {
    pub path: PathBuf,
    pub header: Header,
    pub units: Vec<UnitRecord>,
    pub dropped: Vec<String>,
}

/// Why a journal could not be read.
#[derive(Debug)]
pub(crate) enum Unreadable {
    /// Written by an arsynth of another dataset format (an older one: `format_version` 1 had no field).
    OtherFormat(u32),
    /// Its header is missing or unreadable (a machine that lost power mid-write, a hand edit).
    Damaged(String),
}

impl std::fmt::Display for Unreadable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unreadable::OtherFormat(v) => write!(
                f,
                "written by an arsynth of dataset format {v}; this arsynth reads format {DATASET_FORMAT_VERSION} (finish that dataset with the arsynth that began it, or make a new one)"
            ),
            Unreadable::Damaged(why) => f.write_str(why),
        }
    }
}

/// Reads one journal; an error when its header cannot be read or is of another format.
pub(crate) fn read(path: &Path) -> std::result::Result<ReadJournal, Unreadable> {
    let text = std::fs::read(path).map_err(|e| Unreadable::Damaged(format!("reading journal {}: {e}", path.display())))?;
    let text = String::from_utf8_lossy(&text);
    let mut lines = text.split('\n');
    let header = parse_header(lines.next().unwrap_or(""))?;
    let (mut units, mut dropped) = (Vec::new(), Vec::new());
    let rest: Vec<&str> = lines.collect();
    for (i, line) in rest.iter().enumerate() {
        // The last piece after the final newline is empty for a whole journal.
        let torn = i + 1 == rest.len();
        if line.trim().is_empty() {
            continue;
        }
        if torn {
            dropped.push(format!("line {}: not terminated (the process stopped while writing it)", i + 2));
            continue;
        }
        match serde_json::from_str::<UnitRecord>(line) {
            Ok(u) if u.files.iter().all(|f| is_inside(&f.path)) => units.push(u),
            Ok(u) => dropped.push(format!("line {}: unit {} names a file outside the dataset", i + 2, u.unit)),
            Err(e) => dropped.push(format!("line {}: {e}", i + 2)),
        }
    }
    Ok(ReadJournal { path: path.to_path_buf(), header, units, dropped })
}

/// The header line: its format version first, so that another format is named as such.
fn parse_header(line: &str) -> std::result::Result<Header, Unreadable> {
    let damaged = |e: serde_json::Error| Unreadable::Damaged(format!("its header (first line) is not readable: {e}"));
    let value: Value = serde_json::from_str(line).map_err(damaged)?;
    // Format 1 journals said `"format": "arsynth-journal/1"` and had no version field.
    let version = match value.get("format_version") {
        Some(v) => v.as_u64().map_or(0, |v| v as u32),
        None if value.get("format").is_some() => 1,
        None => 0,
    };
    if version != DATASET_FORMAT_VERSION {
        return Err(Unreadable::OtherFormat(version));
    }
    serde_json::from_value(value).map_err(damaged)
}

/// A path relative to the dataset that stays inside it (no root, no `..`).
fn is_inside(path: &str) -> bool {
    let p = Path::new(path);
    !path.is_empty() && p.components().all(|c| matches!(c, std::path::Component::Normal(_)))
}

/// The writer of this process's journal.
/// It holds no unit in memory (a shard may journal thousands); `finish` reads them back.
pub(crate) struct Journal {
    dataset: PathBuf,
    path: PathBuf,
    file: std::fs::File,
    header: Header,
}

impl Journal {
    /// Starts this shard's journal: the header, then `kept` (units of an earlier run of this
    /// shard that are still whole), written atomically; then open for appending.
    pub(crate) fn start(dataset: &Path, header: Header, kept: Vec<UnitRecord>) -> Result<Journal> {
        let path = journal_path(dataset, header.shard);
        let dir = journal_dir(dataset);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        write_whole(&path, &header, &kept)?;
        let file = std::fs::OpenOptions::new().append(true).open(&path).with_context(|| format!("opening journal {}", path.display()))?;
        Ok(Journal { dataset: dataset.to_path_buf(), path, file, header })
    }

    /// Records a finished unit (after all its files are in place): its files are flushed to
    /// disk first, then the line is appended and synced.
    pub(crate) fn append(&mut self, mut unit: UnitRecord) -> Result<()> {
        super::fs::sync_filesystem(&self.dataset)?;
        unit.files.sort_by(|a, b| a.path.cmp(&b.path));
        let mut line = serde_json::to_vec(&unit).context("serializing a journal line")?;
        line.push(b'\n');
        self.file.write_all(&line).and_then(|_| self.file.sync_data()).with_context(|| {
            format!("appending to journal {} (unit {} is not recorded; it is redone on resume)", self.path.display(), unit.unit)
        })?;
        Ok(())
    }

    /// Rewrites the journal sorted by unit: the same bytes however the run was interrupted.
    pub(crate) fn finish(self) -> Result<()> {
        drop(self.file);
        let mut read = read(&self.path).map_err(|e| anyhow::anyhow!("reading back journal {}: {e}", self.path.display()))?;
        if let Some(d) = read.dropped.first() {
            bail!("journal {}: {d}, although this process wrote it", self.path.display());
        }
        read.units.sort_by_key(|u| u.unit);
        write_whole(&self.path, &self.header, &read.units)
    }
}

fn write_whole(path: &Path, header: &Header, units: &[UnitRecord]) -> Result<()> {
    let mut text = serde_json::to_vec(header).context("serializing the journal header")?;
    text.push(b'\n');
    for u in units {
        text.extend(serde_json::to_vec(u).context("serializing a journal line")?);
        text.push(b'\n');
    }
    super::fs::write_atomic_durable(path, &text)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use serde_json::json;

    pub(crate) fn header(shard: Shard) -> Header {
        Header::new("generate", shard, vec![1; 4], json!({"seed": 1, "out": "a"}), json!({}))
    }

    pub(crate) fn unit(u: usize, data: &[u8]) -> UnitRecord {
        UnitRecord { unit: u, files: vec![FileRecord::of(format!("s/u{u}.bin"), data)], data: json!({"n": u}) }
    }

    #[test]
    fn appended_units_read_back_and_a_torn_line_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let shard = Shard { index: 1, count: 2 };
        let mut j = Journal::start(dir.path(), header(shard), vec![unit(3, b"x")]).unwrap();
        j.append(unit(1, b"yy")).unwrap();
        drop(j);
        let path = journal_path(dir.path(), shard);
        let r = read(&path).unwrap();
        assert_eq!(r.header, header(shard));
        assert_eq!(r.units.iter().map(|u| u.unit).collect::<Vec<_>>(), [3, 1]);
        // A process killed mid-line: the torn line is dropped, the rest kept.
        let mut bytes = std::fs::read(&path).unwrap();
        bytes.extend_from_slice(b"{\"unit\": 5, \"fil");
        std::fs::write(&path, &bytes).unwrap();
        let r = read(&path).unwrap();
        assert_eq!(r.units.len(), 2);
        assert_eq!(r.dropped.len(), 1, "{:?}", r.dropped);
        // Garbage in the middle is dropped too, and so is a line naming a file outside the
        // dataset (which --overwrite would otherwise delete).
        std::fs::write(&path, [&bytes[..bytes.len() - 16], b"garbage\n"].concat()).unwrap();
        assert_eq!(read(&path).unwrap().units.len(), 2);
        let mut outside = unit(7, b"z");
        outside.files[0].path = "../../etc/passwd".into();
        let line = serde_json::to_string(&outside).unwrap();
        std::fs::write(&path, [&bytes[..bytes.len() - 16], line.as_bytes(), b"\n"].concat()).unwrap();
        let r = read(&path).unwrap();
        assert!(r.units.iter().all(|u| u.unit != 7) && r.dropped.iter().any(|d| d.contains("outside the dataset")), "{:?}", r.dropped);
    }

    #[test]
    fn a_journal_of_another_format_is_named_as_such() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("j.jsonl");
        let mut old = serde_json::to_value(header(Shard::WHOLE)).unwrap();
        old.as_object_mut().unwrap().remove("format_version");
        old["format"] = json!("arsynth-journal/1");
        std::fs::write(&path, format!("{old}\n")).unwrap();
        let e = read(&path).unwrap_err();
        assert!(matches!(e, Unreadable::OtherFormat(1)), "{e}");
        assert!(e.to_string().contains("dataset format 1") && e.to_string().contains(&format!("format {DATASET_FORMAT_VERSION}")), "{e}");
        std::fs::write(&path, b"not json\n").unwrap();
        assert!(matches!(read(&path).unwrap_err(), Unreadable::Damaged(_)));
    }

    #[test]
    fn finish_sorts_by_unit_so_interrupted_runs_end_alike() {
        let dir = tempfile::tempdir().unwrap();
        let shard = Shard::WHOLE;
        let mut j = Journal::start(dir.path(), header(shard), vec![]).unwrap();
        for u in [2, 0, 3, 1] {
            j.append(unit(u, &[u as u8])).unwrap();
        }
        j.finish().unwrap();
        let a = std::fs::read(journal_path(dir.path(), shard)).unwrap();
        let kept: Vec<UnitRecord> = [0, 1].map(|u| unit(u, &[u as u8])).to_vec();
        let mut j = Journal::start(dir.path(), header(shard), kept).unwrap();
        j.append(unit(3, &[3])).unwrap();
        j.append(unit(2, &[2])).unwrap();
        j.finish().unwrap();
        assert_eq!(a, std::fs::read(journal_path(dir.path(), shard)).unwrap());
    }
}
