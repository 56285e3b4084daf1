//! The dataset's own files, as its records say: what the merge's `BLAKE3SUMS` lists, or, in a
//! dataset not merged yet, what its journals record. Readers of a dataset (the exports,
//! `check`) read through it, so a file that is missing, changed since it was written, or not
//! one of the dataset's own is refused by name. Each file read is hashed: the bytes are read
//! anyway, and BLAKE3 runs at over a GB/s, so it costs little next to decoding them.

use super::journal::{FileRecord, UnitRecord};
use super::layout::{CHECKSUMS_FILE, STATE_DIR};
use super::ledger::Ledger;
use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where a dataset's file records came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Records {
    Checksums,
    Journals,
}

pub(crate) struct DatasetFiles {
    root: PathBuf,
    /// BLAKE3 (hex) of every unit file, by its path relative to the dataset; sizes where the
    /// journals gave them.
    files: BTreeMap<String, (String, Option<u64>)>,
    pub(crate) records: Records,
}

impl DatasetFiles {
    /// The records of the dataset in `root`: `BLAKE3SUMS` when the dataset has one, else its
    /// journals; an error when it has neither.
    pub(crate) fn open(root: &Path) -> Result<DatasetFiles> {
        let sums = root.join(CHECKSUMS_FILE);
        if sums.exists() {
            let text = std::fs::read_to_string(&sums).with_context(|| format!("reading {}", sums.display()))?;
            let files = parse_checksums(&text).with_context(|| format!("reading {}", sums.display()))?;
            return Ok(DatasetFiles { root: root.to_path_buf(), files, records: Records::Checksums });
        }
        let ledger = Ledger::read(root)?;
        let mut files = BTreeMap::new();
        for f in ledger.journals.iter().flat_map(|j| &j.units).flat_map(|u| &u.files) {
            files.entry(f.path.clone()).or_insert_with(|| (f.blake3.clone(), Some(f.size)));
        }
        if files.is_empty() {
            bail!(
                "{} has no record of its files: no {CHECKSUMS_FILE} (the merge writes it) and no journal in .arsynth/ (was it copied without them?)",
                root.display()
            );
        }
        Ok(DatasetFiles { root: root.to_path_buf(), files, records: Records::Journals })
    }

    /// Where file `rel` (relative to the dataset) is.
    pub(crate) fn path(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }

    /// Whether `rel` (relative to the dataset, `/`-separated) is one of its files.
    pub(crate) fn contains(&self, rel: &str) -> bool {
        self.files.contains_key(rel)
    }

    /// The dataset's files below folder `dir` (relative, `/`-separated, no trailing slash)
    /// whose names start with `prefix`, in path order: a frame's files, by its stem.
    pub(crate) fn in_folder<'a>(&'a self, dir: &str, prefix: &'a str) -> impl Iterator<Item = &'a str> + 'a {
        let start = format!("{dir}/{prefix}");
        let len = start.len();
        self.files
            .range(start.clone()..)
            .map(|(k, _)| k.as_str())
            .take_while(move |k| k.starts_with(&start))
            .filter(move |k| !k[len..].contains('/'))
    }

    /// The bytes of the dataset's file `rel`, checked against its record: an error naming the
    /// file when it is not one of the dataset's, is missing, or has changed since it was written.
    pub(crate) fn read(&self, rel: &str) -> Result<Vec<u8>> {
        let path = self.root.join(rel);
        let Some((blake3, size)) = self.files.get(rel) else {
            bail!("{} is not one of the dataset's files (its {} do not list it)", path.display(), self.source_name());
        };
        if let Some(size) = size {
            let on_disk = std::fs::metadata(&path).with_context(|| format!("reading {}", path.display()))?.len();
            if on_disk != *size {
                bail!(
                    "{} is {on_disk} bytes; the dataset's {} say {size}: it changed since it was written",
                    path.display(),
                    self.source_name()
                );
            }
        }
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let found = blake3::hash(&bytes).to_hex().to_string();
        if &found != blake3 {
            bail!(
                "{} has changed since it was written (BLAKE3 {found}, the dataset's {} say {blake3}; {} bytes)",
                path.display(),
                self.source_name(),
                bytes.len()
            );
        }
        Ok(bytes)
    }

    fn source_name(&self) -> &'static str {
        match self.records {
            Records::Checksums => CHECKSUMS_FILE,
            Records::Journals => "journals",
        }
    }
}

/// Writes the dataset's `BLAKE3SUMS`: every file of its `units` but the bookkeeping under
/// `.arsynth/` (which a dataset may be moved without).
pub(crate) fn write_checksums(dataset: &Path, units: &[UnitRecord]) -> Result<()> {
    let files = units.iter().flat_map(|u| &u.files).filter(|f| !f.path.starts_with(&format!("{STATE_DIR}/")));
    super::fs::write_atomic(&dataset.join(CHECKSUMS_FILE), checksums_text(files).as_bytes())
}

/// `BLAKE3SUMS` of `files` (every unit file of a dataset), sorted by path.
pub(crate) fn checksums_text<'a>(files: impl IntoIterator<Item = &'a FileRecord>) -> String {
    let mut lines: Vec<String> = files.into_iter().map(|f| format!("{}  {}\n", f.blake3, f.path)).collect();
    lines.sort_by(|a, b| a[66..].cmp(&b[66..]));
    lines.concat()
}

/// `b3sum` lines: 64 hex digits, two spaces, the path.
fn parse_checksums(text: &str) -> Result<BTreeMap<String, (String, Option<u64>)>> {
    let mut files = BTreeMap::new();
    for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.is_empty()) {
        let (hash, path) = line.split_once("  ").with_context(|| format!("line {}: expected `HASH  PATH`", n + 1))?;
        if hash.len() != 64 || !hash.bytes().all(|b| b.is_ascii_hexdigit()) || path.is_empty() {
            bail!("line {}: expected 64 hex digits, two spaces and a path, got {line:?}", n + 1);
        }
        files.insert(path.to_string(), (hash.to_string(), None));
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_is_recorded_and_refuses_the_rest_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        std::fs::create_dir_all(root.join("s/q")).unwrap();
        let records = [FileRecord::of("s/q/000000.labels.json".into(), b"{}"), FileRecord::of("s/q/000000.mask.png".into(), b"png")];
        for r in &records {
            std::fs::write(root.join(&r.path), if r.path.ends_with("json") { &b"{}"[..] } else { &b"png"[..] }).unwrap();
        }
        std::fs::write(root.join("s/q/000000.extra.txt"), b"stray").unwrap();
        std::fs::write(root.join(CHECKSUMS_FILE), checksums_text(&records)).unwrap();
        let files = DatasetFiles::open(root).unwrap();
        assert_eq!(files.records, Records::Checksums);
        assert_eq!(files.in_folder("s/q", "000000.").collect::<Vec<_>>(), ["s/q/000000.labels.json", "s/q/000000.mask.png"]);
        assert_eq!(files.read("s/q/000000.mask.png").unwrap(), b"png");
        let stray = files.read("s/q/000000.extra.txt").unwrap_err().to_string();
        assert!(stray.contains("000000.extra.txt") && stray.contains("not one of the dataset's files"), "{stray}");
        std::fs::write(root.join("s/q/000000.mask.png"), b"pnG").unwrap();
        let changed = files.read("s/q/000000.mask.png").unwrap_err().to_string();
        assert!(changed.contains("000000.mask.png") && changed.contains("changed"), "{changed}");
        std::fs::remove_file(root.join("s/q/000000.labels.json")).unwrap();
        assert!(files.read("s/q/000000.labels.json").unwrap_err().to_string().contains("000000.labels.json"));
        std::fs::write(root.join(CHECKSUMS_FILE), "nonsense\n").unwrap();
        assert!(DatasetFiles::open(root).is_err());
        std::fs::remove_file(root.join(CHECKSUMS_FILE)).unwrap();
        let none = DatasetFiles::open(root).err().unwrap().to_string();
        assert!(none.contains("no record of its files"), "{none}");
    }
}
