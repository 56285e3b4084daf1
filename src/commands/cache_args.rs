//! `--cache-dir`, for the commands that read meshes: where the cache of what is derived from
//! them lives (`assets::cache`).

use crate::assets::cache::{CacheLocation, MeshCache};
use anyhow::Result;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The mesh cache's folder, as the command line gives it.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct MeshCacheArgs {
    /// Folder of the mesh cache (canonical frames, boxes, levels of detail, resting poses; safe to delete), `off` for none [default: $ARSYNTH_CACHE_DIR, else $XDG_CACHE_HOME/arsynth, else ~/.cache/arsynth].
    #[arg(long, value_name = "DIR")]
    pub cache_dir: Option<PathBuf>,
}

impl MeshCacheArgs {
    /// The cache, open (`None`: off, or a folder that cannot be made, said on stderr); refused
    /// inside `dataset`.
    pub(crate) fn open(&self, dataset: Option<&Path>) -> Result<Option<Arc<MeshCache>>> {
        let location = CacheLocation::choose(self.cache_dir.as_deref());
        Ok(MeshCache::open(&location, dataset)?.map(Arc::new))
    }

    /// The cache to read only (nothing written), where there is one.
    pub(crate) fn open_read_only(&self) -> Option<Arc<MeshCache>> {
        MeshCache::open_read_only(&CacheLocation::choose(self.cache_dir.as_deref())).map(Arc::new)
    }
}
