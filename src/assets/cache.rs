//! The cache of what is derived from a mesh, so a second run, or the other shards of an array
//! job, skip the derivation: each mesh's summary (canonical frame, box, resting poses: what a
//! run needs of it up front) and its levels of detail with their measured errors. Texture
//! pixels stay out (about 110 MB of mip chains a scan).
//!
//! - Per user: `--cache-dir`, else `ARSYNTH_CACHE_DIR`, else `$XDG_CACHE_HOME/arsynth`, else
//!   `~/.cache/arsynth`; `off` turns it off. Never inside a dataset folder. Safe to delete.
//! - Capped at `ARSYNTH_CACHE_MAX_MB` (default 4096), least recently used entries evicted first
//!   (a hit touches its entry's modification time).
//! - Each entry is written to a temporary name of its writer's own and renamed, so writers of
//!   the same entry (they write the same bytes) never see each other's half; each is checked by
//!   length and hash when read, and a damaged one is reported, recomputed and replaced.
//! - Keys: a levels-of-detail entry by the content it is derived from (positions and triangles
//!   in the canonical frame); a summary by the mesh's path, its settings and whether resting
//!   poses are wanted, valid while every file the mesh was read from has the size, inode and
//!   times it had. Both keys also hash the source of the code that derives them, so a build
//!   that derives differently never reads another build's entries.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The environment variable naming the cache folder (or `off`).
pub(crate) const CACHE_DIR_ENV: &str = "ARSYNTH_CACHE_DIR";
/// The environment variable capping its size, in MiB.
pub(crate) const CACHE_MAX_ENV: &str = "ARSYNTH_CACHE_MAX_MB";
const DEFAULT_MAX_MB: u64 = 4096;
/// Where entries go under the cache folder (a new layout gets a new name).
const ENTRIES: &str = "meshes-v1";
const MAGIC: &[u8; 8] = b"ARSYNTHC";
/// Magic, payload length (u64 LE), payload BLAKE3.
const HEADER: usize = 8 + 8 + 32;
/// A temporary file older than this is one its writer will never rename.
const STALE_PARTIAL: std::time::Duration = std::time::Duration::from_secs(3600);
/// Evicting stops once the entries fit in this share of the cap (so the next write does not
/// evict again).
const EVICT_TO: f64 = 0.75;

/// The source of every function whose output the cache holds: part of every key.
const DERIVATION_SOURCES: [&str; 13] = [
    include_str!("mod.rs"),
    include_str!("../config/inputs.rs"),
    include_str!("../conventions.rs"),
    include_str!("../geometry/polygon.rs"),
    include_str!("gltf_loader.rs"),
    include_str!("obj_loader.rs"),
    include_str!("canonical/mod.rs"),
    include_str!("canonical/support.rs"),
    include_str!("canonical/front.rs"),
    include_str!("resting.rs"),
    include_str!("detail.rs"),
    include_str!("catalog.rs"),
    include_str!("cache.rs"),
];

/// A hasher for one kind of key, seeded with the kind and the derivation's source.
pub(crate) fn key_hasher(kind: &str) -> blake3::Hasher {
    static CODE: std::sync::OnceLock<blake3::Hash> = std::sync::OnceLock::new();
    let code = CODE.get_or_init(|| {
        let mut h = blake3::Hasher::new();
        for s in DERIVATION_SOURCES {
            h.update(&(s.len() as u64).to_le_bytes()).update(s.as_bytes());
        }
        h.finalize()
    });
    let mut h = blake3::Hasher::new();
    h.update(code.as_bytes()).update(kind.as_bytes()).update(&[0]);
    h
}

/// Where the cache is, as the user chose it.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum CacheLocation {
    /// No cache: everything derived anew.
    Off,
    At(PathBuf),
}

impl CacheLocation {
    /// `flag` (`--cache-dir`, `off` for none), else the environment, else the user's cache
    /// folder; off when there is no home to find one in.
    pub(crate) fn choose(flag: Option<&Path>) -> CacheLocation {
        let named = flag.map(Path::to_path_buf).or_else(|| std::env::var_os(CACHE_DIR_ENV).filter(|v| !v.is_empty()).map(PathBuf::from));
        match named {
            Some(p) if p.as_os_str() == "off" => CacheLocation::Off,
            Some(p) => CacheLocation::At(p),
            None => std::env::var_os("XDG_CACHE_HOME")
                .filter(|v| !v.is_empty())
                .map(PathBuf::from)
                .or_else(|| std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|h| PathBuf::from(h).join(".cache")))
                .map_or(CacheLocation::Off, |base| CacheLocation::At(base.join("arsynth"))),
        }
    }
}

/// An open cache folder.
pub(crate) struct MeshCache {
    dir: PathBuf,
    max_bytes: u64,
    /// Bytes of entries, as last counted plus what this process wrote since.
    used: Mutex<u64>,
    /// Problems said once each (a read-only cache warns once, not per mesh).
    said: Mutex<std::collections::HashSet<String>>,
    /// Read, never written, touched or pruned (Python's `stream`, which writes no file).
    read_only: bool,
}

impl MeshCache {
    /// Opens the cache at `location`, refusing one inside `dataset` (the folder a run writes).
    /// A folder that cannot be made costs time, not the run: a warning and no cache.
    pub(crate) fn open(location: &CacheLocation, dataset: Option<&Path>) -> Result<Option<MeshCache>> {
        let CacheLocation::At(dir) = location else { return Ok(None) };
        if let Some(dataset) = dataset {
            let (cache, data) = (absolute(dir), absolute(dataset));
            if cache.starts_with(&data) {
                bail!(
                    "the mesh cache {} is inside the dataset folder {}: a dataset holds only its own files. Give the cache another folder (--cache-dir or {CACHE_DIR_ENV}), or `off`",
                    dir.display(),
                    dataset.display()
                );
            }
        }
        let max_mb = match std::env::var(CACHE_MAX_ENV) {
            Ok(v) => v.trim().parse::<u64>().with_context(|| format!("{CACHE_MAX_ENV}={v:?} is not a whole number of MiB"))?,
            Err(_) => DEFAULT_MAX_MB,
        };
        let entries = dir.join(ENTRIES);
        if let Err(e) = std::fs::create_dir_all(&entries) {
            eprintln!("warning: the mesh cache {} cannot be made ({e}); every mesh is derived anew", dir.display());
            return Ok(None);
        }
        let max_bytes = max_mb.saturating_mul(1 << 20);
        let cache = MeshCache { dir: dir.clone(), max_bytes, used: Mutex::new(0), said: Default::default(), read_only: false };
        let mut used = 0;
        for e in cache.entries() {
            // What a writer killed mid-write left (a live writer renames its file in moments).
            let stale = e.used.elapsed().is_ok_and(|age| age > STALE_PARTIAL);
            if !(e.path.extension().is_some_and(|x| x == "partial") && stale && std::fs::remove_file(&e.path).is_ok()) {
                used += e.len;
            }
        }
        *cache.used.lock().expect("unpoisoned") = used;
        Ok(Some(cache))
    }

    /// The cache at `location` to read only: what earlier runs derived is used, nothing is
    /// written, touched or removed; `None` where there is no cache yet.
    pub(crate) fn open_read_only(location: &CacheLocation) -> Option<MeshCache> {
        let CacheLocation::At(dir) = location else { return None };
        dir.join(ENTRIES).is_dir().then(|| MeshCache {
            dir: dir.clone(),
            max_bytes: u64::MAX,
            used: Mutex::new(0),
            said: Default::default(),
            read_only: true,
        })
    }

    /// The file entry `key` of `kind` is kept in.
    pub(crate) fn path_of(&self, kind: &str, key: &blake3::Hash) -> PathBuf {
        self.dir.join(ENTRIES).join(format!("{kind}-{}", key.to_hex()))
    }

    /// The payload of entry `key` of `kind`, if it is there and whole. A damaged entry (short,
    /// another format, a hash that does not match) is reported and removed: its caller
    /// recomputes and writes it again.
    pub(crate) fn read(&self, kind: &str, key: &blake3::Hash) -> Option<Vec<u8>> {
        let path = self.path_of(kind, key);
        let bytes = std::fs::read(&path).ok()?;
        match payload(&bytes) {
            Ok(p) if self.read_only => Some(p.to_vec()),
            Ok(p) => {
                // Recently used: evicted last.
                let _ = std::fs::File::options().write(true).open(&path).and_then(|f| f.set_modified(std::time::SystemTime::now()));
                Some(p.to_vec())
            }
            Err(why) => {
                self.damaged(kind, key, &why);
                None
            }
        }
    }

    /// Reports a damaged entry (its payload read but not understood, or `payload`'s verdict)
    /// and removes it.
    pub(crate) fn damaged(&self, kind: &str, key: &blake3::Hash, why: &str) {
        let path = self.path_of(kind, key);
        eprintln!("warning: mesh cache entry {} is damaged ({why}); recomputed", path.display());
        if !self.read_only {
            let _ = std::fs::remove_file(path);
        }
    }

    /// Stores `data` as entry `key` of `kind`, then evicts the least recently used entries
    /// while the cache is over its cap. Failing to write costs time only: said once.
    pub(crate) fn write(&self, kind: &str, key: &blake3::Hash, data: &[u8]) {
        if self.read_only {
            return;
        }
        let mut bytes = Vec::with_capacity(HEADER + data.len());
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&(data.len() as u64).to_le_bytes());
        bytes.extend_from_slice(blake3::hash(data).as_bytes());
        bytes.extend_from_slice(data);
        if let Err(e) = crate::io::fs::write_atomic_concurrent(&self.path_of(kind, key), &bytes) {
            let note = format!("the mesh cache {} cannot be written ({e:#}); meshes are derived anew", self.dir.display());
            if self.said.lock().expect("unpoisoned").insert(note.clone()) {
                eprintln!("warning: {note}");
            }
            return;
        }
        let over = {
            let mut used = self.used.lock().expect("unpoisoned");
            *used += bytes.len() as u64;
            *used > self.max_bytes
        };
        if over {
            self.evict();
        }
    }

    /// Removes the least recently used entries (any process's) until they fit in
    /// `EVICT_TO` of the cap. Another process may remove the same ones: harmless.
    fn evict(&self) {
        let mut entries = self.entries();
        entries.sort_by(|a, b| a.used.cmp(&b.used).then_with(|| a.path.cmp(&b.path)));
        let mut total: u64 = entries.iter().map(|e| e.len).sum();
        let target = (self.max_bytes as f64 * EVICT_TO) as u64;
        for e in entries {
            if total <= target {
                break;
            }
            if std::fs::remove_file(&e.path).is_ok() {
                total -= e.len;
            }
        }
        *self.used.lock().expect("unpoisoned") = total;
    }

    /// Every entry (temporary files left by a killed writer included: they count, and go first).
    fn entries(&self) -> Vec<Entry> {
        let Ok(dir) = std::fs::read_dir(self.dir.join(ENTRIES)) else { return Vec::new() };
        dir.filter_map(|e| e.ok())
            .filter_map(|e| {
                let m = e.metadata().ok().filter(|m| m.is_file())?;
                let used = m.modified().unwrap_or(std::time::UNIX_EPOCH);
                Some(Entry { path: e.path(), len: m.len(), used })
            })
            .collect()
    }
}

struct Entry {
    path: PathBuf,
    len: u64,
    used: std::time::SystemTime,
}

/// The payload of an entry's bytes, or why they are not a whole entry.
fn payload(bytes: &[u8]) -> std::result::Result<&[u8], String> {
    if bytes.len() < HEADER || &bytes[..8] != MAGIC {
        return Err(format!("{} bytes, not an arsynth cache entry", bytes.len()));
    }
    let len = u64::from_le_bytes(bytes[8..16].try_into().expect("8 bytes"));
    let data = &bytes[HEADER..];
    if data.len() as u64 != len {
        return Err(format!("{} bytes of payload, its header says {len}", data.len()));
    }
    if blake3::hash(data).as_bytes() != &bytes[16..HEADER] {
        return Err("its hash does not match its content".into());
    }
    Ok(data)
}

/// `path` made absolute against the working folder, `.` and `..` resolved by name (neither
/// needs to exist yet).
fn absolute(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn open(dir: &Path) -> MeshCache {
        MeshCache::open(&CacheLocation::At(dir.to_path_buf()), None).unwrap().expect("opened")
    }

    #[test]
    fn entries_read_back_whole_and_damaged_ones_are_refused_and_removed() {
        let dir = tempfile::tempdir().unwrap();
        let cache = open(dir.path());
        let key = blake3::hash(b"k");
        assert_eq!(cache.read("t", &key), None, "nothing there yet");
        cache.write("t", &key, b"payload");
        assert_eq!(cache.read("t", &key).as_deref(), Some(&b"payload"[..]));
        let path = cache.path_of("t", &key);
        // Truncated, then a flipped payload byte, then another file: each refused and removed.
        let whole = std::fs::read(&path).unwrap();
        for damaged in [whole[..whole.len() - 2].to_vec(), [&whole[..HEADER], b"paylOad"].concat(), b"not an entry".to_vec()] {
            std::fs::write(&path, &damaged).unwrap();
            assert_eq!(cache.read("t", &key), None);
            assert!(!path.exists(), "a damaged entry is removed");
        }
    }

    #[test]
    fn a_read_only_cache_reads_and_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let location = CacheLocation::At(dir.path().join("cache"));
        assert!(MeshCache::open_read_only(&location).is_none(), "no cache yet: none, and no folder made");
        assert!(!dir.path().join("cache").exists());
        let writer = MeshCache::open(&location, None).unwrap().expect("opened");
        let (key, other) = (blake3::hash(b"k"), blake3::hash(b"other"));
        writer.write("t", &key, b"payload");
        let path = writer.path_of("t", &key);
        let old = std::time::SystemTime::now() - std::time::Duration::from_secs(100);
        std::fs::File::options().write(true).open(&path).unwrap().set_modified(old).unwrap();
        let reader = MeshCache::open_read_only(&location).expect("there");
        assert_eq!(reader.read("t", &key).as_deref(), Some(&b"payload"[..]));
        assert_eq!(std::fs::metadata(&path).unwrap().modified().unwrap(), old, "not touched");
        reader.write("t", &other, b"new");
        assert!(!reader.path_of("t", &other).exists(), "not written");
        std::fs::write(&path, b"not an entry").unwrap();
        assert_eq!(reader.read("t", &key), None);
        assert!(path.exists(), "a damaged entry is left for a writer to replace");
    }

    #[test]
    fn past_the_cap_the_least_recently_used_entries_go_first() {
        let dir = tempfile::tempdir().unwrap();
        let mut cache = open(dir.path());
        // Room for about three 1000-byte entries.
        cache.max_bytes = 3 * (1000 + HEADER as u64) + 10;
        let keys: Vec<blake3::Hash> = (0..4u8).map(|i| blake3::hash(&[i])).collect();
        let old = std::time::SystemTime::now() - std::time::Duration::from_secs(100);
        for (i, k) in keys[..3].iter().enumerate() {
            cache.write("t", k, &[i as u8; 1000]);
            // Written in order, each a second after the last (modification times can be coarse).
            let f = std::fs::File::options().write(true).open(cache.path_of("t", k)).unwrap();
            f.set_modified(old + std::time::Duration::from_secs(i as u64)).unwrap();
        }
        // The first is read, so the second is now the least recently used.
        assert!(cache.read("t", &keys[0]).is_some());
        cache.write("t", &keys[3], &[3; 1000]);
        let present: Vec<bool> = keys.iter().map(|k| cache.path_of("t", k).exists()).collect();
        assert_eq!(present, [true, false, false, true], "evicted down to 3/4 of the cap, oldest use first");
    }

    #[test]
    fn the_location_comes_from_the_flag_then_the_environment_and_never_lies_in_the_dataset() {
        assert_eq!(CacheLocation::choose(Some(Path::new("off"))), CacheLocation::Off);
        assert_eq!(CacheLocation::choose(Some(Path::new("/c"))), CacheLocation::At("/c".into()));
        let err = MeshCache::open(&CacheLocation::At("/data/out/./cache".into()), Some(Path::new("/data/out"))).err().unwrap();
        assert!(format!("{err:#}").contains("inside the dataset folder"), "{err:#}");
        let err = MeshCache::open(&CacheLocation::At("/data/x/../out/c".into()), Some(Path::new("/data/out"))).err().unwrap();
        assert!(format!("{err:#}").contains("inside the dataset folder"), "{err:#}");
    }
}
