//! Journals: what each process of a dataset finished. A process (one shard) appends one line
//! per finished unit to its own journal, `<dataset>/.arsynth/journal/shard-IIIII-of-NNNNN.jsonl`,
//! after every file of the unit is in place: its files' sizes and BLAKE3 hashes and what the
//! merge needs of the unit. The first line is the header: tool version, the resolved config,
//! the shard, the unit count, and what the merge needs of the inputs.
//!
//! Appends are flushed and synced line by line, so a process killed at any point leaves every
//! earlier line whole; a torn or corrupt line is dropped on reading (its unit counts as not
//! done). When a shard finishes, its journal is rewritten sorted by unit, so a resumed run
//! ends with the same journal as an uninterrupted one. Shards never write each other's journals.

use crate::shard::Shard;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};

pub const JOURNAL_FORMAT: &str = "arsynth-journal/1";

/// The journal kinds: which job made a dataset (the header's `kind`).
pub const GENERATE_KIND: &str = "generate";
pub const COMPOSITE_KIND: &str = "composite";

/// The dataset's bookkeeping folder (journals, caches), relative to the dataset.
pub const STATE_DIR: &str = ".arsynth";

/// Where the journals of a dataset live.
pub fn journal_dir(dataset: &Path) -> PathBuf {
    dataset.join(STATE_DIR).join("journal")
}

/// The journal of one shard.
pub fn journal_path(dataset: &Path, shard: Shard) -> PathBuf {
    journal_dir(dataset).join(format!("shard-{:05}-of-{:05}.jsonl", shard.index, shard.count))
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub format: String,
    pub tool: String,
    pub version: String,
    /// Which job made the dataset: "generate" or "composite".
    pub kind: String,
    pub shard: Shard,
    /// Units in the whole dataset.
    pub units: usize,
    /// The resolved config, as the manifest writes it.
    pub config: Value,
    /// What the merge needs to know of the inputs (the job's own layout).
    pub inputs: Value,
}

impl Header {
    pub fn new(kind: &str, shard: Shard, units: usize, config: Value, inputs: Value) -> Header {
        Header {
            format: JOURNAL_FORMAT.into(),
            tool: "arsynth".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            kind: kind.into(),
            shard,
            units,
            config,
            inputs,
        }
    }
}

/// One file of a unit, relative to the dataset.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileRecord {
    pub path: String,
    pub size: u64,
    pub blake3: String,
}

impl FileRecord {
    /// The record of `bytes` about to be written to `path` (relative to the dataset).
    pub fn of(path: String, bytes: &[u8]) -> FileRecord {
        FileRecord { path, size: bytes.len() as u64, blake3: blake3::hash(bytes).to_hex().to_string() }
    }
}

/// A finished unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitRecord {
    pub unit: usize,
    /// Every file the unit wrote, sorted by path.
    pub files: Vec<FileRecord>,
    /// What the merge needs of the unit (the job's own layout).
    pub data: Value,
}

/// A journal as read back: its header and its whole unit lines; what was dropped and why.
#[derive(Clone, Debug)]
pub struct ReadJournal {
    pub path: PathBuf,
    pub header: Header,
    pub units: Vec<UnitRecord>,
    pub dropped: Vec<String>,
}

/// The journals of a dataset, in path order, and those that could not be read at all.
#[derive(Clone, Debug, Default)]
pub struct Journals {
    pub read: Vec<ReadJournal>,
    /// Journals whose header is missing or unreadable (a machine that lost power mid-write, a
    /// hand edit): path and why. Their units count as not done.
    pub unreadable: Vec<(PathBuf, String)>,
}

impl Journals {
    /// Notes for the user on what was found wanting: unreadable journals, dropped lines.
    pub fn notes(&self) -> Vec<String> {
        let mut notes: Vec<String> =
            self.unreadable.iter().map(|(p, why)| format!("journal {}: {why}; its units count as not done", p.display())).collect();
        for j in &self.read {
            notes.extend(j.dropped.iter().map(|d| format!("journal {}: {d}; that unit is redone", j.path.display())));
        }
        notes
    }
}

/// Every journal in the dataset. Only an unlistable journal folder is an error: a journal that
/// cannot be read is listed in `unreadable`, unreadable unit lines in its `dropped`.
pub fn read_all(dataset: &Path) -> Result<Journals> {
    let dir = journal_dir(dataset);
    if !dir.is_dir() {
        return Ok(Journals::default());
    }
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
        .collect();
    paths.sort();
    let mut all = Journals::default();
    for p in paths {
        match read(&p) {
            Ok(j) => all.read.push(j),
            Err(e) => all.unreadable.push((p, format!("{e:#}"))),
        }
    }
    Ok(all)
}

/// Reads one journal: an error when its header cannot be read.
pub fn read(path: &Path) -> Result<ReadJournal> {
    let text = std::fs::read(path).with_context(|| format!("reading journal {}", path.display()))?;
    let text = String::from_utf8_lossy(&text);
    let mut lines = text.split('\n');
    let first = lines.next().unwrap_or("");
    let header: Header = serde_json::from_str(first).context("its header (first line) is not readable")?;
    if header.format != JOURNAL_FORMAT {
        bail!("format {:?}, this arsynth reads {JOURNAL_FORMAT:?}", header.format);
    }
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

/// A path relative to the dataset that stays inside it (no root, no `..`).
fn is_inside(path: &str) -> bool {
    let p = Path::new(path);
    !path.is_empty() && p.components().all(|c| matches!(c, std::path::Component::Normal(_)))
}

/// The writer of this process's journal.
/// It holds no unit in memory (a shard may journal thousands); `finish` reads them back.
pub struct Journal {
    dataset: PathBuf,
    path: PathBuf,
    file: std::fs::File,
    header: Header,
}

impl Journal {
    /// Starts this shard's journal: the header, then `kept` (units of an earlier run of this
    /// shard that are still whole), written atomically; then open for appending.
    pub fn start(dataset: &Path, header: Header, kept: Vec<UnitRecord>) -> Result<Journal> {
        let path = journal_path(dataset, header.shard);
        let dir = journal_dir(dataset);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        write_whole(&path, &header, &kept)?;
        let file = std::fs::OpenOptions::new().append(true).open(&path).with_context(|| format!("opening journal {}", path.display()))?;
        Ok(Journal { dataset: dataset.to_path_buf(), path, file, header })
    }

    /// Records a finished unit (after all its files are in place): its files are flushed to
    /// disk first, then the line is appended and synced.
    pub fn append(&mut self, mut unit: UnitRecord) -> Result<()> {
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
    pub fn finish(self) -> Result<()> {
        drop(self.file);
        let mut read = read(&self.path).with_context(|| format!("reading back journal {}", self.path.display()))?;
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

/// Every journal of a dataset, read together: what has been done, and by which shard.
#[derive(Clone, Debug)]
pub struct Ledger {
    pub journals: Vec<ReadJournal>,
    /// Journals that could not be read (path, why): their units count as not done.
    pub unreadable: Vec<(PathBuf, String)>,
}

/// The units of a dataset, each exactly once, as the merge needs them.
#[derive(Clone, Debug)]
pub struct Assembled {
    /// The journals' shared header (the first journal's).
    pub header: Header,
    /// Every journal's header, in journal order (their adapters may differ).
    pub headers: Vec<Header>,
    /// Unit 0, 1, … in order.
    pub units: Vec<UnitRecord>,
}

impl Ledger {
    /// Reads the dataset's journals; an error when one of them is not of job `kind`.
    pub fn read(dataset: &Path, kind: &str) -> Result<Ledger> {
        let ledger = Ledger::read_any(dataset)?;
        if let Some(j) = ledger.journals.iter().find(|j| j.header.kind != kind) {
            bail!("{} holds a {} dataset (journal {}), not a {kind} one", dataset.display(), j.header.kind, j.path.display());
        }
        Ok(ledger)
    }

    /// Reads the dataset's journals, whatever job wrote them.
    pub fn read_any(dataset: &Path) -> Result<Ledger> {
        let all = read_all(dataset)?;
        Ok(Ledger { journals: all.read, unreadable: all.unreadable })
    }

    /// Notes on unreadable journals and dropped lines.
    pub fn notes(&self) -> Vec<String> {
        Journals { read: self.journals.clone(), unreadable: self.unreadable.clone() }.notes()
    }

    /// Why the folder's journals are not of this run (`kind`, this tool version, `config` and
    /// `inputs` as the header holds them), naming what differs; `None` when they all are.
    pub fn differs(&self, dataset: &Path, kind: &str, config: &Value, inputs: &Value) -> Option<String> {
        let version = env!("CARGO_PKG_VERSION");
        self.journals.iter().find_map(|j| {
            let at = format!("{} holds a dataset ({})", dataset.display(), j.path.display());
            if j.header.kind != kind {
                return Some(format!("{at} made by arsynth {}, not by arsynth {kind}", j.header.kind));
            }
            if j.header.version != version {
                return Some(format!("{at} made by arsynth {}; this is arsynth {version}", j.header.version));
            }
            let d = config_differences(&j.header.config, config);
            if !d.is_empty() {
                return Some(format!("{at} made with another config; these fields differ (there → here): {}", shorten(&d)));
            }
            let d = input_differences(&j.header.inputs, inputs);
            (!d.is_empty()).then(|| format!("{at} made from other inputs (a changed file?); these differ (there → here): {}", shorten(&d)))
        })
    }

    /// The units some journal records as finished whose files are on disk as recorded
    /// (sizes; with `hashes`, contents too); notes on what was found wanting.
    pub fn done(&self, dataset: &Path, hashes: bool) -> (std::collections::BTreeMap<usize, UnitRecord>, Vec<String>) {
        let mut done = std::collections::BTreeMap::new();
        let mut notes = self.notes();
        for j in &self.journals {
            for u in &j.units {
                if done.contains_key(&u.unit) {
                    continue;
                }
                match verify(dataset, u, hashes) {
                    Ok(()) => {
                        done.insert(u.unit, u.clone());
                    }
                    Err(e) => notes.push(format!("unit {} is redone: {e}", u.unit)),
                }
            }
        }
        (done, notes)
    }

    /// Every unit of the dataset exactly once, checked: one tool version and one config for
    /// all journals, each unit present, a unit in two journals only with the same bytes, its
    /// files on disk as recorded (with `hashes`, contents too). Missing units are listed with
    /// the shard to re-run.
    pub fn assemble(&self, dataset: &Path, hashes: bool) -> Result<Assembled> {
        let Some(first) = self.journals.first() else {
            bail!(
                "{} has no journal ({}): no shard of an arsynth run has finished a unit there",
                dataset.display(),
                journal_dir(dataset).display()
            );
        };
        for j in &self.journals[1..] {
            if j.header.version != first.header.version {
                bail!(
                    "the shards ran different arsynth versions: {} by arsynth {}, {} by arsynth {}",
                    first.path.display(),
                    first.header.version,
                    j.path.display(),
                    j.header.version
                );
            }
            let d = config_differences(&j.header.config, &first.header.config);
            if !d.is_empty() {
                bail!("the shards ran different configs: {} and {} differ in {}", j.path.display(), first.path.display(), shorten(&d));
            }
            let d = input_differences(&j.header.inputs, &first.header.inputs);
            if !d.is_empty() {
                bail!(
                    "the shards read different inputs (a file changed between them?): {} and {} differ in {}",
                    j.path.display(),
                    first.path.display(),
                    shorten(&d)
                );
            }
        }
        if first.header.version != env!("CARGO_PKG_VERSION") {
            bail!(
                "{} was made by arsynth {}; this is arsynth {}: merge it with that version",
                dataset.display(),
                first.header.version,
                env!("CARGO_PKG_VERSION")
            );
        }
        let total = first.header.units;
        if let Some(j) = self.journals.iter().find(|j| j.header.units != total) {
            bail!(
                "journals disagree on the number of units: {} has {total}, {} has {}",
                first.path.display(),
                j.path.display(),
                j.header.units
            );
        }
        let mut units = Vec::with_capacity(total);
        let mut missing = Vec::new();
        for unit in 0..total {
            let claims: Vec<(&ReadJournal, &UnitRecord)> =
                self.journals.iter().flat_map(|j| j.units.iter().filter(move |u| u.unit == unit).map(move |u| (j, u))).collect();
            let Some(&(_, record)) = claims.first() else {
                missing.push(unit);
                continue;
            };
            if let Some((j, other)) = claims.iter().find(|(_, u)| u.files != record.files) {
                let differs = record
                    .files
                    .iter()
                    .zip(&other.files)
                    .find(|(a, b)| a != b)
                    .map_or_else(|| "its file list".to_string(), |(a, _)| a.path.clone());
                bail!(
                    "unit {unit} was made twice with different bytes ({differs}): {} and {} disagree (another adapter, or a changed file?); remove one of the journals and re-run its shard",
                    claims[0].0.path.display(),
                    j.path.display()
                );
            }
            verify(dataset, record, hashes).map_err(|e| anyhow::anyhow!("unit {unit}: {e}; re-run its shard to redo it"))?;
            units.push(record.clone());
        }
        if !missing.is_empty() {
            bail!("{}", missing_report(&missing, total, &self.journals));
        }
        Ok(Assembled { header: first.header.clone(), headers: self.journals.iter().map(|j| j.header.clone()).collect(), units })
    }
}

/// "N of M units are missing: …; re-run shards …".
fn missing_report(missing: &[usize], total: usize, journals: &[ReadJournal]) -> String {
    let list = |v: &[usize]| {
        let shown: Vec<String> = v.iter().take(20).map(|u| u.to_string()).collect();
        if v.len() > 20 {
            format!("{}, … ({} in all)", shown.join(", "), v.len())
        } else {
            shown.join(", ")
        }
    };
    let mut counts: Vec<usize> = journals.iter().map(|j| j.header.shard.count).collect();
    counts.sort();
    counts.dedup();
    let rerun = match counts.as_slice() {
        [n] => {
            let mut shards: Vec<usize> = missing.iter().map(|&u| Shard::owner(u, *n)).collect();
            shards.sort();
            shards.dedup();
            format!(
                "re-run shard{} {} of {n} (the same command with --shard I/{n}, or that shard's array task)",
                if shards.len() > 1 { "s" } else { "" },
                list(&shards)
            )
        }
        _ => "re-run any shard count over the same folder: finished units are skipped".to_string(),
    };
    format!("{} of {total} units are missing (units {}): {rerun}; then merge again", missing.len(), list(missing))
}

/// Whether a unit's files are on disk as recorded (sizes; with `hashes`, contents too);
/// the first difference otherwise.
pub fn verify(dataset: &Path, unit: &UnitRecord, hashes: bool) -> std::result::Result<(), String> {
    for f in &unit.files {
        let path = dataset.join(&f.path);
        let size = std::fs::metadata(&path).map_err(|e| format!("{}: {e}", path.display()))?.len();
        if size != f.size {
            return Err(format!("{} is {size} bytes, the journal says {}", path.display(), f.size));
        }
        if hashes {
            let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
            let h = blake3::hash(&bytes).to_hex().to_string();
            if h != f.blake3 {
                return Err(format!("{} has changed since it was written (BLAKE3 {h}, the journal says {})", path.display(), f.blake3));
            }
        }
    }
    Ok(())
}

/// The fields in which two configs differ, as `path: old → new` (dotted paths into the
/// config; `out` is the dataset folder itself, so it is left out).
pub fn config_differences(old: &Value, new: &Value) -> Vec<String> {
    let mut out = Vec::new();
    diff("", old, new, &mut out);
    out.retain(|d| !d.starts_with("out:"));
    out
}

/// What a run finds while it runs rather than reads: left out when two runs' inputs are
/// compared (shards on different machines may render on different adapters; a unit made
/// differently shows in its hashes; environment maps' warnings are known once they load).
pub const FOUND_WHILE_RUNNING: [&str; 2] = ["adapter", "environment_warnings"];

/// The fields in which two runs' inputs differ, but for [`FOUND_WHILE_RUNNING`].
pub fn input_differences(old: &Value, new: &Value) -> Vec<String> {
    let without_adapter = |v: &Value| {
        let mut v = v.clone();
        if let Some(o) = v.as_object_mut() {
            for key in FOUND_WHILE_RUNNING {
                o.remove(key);
            }
        }
        v
    };
    let mut out = Vec::new();
    diff("", &without_adapter(old), &without_adapter(new), &mut out);
    out
}

/// A value as JSON, or for a long one its kind and size (a list of 75K cut-outs).
fn brief(v: &Value) -> String {
    let text = v.to_string();
    match v {
        _ if text.chars().count() <= 120 => text,
        Value::Array(a) => format!("[{} items]", a.len()),
        Value::Object(o) => format!("{{{} fields}}", o.len()),
        _ => format!("{}…", text.chars().take(117).collect::<String>()),
    }
}

/// At most ten differences, then how many there are.
fn shorten(d: &[String]) -> String {
    match d.len() {
        0..=10 => d.join("; "),
        n => format!("{}; … ({n} in all)", d[..10].join("; ")),
    }
}

fn diff(at: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
    let join = |k: &str| if at.is_empty() { k.to_string() } else { format!("{at}.{k}") };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                diff(&join(k), x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null), out);
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() && x.iter().all(|v| v.is_object()) => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                diff(&format!("{at}[{i}]"), p, q, out);
            }
        }
        _ if a != b => out.push(format!("{at}: {} → {}", brief(a), brief(b))),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn header(shard: Shard) -> Header {
        Header::new("generate", shard, 4, json!({"seed": 1, "out": "a"}), json!({}))
    }

    fn unit(u: usize, data: &[u8]) -> UnitRecord {
        UnitRecord { unit: u, files: vec![FileRecord::of(format!("s/u{u}.bin"), data)], data: json!({"n": u}) }
    }

    #[test]
    fn appended_units_read_back_and_a_torn_line_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let shard = Shard { index: 1, count: 2 };
        let mut j = Journal::start(dir.path(), header(shard), vec![unit(3, b"x")]).unwrap();
        j.append(unit(1, b"yy")).unwrap();
        drop(j);
        let all = read_all(dir.path()).unwrap().read;
        assert_eq!(all.len(), 1);
        assert_eq!(all[0].header, header(shard));
        assert_eq!(all[0].units.iter().map(|u| u.unit).collect::<Vec<_>>(), [3, 1]);
        // A process killed mid-line: the torn line is dropped, the rest kept.
        let path = journal_path(dir.path(), shard);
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
        // A bad header: the journal is listed as unreadable, its units as not done.
        std::fs::write(&path, b"not json\n").unwrap();
        let all = read_all(dir.path()).unwrap();
        assert!(all.read.is_empty() && all.unreadable.len() == 1);
        assert!(all.notes()[0].contains(&path.display().to_string()) && all.notes()[0].contains("not done"), "{:?}", all.notes());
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

    #[test]
    fn verify_checks_sizes_and_hashes() {
        let dir = tempfile::tempdir().unwrap();
        let u = unit(0, b"abc");
        std::fs::create_dir_all(dir.path().join("s")).unwrap();
        assert!(verify(dir.path(), &u, false).unwrap_err().contains("u0.bin"));
        std::fs::write(dir.path().join("s/u0.bin"), b"abc").unwrap();
        verify(dir.path(), &u, true).unwrap();
        std::fs::write(dir.path().join("s/u0.bin"), b"abd").unwrap();
        verify(dir.path(), &u, false).unwrap();
        assert!(verify(dir.path(), &u, true).unwrap_err().contains("changed"));
        std::fs::write(dir.path().join("s/u0.bin"), b"ab").unwrap();
        assert!(verify(dir.path(), &u, false).unwrap_err().contains("2 bytes"));
    }

    #[test]
    fn config_differences_name_the_fields() {
        let a =
            json!({"seed": 1, "out": "x", "sequences": {"frames": 24, "objects": [1, 3]}, "meshes": [{"path": "a.obj", "weight": 1.0}]});
        let b =
            json!({"seed": 2, "out": "y", "sequences": {"frames": 24, "objects": [2, 3]}, "meshes": [{"path": "b.obj", "weight": 1.0}]});
        let d = config_differences(&a, &b);
        assert_eq!(d, ["meshes[0].path: \"a.obj\" → \"b.obj\"", "seed: 1 → 2", "sequences.objects: [1,3] → [2,3]"]);
        assert!(config_differences(&a, &a).is_empty());
    }
}
