//! Verdicts on input images, cached in the dataset folder
//! (`.arsynth/cache/<kind>-<root>.json`) keyed by each file's path, size and modification
//! time and by the filter settings, so every shard and every resumed run judges each input
//! once: with 75K cut-outs the first judging decodes them all, later ones only look at their
//! metadata. A cache that cannot be read is judged anew.

use crate::io::fs::write_atomic_shared;
use crate::io::layout::STATE_DIR;
use anyhow::Result;
use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const CACHE_FORMAT: &str = "arsynth-judged/1";

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Entry<V> {
    size: u64,
    modified_ns: u128,
    verdict: V,
}

#[derive(Serialize, Deserialize)]
struct CacheFile<V> {
    format: String,
    /// The settings the verdicts were reached with.
    settings: Value,
    entries: BTreeMap<String, Entry<V>>,
}

/// Judges files through the cache.
pub(super) struct Judged<V> {
    pub verdicts: Vec<(PathBuf, V)>,
    /// How many verdicts came from the cache.
    pub cached: usize,
}

/// The cache file of the inputs of `kind` under `root`.
fn cache_path(dataset: &Path, kind: &str, root: &Path) -> PathBuf {
    let key = blake3::hash(root.display().to_string().as_bytes()).to_hex();
    dataset.join(STATE_DIR).join("cache").join(format!("{kind}-{}.json", &key[..16]))
}

/// Judges `files` (with `judge`, in parallel), reusing the verdicts the dataset's cache holds
/// for unchanged files judged with the same `settings`, and saves the cache when it changed.
/// A verdict `V` is whatever the caller's judge returns (serialized into the cache as it is);
/// only those `lasting` accepts are kept (not a read error that may pass), and only for
/// files whose size and time could be read.
pub(super) fn judge_all<V: Clone + Send + Sync + Serialize + DeserializeOwned>(
    dataset: &Path,
    kind: &str,
    root: &Path,
    settings: &Value,
    files: Vec<PathBuf>,
    judge: impl Fn(&Path) -> V + Sync,
    lasting: impl Fn(&V) -> bool,
) -> Result<Judged<V>> {
    let path = cache_path(dataset, kind, root);
    let old: BTreeMap<String, Entry<V>> = std::fs::read(&path)
        .ok()
        .and_then(|b| serde_json::from_slice::<CacheFile<V>>(&b).ok())
        .filter(|c| c.format == CACHE_FORMAT && &c.settings == settings)
        .map(|c| c.entries)
        .unwrap_or_default();
    let results: Vec<(PathBuf, Entry<V>, bool)> = files
        .into_par_iter()
        .map(|p| {
            let (size, modified_ns) = stamp(&p);
            let key = p.display().to_string();
            match old.get(&key) {
                Some(e) if e.size == size && e.modified_ns == modified_ns => (p, e.clone(), true),
                _ => {
                    let verdict = judge(&p);
                    (p, Entry { size, modified_ns, verdict }, false)
                }
            }
        })
        .collect();
    let cached = results.iter().filter(|r| r.2).count();
    let entries: BTreeMap<String, Entry<V>> = results
        .iter()
        .filter(|(_, e, _)| (e.size, e.modified_ns) != (0, 0) && lasting(&e.verdict))
        .map(|(p, e, _)| (p.display().to_string(), e.clone()))
        .collect();
    // Every verdict from the cache and nothing dropped: the file on disk says it already
    // (later shards and resumed runs do not rewrite it).
    let unchanged = cached == results.len() && entries.len() == old.len();
    if !unchanged {
        let file = CacheFile { format: CACHE_FORMAT.into(), settings: settings.clone(), entries };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).ok();
        }
        // A cache that cannot be saved costs time, not correctness.
        if let Err(e) = serde_json::to_vec(&file).map_err(anyhow::Error::from).and_then(|b| write_atomic_shared(&path, &b)) {
            log::warn!("could not save the judging cache {}: {e:#}", path.display());
        }
    }
    Ok(Judged { verdicts: results.into_iter().map(|(p, e, _)| (p, e.verdict)).collect(), cached })
}

/// A file's size and modification time (0 when unknown: judged anew).
fn stamp(p: &Path) -> (u64, u128) {
    match std::fs::metadata(p) {
        Ok(m) => (m.len(), m.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos())),
        Err(_) => (0, 0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn unchanged_files_are_not_judged_again() {
        let dir = tempfile::tempdir().unwrap();
        let inputs = dir.path().join("in");
        std::fs::create_dir_all(&inputs).unwrap();
        let files: Vec<PathBuf> = (0..3).map(|i| inputs.join(format!("{i}.png"))).collect();
        for f in &files {
            std::fs::write(f, b"x").unwrap();
        }
        let calls = AtomicUsize::new(0);
        let judge = |_: &Path| {
            calls.fetch_add(1, Ordering::SeqCst);
            (1u32, 1u32)
        };
        let settings = serde_json::json!({"min_size": 16});
        let out = dir.path().join("out");
        let first = judge_all(&out, "cutouts", &inputs, &settings, files.clone(), judge, |_| true).unwrap();
        assert_eq!((first.cached, calls.load(Ordering::SeqCst)), (0, 3));
        let again = judge_all(&out, "cutouts", &inputs, &settings, files.clone(), judge, |_| true).unwrap();
        assert_eq!((again.cached, calls.load(Ordering::SeqCst)), (3, 3));
        assert_eq!(again.verdicts, first.verdicts);
        // A changed file is judged again; other settings judge everything again.
        std::fs::write(&files[1], b"longer").unwrap();
        assert_eq!(judge_all(&out, "cutouts", &inputs, &settings, files.clone(), judge, |_| true).unwrap().cached, 2);
        assert_eq!(
            judge_all(&out, "cutouts", &inputs, &serde_json::json!({"min_size": 8}), files.clone(), judge, |_| true).unwrap().cached,
            0
        );
        // Verdicts that may not last (a read error) are judged again every time.
        let other = dir.path().join("other");
        assert_eq!(judge_all(&other, "cutouts", &inputs, &settings, files.clone(), judge, |_| false).unwrap().cached, 0);
        assert_eq!(judge_all(&other, "cutouts", &inputs, &settings, files, judge, |_| false).unwrap().cached, 0);
    }
}
