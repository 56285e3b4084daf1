//! Files on disk: every file is written to a temporary name in its folder and renamed, so a
//! stopped run never leaves a file that looks complete but is not; folders are proved
//! writable before long work starts.

use anyhow::{Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `data` to `path` atomically (temp file in the same folder, renamed; not synced, see
/// [`sync_filesystem`]). Each dataset file has one writer, so its temp name is fixed, and a
/// redone unit overwrites what a killed writer left.
pub(crate) fn write_atomic(path: &Path, data: &[u8]) -> Result<()> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    write_via(path, &path.with_file_name(format!(".{name}.partial")), data, false)
}

/// [`write_atomic`] for a file that several processes may write at once (a cache shared by
/// the shards): a temp name of this process's own, and synced before the rename.
pub(crate) fn write_atomic_shared(path: &Path, data: &[u8]) -> Result<()> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    write_via(path, &path.with_file_name(format!(".{name}.{}.partial", std::process::id())), data, true)
}

/// [`write_atomic`] for a file that any thread of any process may write at the same moment
/// with the same content (a content-addressed cache entry): a temp name of the writer's own
/// (process and call), not synced (its readers verify what they read).
pub(crate) fn write_atomic_concurrent(path: &Path, data: &[u8]) -> Result<()> {
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    write_via(path, &path.with_file_name(format!(".{name}.{}-{call}.partial", std::process::id())), data, false)
}

/// [`write_atomic`] that also syncs the file before the rename (and the folder after), so a
/// machine that loses power keeps the old file or the new one: for the journals.
pub(crate) fn write_atomic_durable(path: &Path, data: &[u8]) -> Result<()> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    write_via(path, &path.with_file_name(format!(".{name}.partial")), data, true)?;
    if let Some(dir) = path.parent() {
        std::fs::File::open(dir).and_then(|d| d.sync_all()).with_context(|| format!("syncing folder {}", dir.display()))?;
    }
    Ok(())
}

fn write_via(path: &Path, tmp: &Path, data: &[u8], sync: bool) -> Result<()> {
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(tmp)?;
        f.write_all(data)?;
        f.flush()?;
        if sync {
            f.sync_all()?;
        }
        drop(f);
        std::fs::rename(tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(tmp);
        return Err(e).with_context(|| format!("writing {}", path.display()));
    }
    Ok(())
}

/// Flushes everything written so far to the filesystem holding `dir` to its disk: called once
/// per unit before its journal line, so a journal never records a unit that a power loss
/// could take back (one call per unit, not one fsync per file).
pub(crate) fn sync_filesystem(dir: &Path) -> Result<()> {
    let d = std::fs::File::open(dir).with_context(|| format!("opening {} to sync it", dir.display()))?;
    #[cfg(target_os = "linux")]
    let synced = rustix::fs::syncfs(&d).map_err(std::io::Error::from);
    #[cfg(not(target_os = "linux"))]
    let synced = {
        rustix::fs::sync();
        Ok::<(), std::io::Error>(())
    };
    drop(d);
    synced.with_context(|| format!("syncing the filesystem of {} to disk", dir.display()))
}

/// `path` as a dataset records it: relative to `root` and `/`-separated, so that the dataset
/// stays valid when it moves to another machine (`root` is recorded once, in the manifest).
/// A path outside `root` is kept as it is.
pub(crate) fn portable_path(root: &Path, path: &Path) -> String {
    match path.strip_prefix(root) {
        Ok(rel) if rel.as_os_str().is_empty() => ".".to_string(),
        Ok(rel) => rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/"),
        Err(_) => path.display().to_string(),
    }
}

/// `text` (a message) with each path in it that starts `root/` made relative to `root`: only
/// where a path starts (at the start, or after a space, quote or bracket), so `/data/w/x` keeps
/// its bytes when the root is `/w`. With root `/` nothing changes.
pub(crate) fn portable_message(root: &Path, text: &str) -> String {
    if root == Path::new("/") {
        return text.to_string();
    }
    let prefix = format!("{}/", root.display());
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find(&prefix) {
        let before = rest[..at].chars().next_back().or_else(|| out.chars().next_back());
        let starts_path = before.is_none_or(|c| c.is_whitespace() || "\"'([{<`=:".contains(c));
        out.push_str(&rest[..at]);
        if !starts_path {
            out.push_str(&prefix);
        }
        rest = &rest[at + prefix.len()..];
    }
    out.push_str(rest);
    out
}

/// Whether `text` (a path as written) has glob wildcards in it.
pub(crate) fn is_glob(text: &str) -> bool {
    text.contains(['*', '?', '['])
}

/// `p` from the current folder with `.` and `..` taken out lexically (links are not
/// resolved: a linked folder keeps the name it was given, and mesh ids come from names); as
/// it is if the current folder cannot be found.
pub(crate) fn absolute_path(p: &Path) -> PathBuf {
    use std::path::Component;
    let whole = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let mut out = PathBuf::new();
    for c in whole.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out
}

/// The deepest folder that holds every one of `paths` (absolute), reading a glob pattern only
/// up to its first component with a wildcard; `/` when they share nothing else.
pub(crate) fn common_folder<'a>(paths: impl IntoIterator<Item = &'a Path>) -> PathBuf {
    let mut common: Option<Vec<std::path::Component>> = None;
    for p in paths {
        let literal: Vec<std::path::Component> = p.components().take_while(|c| !is_glob(&c.as_os_str().to_string_lossy())).collect();
        common = Some(match common {
            None => literal,
            Some(c) => c.into_iter().zip(literal).take_while(|(a, b)| a == b).map(|(a, _)| a).collect(),
        });
    }
    let folder: PathBuf = common.unwrap_or_default().into_iter().collect();
    if folder.as_os_str().is_empty() {
        PathBuf::from("/")
    } else {
        folder
    }
}

/// Removes `path` if it is there: another process removing it first is no error.
pub(crate) fn remove_if_present(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e).with_context(|| format!("removing {}", path.display())),
        _ => Ok(()),
    }
}

/// Removes the file or folder at `path` (a folder with all it holds); nothing there is no
/// error, and neither is another process removing it at the same time.
pub(crate) fn remove_any(path: &Path) -> Result<()> {
    let gone = |e: &std::io::Error| e.kind() == std::io::ErrorKind::NotFound;
    match std::fs::symlink_metadata(path) {
        Err(e) if gone(&e) => Ok(()),
        Err(e) => Err(e).with_context(|| format!("removing {}", path.display())),
        Ok(m) if m.is_dir() => match std::fs::remove_dir_all(path) {
            // Another shard emptying it alongside: what is left goes on the second pass.
            Err(e) if gone(&e) => std::fs::remove_dir_all(path).or_else(|e| if gone(&e) { Ok(()) } else { Err(e) }),
            other => other,
        }
        .with_context(|| format!("removing {}", path.display())),
        Ok(_) => remove_if_present(path),
    }
}

/// Creates `dir` and proves it is writable, before any long work starts. The probe's name is
/// this process's, so shards starting together into one folder do not trip over each other.
pub(crate) fn ensure_writable_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating output folder {}", dir.display()))?;
    let probe = dir.join(format!(".arsynth-write-test-{}", std::process::id()));
    std::fs::write(&probe, b"ok").with_context(|| format!("output folder {} is not writable", dir.display()))?;
    remove_if_present(&probe).with_context(|| format!("cleaning up {}", probe.display()))?;
    Ok(())
}

/// Every file below `root` (recursively) that `keep` accepts, in path order.
pub(crate) fn files_below(root: &Path, keep: impl Fn(&Path) -> bool) -> Result<Vec<PathBuf>> {
    let mut out = vec![];
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).with_context(|| format!("listing {}", dir.display()))? {
            let p = entry.with_context(|| format!("listing {}", dir.display()))?.path();
            if p.is_dir() {
                stack.push(p);
            } else if keep(&p) {
                out.push(p);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Total size of the files under `dir`.
pub(crate) fn folder_size(dir: &Path) -> u64 {
    let mut total = 0;
    let mut stack: Vec<PathBuf> = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        if let Ok(entries) = std::fs::read_dir(&d) {
            for e in entries.flatten() {
                match e.metadata() {
                    Ok(m) if m.is_dir() => stack.push(e.path()),
                    Ok(m) => total += m.len(),
                    Err(_) => {}
                }
            }
        }
    }
    total
}

#[cfg(test)]
mod tests {

    #[test]
    fn portable_paths_are_relative_to_the_common_folder() {
        let root =
            common_folder([Path::new("/w/main/scenes/floor"), Path::new("/w/shared/assets/meshes/*/model.obj"), Path::new("/w/shared/x")]);
        assert_eq!(root, Path::new("/w"));
        assert_eq!(portable_path(&root, Path::new("/w/main/scenes/floor")), "main/scenes/floor");
        assert_eq!(portable_path(&root, Path::new("/w")), ".");
        assert_eq!(portable_path(&root, Path::new("/elsewhere/a.obj")), "/elsewhere/a.obj", "outside the root: kept");
        assert_eq!(common_folder([Path::new("/a/b"), Path::new("/c")]), Path::new("/"));
        assert_eq!(common_folder([Path::new("/a/b/*.obj")]), Path::new("/a/b"));
        let m = "mesh /w/main/a.obj: texture (/w/shared/t.png) missing; /data/w/x.png kept; '/w/q'";
        assert_eq!(portable_message(Path::new("/w"), m), "mesh main/a.obj: texture (shared/t.png) missing; /data/w/x.png kept; 'q'");
        assert_eq!(portable_message(Path::new("/"), m), m);
    }

    use super::*;

    #[test]
    fn failed_write_names_the_file() {
        let err = write_atomic(Path::new("/nonexistent-dir/x.json"), b"{}").unwrap_err();
        assert!(format!("{err:#}").contains("/nonexistent-dir/x.json"));
    }
}
