//! The ledger: every journal of a dataset read together. What has been done and by which
//! shard; whether a new run is the same run as the one the folder holds (naming what
//! differs); every unit exactly once for the merge, each checked against its files.

use super::journal::{journal_dir, read, Header, ReadJournal, UnitRecord, Unreadable};
use super::json_diff::{differences, shorten};
use crate::shard::Shard;
use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// How a job identifies its datasets to the journals: its name (the header's `kind`) and
/// what two of its runs may differ in and still be one dataset.
#[derive(Clone, Copy, Debug)]
pub(crate) struct JobKind {
    pub name: &'static str,
    /// Top-level config keys left out of the comparison (`out`: the folder itself).
    pub config_ignored: &'static [&'static str],
    /// Top-level input keys a run finds while it runs rather than reads (shards on different
    /// machines may render on different adapters; a unit made differently shows in its hashes).
    pub inputs_ignored: &'static [&'static str],
}

impl JobKind {
    fn config_differences(&self, old: &Value, new: &Value) -> Vec<String> {
        differences(old, new, self.config_ignored)
    }

    fn input_differences(&self, old: &Value, new: &Value) -> Vec<String> {
        differences(old, new, self.inputs_ignored)
    }
}

/// Every journal of a dataset, in path order, and those that could not be read at all.
#[derive(Debug, Default)]
pub(crate) struct Ledger {
    pub journals: Vec<ReadJournal>,
    /// Journals whose header is missing, unreadable or of another dataset format: path and
    /// why. Their units count as not done.
    pub unreadable: Vec<(PathBuf, Unreadable)>,
}

/// The units of a dataset, each exactly once, as the merge needs them.
#[derive(Clone, Debug)]
pub(crate) struct Assembled {
    /// The journals' shared header (the first journal's).
    pub header: Header,
    /// Every journal's header, in journal order (their adapters may differ).
    pub headers: Vec<Header>,
    /// Unit 0, 1, … in order.
    pub units: Vec<UnitRecord>,
}

impl Ledger {
    /// Every journal in the dataset, whatever job wrote them. Only an unlistable journal folder
    /// is an error: a journal that cannot be read is listed in `unreadable`, unreadable unit
    /// lines in its `dropped`.
    pub(crate) fn read(dataset: &Path) -> Result<Ledger> {
        let dir = journal_dir(dataset);
        if !dir.is_dir() {
            return Ok(Ledger::default());
        }
        let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
            .with_context(|| format!("listing {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "jsonl"))
            .collect();
        paths.sort();
        let mut all = Ledger::default();
        for p in paths {
            match read(&p) {
                Ok(j) => all.journals.push(j),
                Err(e) => all.unreadable.push((p, e)),
            }
        }
        Ok(all)
    }

    /// Reads the dataset's journals; an error when one of them is not of job `kind`.
    pub(crate) fn read_of(dataset: &Path, kind: &JobKind) -> Result<Ledger> {
        let ledger = Ledger::read(dataset)?;
        if let Some(j) = ledger.journals.iter().find(|j| j.header.kind != kind.name) {
            bail!("{} holds a {} dataset (journal {}), not a {} one", dataset.display(), j.header.kind, j.path.display(), kind.name);
        }
        Ok(ledger)
    }

    /// The job whose journals these are (the first readable one's), if any.
    pub(crate) fn kind(&self) -> Option<&str> {
        self.journals.first().map(|j| j.header.kind.as_str())
    }

    /// The first journal of another dataset format, as an error message.
    pub(crate) fn other_format(&self, dataset: &Path) -> Option<String> {
        self.unreadable
            .iter()
            .find(|(_, why)| matches!(why, Unreadable::OtherFormat(_)))
            .map(|(p, why)| format!("{} holds a dataset ({}) {why}", dataset.display(), p.display()))
    }

    /// Notes for the user on what was found wanting: unreadable journals, dropped lines.
    pub(crate) fn notes(&self) -> Vec<String> {
        let mut notes: Vec<String> =
            self.unreadable.iter().map(|(p, why)| format!("journal {}: {why}; its units count as not done", p.display())).collect();
        for j in &self.journals {
            notes.extend(j.dropped.iter().map(|d| format!("journal {}: {d}; that unit is redone", j.path.display())));
        }
        notes
    }

    /// Why the folder's journals are not of this run (`kind`, this tool version and dataset
    /// format, `config` and `inputs` as the header holds them), naming what differs; `None`
    /// when they all are.
    pub(crate) fn differs(&self, dataset: &Path, kind: &JobKind, config: &Value, inputs: &Value) -> Option<String> {
        if let Some(why) = self.other_format(dataset) {
            return Some(why);
        }
        let version = env!("CARGO_PKG_VERSION");
        self.journals.iter().find_map(|j| {
            let at = format!("{} holds a dataset ({})", dataset.display(), j.path.display());
            if j.header.kind != kind.name {
                return Some(format!("{at} made by arsynth {}, not by arsynth {}", j.header.kind, kind.name));
            }
            if j.header.version != version {
                return Some(format!("{at} made by arsynth {}; this is arsynth {version}", j.header.version));
            }
            let d = kind.config_differences(&j.header.config, config);
            if !d.is_empty() {
                return Some(format!("{at} made with another config; these fields differ (there → here): {}", shorten(&d)));
            }
            let d = kind.input_differences(&j.header.inputs, inputs);
            (!d.is_empty()).then(|| format!("{at} made from other inputs (a changed file?); these differ (there → here): {}", shorten(&d)))
        })
    }

    /// The units some journal records as finished whose files are on disk as recorded
    /// (sizes; with `hashes`, contents too); notes on what was found wanting.
    pub(crate) fn done(&self, dataset: &Path, hashes: bool) -> (BTreeMap<usize, UnitRecord>, Vec<String>) {
        let mut done = BTreeMap::new();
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
    /// what to re-run.
    pub(crate) fn assemble(&self, dataset: &Path, kind: &JobKind, hashes: bool) -> Result<Assembled> {
        if let Some(why) = self.other_format(dataset) {
            bail!("{why}");
        }
        let Some(first) = self.journals.first() else {
            bail!(
                "{} has no journal ({}): no shard of an arsynth run has finished a unit there",
                dataset.display(),
                journal_dir(dataset).display()
            );
        };
        self.check_one_run(first, kind)?;
        let total = first.header.units;
        let mut units = Vec::with_capacity(total);
        let mut missing = Vec::new();
        for unit in 0..total {
            match self.unit_once(dataset, unit, hashes)? {
                Some(record) => units.push(record),
                None => missing.push(unit),
            }
        }
        if !missing.is_empty() {
            bail!("{}", missing_report(&missing, total, &self.journals));
        }
        Ok(Assembled { header: first.header.clone(), headers: self.journals.iter().map(|j| j.header.clone()).collect(), units })
    }

    /// All journals from one tool version (this one), config, input set and unit count.
    fn check_one_run(&self, first: &ReadJournal, kind: &JobKind) -> Result<()> {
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
            let d = kind.config_differences(&j.header.config, &first.header.config);
            if !d.is_empty() {
                bail!("the shards ran different configs: {} and {} differ in {}", j.path.display(), first.path.display(), shorten(&d));
            }
            let d = kind.input_differences(&j.header.inputs, &first.header.inputs);
            if !d.is_empty() {
                bail!(
                    "the shards read different inputs (a file changed between them?): {} and {} differ in {}",
                    j.path.display(),
                    first.path.display(),
                    shorten(&d)
                );
            }
            if j.header.units != first.header.units {
                bail!(
                    "journals disagree on the number of units: {} has {}, {} has {}",
                    first.path.display(),
                    first.header.units,
                    j.path.display(),
                    j.header.units
                );
            }
        }
        if first.header.version != env!("CARGO_PKG_VERSION") {
            bail!(
                "{} was made by arsynth {}; this is arsynth {}: merge it with that version",
                first.path.display(),
                first.header.version,
                env!("CARGO_PKG_VERSION")
            );
        }
        Ok(())
    }

    /// Unit `unit` as its journals record it, checked on disk; `None` when no journal has it.
    fn unit_once(&self, dataset: &Path, unit: usize, hashes: bool) -> Result<Option<UnitRecord>> {
        let claims: Vec<(&ReadJournal, &UnitRecord)> =
            self.journals.iter().flat_map(|j| j.units.iter().filter(move |u| u.unit == unit).map(move |u| (j, u))).collect();
        let Some(&(_, record)) = claims.first() else {
            return Ok(None);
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
        verify(dataset, record, hashes).map_err(|e| anyhow::anyhow!("unit {unit}: {e}; run the same command again to redo it"))?;
        Ok(Some(record.clone()))
    }
}

/// "N of M units are missing: …; run …".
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
        [1] => "run the same command again: it resumes, skipping what is done".to_string(),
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
    let are = if missing.len() == 1 { "is" } else { "are" };
    format!("{} of {total} units {are} missing (units {}): {rerun}; then merge again", missing.len(), list(missing))
}

/// Whether a unit's files are on disk as recorded (sizes; with `hashes`, contents too);
/// the first difference otherwise.
pub(crate) fn verify(dataset: &Path, unit: &UnitRecord, hashes: bool) -> std::result::Result<(), String> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::journal::tests::{header, unit};
    use crate::io::journal::{journal_path, Journal};

    #[test]
    fn unreadable_journals_are_listed_and_their_units_not_done() {
        let dir = tempfile::tempdir().unwrap();
        let shard = Shard { index: 1, count: 2 };
        let j = Journal::start(dir.path(), header(shard), vec![unit(3, b"x")]).unwrap();
        drop(j);
        assert_eq!(Ledger::read(dir.path()).unwrap().journals.len(), 1);
        let path = journal_path(dir.path(), shard);
        std::fs::write(&path, b"not json\n").unwrap();
        let all = Ledger::read(dir.path()).unwrap();
        assert!(all.journals.is_empty() && all.unreadable.len() == 1);
        assert!(all.notes()[0].contains(&path.display().to_string()) && all.notes()[0].contains("not done"), "{:?}", all.notes());
    }

    #[test]
    fn missing_units_say_what_to_run() {
        let dir = tempfile::tempdir().unwrap();
        let one = Journal::start(dir.path(), header(Shard::WHOLE), vec![]).unwrap();
        drop(one);
        let kind = JobKind { name: "generate", config_ignored: &["out"], inputs_ignored: &[] };
        let e = Ledger::read(dir.path()).unwrap().assemble(dir.path(), &kind, false).unwrap_err().to_string();
        assert!(e.contains("4 of 4 units are missing") && e.contains("run the same command again") && !e.contains("shard"), "{e}");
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
}
