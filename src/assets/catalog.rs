//! A run's catalog of meshes: what it knows of each up front (a [`MeshSummary`]: what
//! placement, the labels and the run's identity need), and each mesh itself, loaded when a
//! sequence that draws it is rendered and freed past a CPU memory budget. A catalog of
//! thousands of scans starts as fast as its summaries can be read; both the summaries and
//! the levels of detail come from the cache when it holds them (`cache.rs`).

use super::cache::{key_hasher, MeshCache};
use super::detail::{self, DetailLevel};
use super::resting::RestingPose;
use super::{keep_resting, load_geometry, resting_of, CanonicalFrame, MeshAsset, TextureSource};
use crate::config::MeshOverrides;
use anyhow::{bail, Result};
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// What a run needs of a mesh before anything renders, the same whether it was derived now
/// or read from the cache.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct MeshSummary {
    /// Stable identifier written into labels (the file stem, or the config's `id`).
    pub id: String,
    pub path: PathBuf,
    /// The config's settings it was loaded with (loaded again with them).
    pub overrides: MeshOverrides,
    pub category: String,
    /// Names of the KHR_materials_variants variants (empty: none).
    pub variants: Vec<String>,
    /// Size of the tight box (w, h, d) along the canonical x, y, z.
    pub box_size: DVec3,
    pub frame: CanonicalFrame,
    pub attribution: Option<String>,
    pub warnings: Vec<String>,
    pub winding: String,
    pub centre_of_mass: DVec3,
    /// Its stable poses, when the run places objects on them.
    pub resting: Vec<RestingPose>,
    pub triangles: usize,
    /// How often it is drawn relative to the job's other meshes (its `[[meshes]]` weight).
    pub weight: f64,
    /// The mesh as loaded, hashed ([`fingerprint`]): what loading it again must give.
    pub fingerprint: String,
    /// Which foot it is for, where its sidecar or the config says.
    #[serde(default)]
    pub foot: Option<crate::config::Foot>,
    /// The mirror image of the mesh its files hold (`mirror`): loaded, then mirrored.
    #[serde(default)]
    pub mirrored: bool,
    /// Index in the run's catalog of its mirror image (or, for a mirror image, of the
    /// original), where pairs are placed.
    #[serde(skip)]
    pub twin: Option<usize>,
}

impl MeshSummary {
    /// The summary of this mesh's mirror image, named `id`: what [`super::mirror::mirror`]
    /// does to the mesh, done to what placement knows of it. Its fingerprint stays this one's:
    /// it is made from the same files, and loading them must give this mesh.
    pub(crate) fn mirrored(&self, id: String) -> MeshSummary {
        use super::mirror::{mirror_pose, FLIP};
        MeshSummary {
            id,
            centre_of_mass: self.centre_of_mass * FLIP,
            resting: self.resting.iter().map(mirror_pose).collect(),
            foot: self.foot.map(|f| f.other()),
            mirrored: !self.mirrored,
            ..self.clone()
        }
    }

    fn of(asset: &MeshAsset, overrides: &MeshOverrides, fingerprint: String) -> MeshSummary {
        MeshSummary {
            id: asset.id.clone(),
            path: asset.path.clone(),
            overrides: overrides.clone(),
            category: asset.category.clone(),
            variants: asset.variants.clone(),
            box_size: asset.box_size,
            frame: asset.frame.clone(),
            attribution: asset.attribution.clone(),
            warnings: asset.warnings.clone(),
            winding: asset.winding.clone(),
            centre_of_mass: asset.centre_of_mass,
            resting: asset.resting.clone(),
            triangles: asset.triangle_count(),
            weight: asset.weight,
            fingerprint,
            foot: asset.foot,
            mirrored: false,
            twin: None,
        }
    }
}

/// A mesh's summary: from the cache when an entry for its path and settings is there and
/// every file it was read from is as it was; else loaded and derived (and cached).
pub(crate) fn summarize(path: &Path, overrides: &MeshOverrides, find_resting: bool, cache: Option<&MeshCache>) -> Result<MeshSummary> {
    let key = summary_key(path, overrides, find_resting);
    if let Some(summary) = cache.and_then(|c| cached_summary(c, &key)) {
        return Ok(summary);
    }
    let (mut asset, files) = load_geometry(path, overrides)?;
    let fingerprint = fingerprint(&asset);
    if find_resting {
        let found = resting_of(&asset);
        keep_resting(&mut asset, found);
    }
    let summary = MeshSummary::of(&asset, overrides, fingerprint);
    if let Some(cache) = cache {
        let entry = SummaryEntry { files: files.iter().map(|f| FileState::of(f)).collect(), summary };
        let json = serde_json::to_vec(&entry).expect("a summary serializes");
        cache.write(SUMMARY, &key, &json);
        return Ok(entry.summary);
    }
    Ok(summary)
}

const SUMMARY: &str = "summary";
const DETAIL: &str = "detail";

/// A summary as the cache holds it: with the state of every file it came from.
#[derive(Serialize, Deserialize)]
struct SummaryEntry {
    files: Vec<FileState>,
    summary: MeshSummary,
}

/// A file's size, inode and times (modification and status change, to the nanosecond), or
/// that it does not exist: a file that changed in any of them is read again.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct FileState {
    path: PathBuf,
    stat: Option<[i64; 6]>,
}

impl FileState {
    fn of(path: &Path) -> FileState {
        use std::os::unix::fs::MetadataExt;
        let stat =
            std::fs::metadata(path).ok().map(|m| [m.len() as i64, m.ino() as i64, m.mtime(), m.mtime_nsec(), m.ctime(), m.ctime_nsec()]);
        FileState { path: path.to_path_buf(), stat }
    }
}

fn summary_key(path: &Path, overrides: &MeshOverrides, find_resting: bool) -> blake3::Hash {
    let mut h = key_hasher(SUMMARY);
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    for part in [path.as_os_str(), absolute.as_os_str()] {
        h.update(part.as_encoded_bytes()).update(&[0]);
    }
    h.update(&serde_json::to_vec(overrides).expect("settings serialize")).update(&[find_resting as u8]);
    h.finalize()
}

fn cached_summary(cache: &MeshCache, key: &blake3::Hash) -> Option<MeshSummary> {
    let bytes = cache.read(SUMMARY, key)?;
    let entry: SummaryEntry = match serde_json::from_slice(&bytes) {
        Ok(e) => e,
        Err(e) => {
            cache.damaged(SUMMARY, key, &format!("not a mesh summary: {e}"));
            return None;
        }
    };
    entry.files.iter().all(|f| FileState::of(&f.path) == *f).then_some(entry.summary)
}

/// A hash of everything loading gives of a mesh (geometry, materials, textures' names, sizes
/// and sources, frame, box, winding, attribution): two loads that agree on it give the same
/// frames and labels.
pub(crate) fn fingerprint(asset: &MeshAsset) -> String {
    let mut h = blake3::Hasher::new();
    let mut text = |s: &str| {
        h.update(&(s.len() as u64).to_le_bytes()).update(s.as_bytes());
    };
    text(&format!("{:?}", (&asset.path, &asset.category, &asset.variants, &asset.frame, &asset.winding, &asset.attribution)));
    text(&format!("{:?}", (asset.box_size.to_array().map(f64::to_bits), asset.centre_of_mass.to_array().map(f64::to_bits))));
    text(&format!("{:?}", asset.materials));
    for t in &asset.textures {
        let source = match &t.source {
            TextureSource::File(p) => format!("file {}", p.display()),
            TextureSource::Pixels(p) => format!("pixels {}", blake3::hash(p)),
            TextureSource::Encoded(b) => format!("encoded {}", blake3::hash(b)),
        };
        text(&format!("{} {}x{} {} {source}", t.name, t.width, t.height, t.srgb));
    }
    for p in &asset.primitives {
        text(&format!("{} {:?} {}", p.material, p.variant_materials, p.double_sided));
    }
    for p in &asset.primitives {
        h.update(bytemuck::cast_slice(&p.vertices)).update(bytemuck::cast_slice(&p.indices));
    }
    h.finalize().to_hex().to_string()
}

/// The mesh's levels of detail: from the cache when it holds them for this geometry, else
/// derived (and cached).
pub(crate) fn detail_of(asset: &MeshAsset, cache: Option<&MeshCache>) -> Vec<DetailLevel> {
    let Some(cache) = cache else { return detail::detail_levels(asset) };
    let mut h = key_hasher(DETAIL);
    for p in &asset.primitives {
        let positions: Vec<[f32; 3]> = p.vertices.iter().map(|v| v.position).collect();
        h.update(&(positions.len() as u64).to_le_bytes()).update(bytemuck::cast_slice(&positions));
        h.update(&(p.indices.len() as u64).to_le_bytes()).update(bytemuck::cast_slice(&p.indices));
    }
    let key = h.finalize();
    if let Some(bytes) = cache.read(DETAIL, &key) {
        match decode_levels(&bytes, asset) {
            Some(levels) => return levels,
            None => cache.damaged(DETAIL, &key, "levels of detail that do not fit the mesh"),
        }
    }
    let levels = detail::detail_levels(asset);
    cache.write(DETAIL, &key, &encode_levels(&levels));
    levels
}

/// Levels as u32 little-endian words: the count, then per level its error's bits, and per
/// primitive its index count and indices.
fn encode_levels(levels: &[DetailLevel]) -> Vec<u8> {
    let mut words = vec![levels.len() as u32];
    for l in levels {
        words.push(l.error.to_bits());
        words.push(l.indices.len() as u32);
        for p in &l.indices {
            words.push(p.len() as u32);
            words.extend_from_slice(p);
        }
    }
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

/// [`encode_levels`] read back; `None` unless every level has the mesh's primitives, whole
/// triangles and indices within their vertices.
fn decode_levels(bytes: &[u8], asset: &MeshAsset) -> Option<Vec<DetailLevel>> {
    if !bytes.len().is_multiple_of(4) {
        return None;
    }
    let mut words = bytes.chunks_exact(4).map(|w| u32::from_le_bytes(w.try_into().expect("4 bytes")));
    let mut next = || words.next();
    let mut levels = Vec::new();
    for _ in 0..next()? {
        let error = f32::from_bits(next()?);
        if next()? as usize != asset.primitives.len() {
            return None;
        }
        let mut indices = Vec::with_capacity(asset.primitives.len());
        for p in &asset.primitives {
            let n = next()? as usize;
            let list: Vec<u32> = (0..n).map(|_| next()).collect::<Option<_>>()?;
            if !n.is_multiple_of(3) || list.iter().any(|&i| i as usize >= p.vertices.len()) {
                return None;
            }
            indices.push(list);
        }
        levels.push(DetailLevel { error, indices });
    }
    next().is_none().then_some(levels)
}

/// The run's meshes: their summaries, and the meshes themselves as frames draw them.
/// A clone shares the summaries and the cache, and holds no mesh yet.
pub(crate) struct Catalog {
    pub meshes: Vec<MeshSummary>,
    cache: Option<Arc<MeshCache>>,
    /// By mesh: the loaded mesh, if it is held. Locked while it loads, so a mesh two threads
    /// want at once is loaded once.
    loaded: Vec<Mutex<Option<Arc<MeshAsset>>>>,
    book: Mutex<Book>,
    /// Bytes of loaded meshes kept past their frames (`render.mesh_cpu_memory_mb`), least
    /// recently used freed first. Meshes on the GPU keep their own copy alive (`gpu_job`), so
    /// this only saves loading a mesh again for the next sequence that draws it.
    budget: u64,
}

/// Which meshes are held, their bytes and when each was last wanted.
#[derive(Default)]
struct Book {
    clock: u64,
    held: std::collections::HashMap<usize, (u64, u64)>,
}

impl Clone for Catalog {
    fn clone(&self) -> Catalog {
        Catalog::new(self.meshes.clone(), self.cache.clone(), self.budget)
    }
}

impl Catalog {
    pub(crate) fn new(meshes: Vec<MeshSummary>, cache: Option<Arc<MeshCache>>, budget: u64) -> Catalog {
        let loaded = meshes.iter().map(|_| Mutex::new(None)).collect();
        Catalog { meshes, cache, loaded, book: Mutex::default(), budget }
    }

    /// Mesh `index`, loaded now if it is not held: its geometry in the canonical frame, its
    /// levels of detail. Refused when the files now give another mesh than the summary says.
    pub(crate) fn mesh(&self, index: usize) -> Result<Arc<MeshAsset>> {
        let mut slot = self.loaded[index].lock().expect("unpoisoned");
        let mesh = match &*slot {
            Some(m) => Arc::clone(m),
            None => {
                let m = Arc::new(self.load(index)?);
                *slot = Some(Arc::clone(&m));
                m
            }
        };
        drop(slot);
        self.note_use(index, cpu_bytes(&mesh));
        Ok(mesh)
    }

    fn load(&self, index: usize) -> Result<MeshAsset> {
        let s = &self.meshes[index];
        let (mut asset, _) = load_geometry(&s.path, &s.overrides)?;
        if fingerprint(&asset) != s.fingerprint {
            bail!(
                "mesh {} is not what it was when this run read it (its files changed since, or a cache entry describes another version of them): run again",
                s.path.display()
            );
        }
        asset.detail = detail_of(&asset, self.cache.as_deref());
        if s.mirrored {
            asset = super::mirror::mirror(asset);
        }
        (asset.id, asset.weight, asset.resting, asset.warnings) = (s.id.clone(), s.weight, s.resting.clone(), s.warnings.clone());
        Ok(asset)
    }

    /// Records a use of `index` (`bytes` on the CPU), freeing the least recently used other
    /// meshes past the budget (a mesh being loaded by another thread is left alone).
    fn note_use(&self, index: usize, bytes: u64) {
        let mut book = self.book.lock().expect("unpoisoned");
        book.clock += 1;
        let now = book.clock;
        book.held.insert(index, (bytes, now));
        while book.held.values().map(|h| h.0).sum::<u64>() > self.budget {
            let Some(&lru) = book.held.iter().filter(|(&k, _)| k != index).min_by_key(|(&k, h)| (h.1, k)).map(|(k, _)| k) else { break };
            book.held.remove(&lru);
            if let Ok(mut slot) = self.loaded[lru].try_lock() {
                *slot = None;
            }
        }
    }

    /// Meshes the catalog holds on the CPU now.
    #[cfg(test)]
    fn held(&self) -> usize {
        self.loaded.iter().filter(|s| s.lock().map(|s| s.is_some()).unwrap_or(false)).count()
    }
}

/// A loaded mesh's bytes on the CPU: vertices, indices (every level's), embedded images.
fn cpu_bytes(mesh: &MeshAsset) -> u64 {
    let embedded: u64 = mesh
        .textures
        .iter()
        .map(|t| match &t.source {
            TextureSource::Encoded(b) | TextureSource::Pixels(b) => b.len() as u64,
            TextureSource::File(_) => 0,
        })
        .sum();
    mesh.gpu_bytes(&[]) + embedded
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assets::cache::CacheLocation;

    fn bundled_shoe() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("meshes/procedural-shoe/shoe.obj")
    }

    fn cache_in(dir: &Path) -> MeshCache {
        MeshCache::open(&CacheLocation::At(dir.to_path_buf()), None).unwrap().unwrap()
    }

    /// Everything a summary says, as text (f64s by their bits through serde_json's exact floats).
    fn said(s: &MeshSummary) -> String {
        serde_json::to_string(s).unwrap()
    }

    #[test]
    fn a_cache_hit_gives_what_deriving_gives() {
        let dir = tempfile::tempdir().unwrap();
        let cache = cache_in(dir.path());
        let o = MeshOverrides::default();
        let derived = summarize(&bundled_shoe(), &o, true, None).unwrap();
        let filled = summarize(&bundled_shoe(), &o, true, Some(&cache)).unwrap();
        let hit = summarize(&bundled_shoe(), &o, true, Some(&cache)).unwrap();
        assert!(!derived.resting.is_empty());
        assert_eq!(said(&derived), said(&filled));
        assert_eq!(said(&derived), said(&hit));
        // Levels of detail: derived, then from the cache.
        let (asset, _) = load_geometry(&bundled_shoe(), &o).unwrap();
        let levels = detail::detail_levels(&asset);
        assert!(!levels.is_empty());
        assert_eq!(detail_of(&asset, Some(&cache)), levels);
        assert_eq!(decode_levels(&encode_levels(&levels), &asset).as_ref(), Some(&levels));
        let entries = std::fs::read_dir(dir.path().join("meshes-v1")).unwrap().count();
        assert_eq!(entries, 2, "one summary, one set of levels");
        assert_eq!(detail_of(&asset, Some(&cache)), levels, "read back");
        // The full mesh from the catalog: the same as loading it whole.
        let catalog = Catalog::new(vec![hit], Some(Arc::new(cache)), 1 << 30);
        let whole = crate::assets::load_mesh(&bundled_shoe(), &o).unwrap();
        let lazy = catalog.mesh(0).unwrap();
        assert_eq!(lazy.detail, whole.detail);
        assert_eq!(lazy.resting, whole.resting);
        assert_eq!(fingerprint(&lazy), fingerprint(&whole));
    }

    #[test]
    fn a_changed_file_is_read_again_and_a_mesh_changed_mid_run_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let meshes = tempfile::tempdir().unwrap();
        for f in ["shoe.obj", "shoe.mtl"] {
            std::fs::copy(bundled_shoe().with_file_name(f), meshes.path().join(f)).unwrap();
        }
        let path = meshes.path().join("shoe.obj");
        let cache = cache_in(dir.path());
        let o = MeshOverrides::default();
        let first = summarize(&path, &o, false, Some(&cache)).unwrap();
        // The mesh scaled by 2 (every vertex line), same file name: a new summary, not the cached one.
        let text = std::fs::read_to_string(&path).unwrap();
        let scaled: String = text
            .lines()
            .map(|l| match l.strip_prefix("v ") {
                Some(xyz) => format!(
                    "v {}\n",
                    xyz.split_whitespace().map(|c| (c.parse::<f64>().unwrap() * 2.0).to_string()).collect::<Vec<_>>().join(" ")
                ),
                None => format!("{l}\n"),
            })
            .collect();
        std::fs::write(&path, scaled).unwrap();
        let second = summarize(&path, &o, false, Some(&cache)).unwrap();
        assert_ne!(first.fingerprint, second.fingerprint);
        // A run that read the first version finds the second when it draws the mesh: refused.
        let catalog = Catalog::new(vec![first], None, 1 << 30);
        let err = catalog.mesh(0).expect_err("refused");
        assert!(format!("{err:#}").contains("is not what it was"), "{err:#}");
        // A sidecar that appears changes the summary too.
        std::fs::write(meshes.path().join("shoe.arsynth.toml"), "category = \"boot\"\n").unwrap();
        assert_eq!(summarize(&path, &o, false, Some(&cache)).unwrap().category, "boot");
    }

    #[test]
    fn a_damaged_entry_is_recomputed() {
        let dir = tempfile::tempdir().unwrap();
        let cache = cache_in(dir.path());
        let o = MeshOverrides::default();
        let (asset, _) = load_geometry(&bundled_shoe(), &o).unwrap();
        let levels = detail_of(&asset, Some(&cache));
        let summary = summarize(&bundled_shoe(), &o, false, Some(&cache)).unwrap();
        for e in std::fs::read_dir(dir.path().join("meshes-v1")).unwrap() {
            let p = e.unwrap().path();
            let mut bytes = std::fs::read(&p).unwrap();
            let n = bytes.len();
            bytes[n - 5] ^= 0x40;
            std::fs::write(&p, bytes).unwrap();
        }
        assert_eq!(detail_of(&asset, Some(&cache)), levels);
        assert_eq!(said(&summarize(&bundled_shoe(), &o, false, Some(&cache)).unwrap()), said(&summary));
        // Both written again, whole.
        assert_eq!(detail_of(&asset, Some(&cache)), levels);
        let key = summary_key(&bundled_shoe(), &o, false);
        assert!(cached_summary(&cache, &key).is_some());
    }

    #[test]
    fn past_the_budget_the_least_recently_used_mesh_is_freed() {
        let o = MeshOverrides::default();
        let s = summarize(&bundled_shoe(), &o, false, None).unwrap();
        let budget = 64 << 20;
        let catalog = Catalog::new(vec![s.clone(), s.clone(), s], None, budget);
        let bytes = cpu_bytes(&catalog.mesh(0).unwrap());
        assert!(bytes > 0 && bytes * 3 < budget, "the bundled shoe is small");
        catalog.mesh(1).unwrap();
        catalog.mesh(2).unwrap();
        assert_eq!(catalog.held(), 3);
        // A budget of two meshes: the least recently used goes.
        catalog.book.lock().unwrap().held.values_mut().for_each(|h| h.0 = budget / 2);
        catalog.mesh(0).unwrap();
        assert_eq!(catalog.held(), 2);
        assert!(catalog.loaded[1].lock().unwrap().is_none(), "mesh 1 was used longest ago");
    }
}
