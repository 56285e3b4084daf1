//! WebDataset export of a finished dataset: tar shards (`webdataset/shard-NNNNNN.tar`) of
//! whole samples, one per frame, in sequence then frame order, `shard_frames` to a shard. A
//! sample holds every file of its frame, named `<key>.<suffix>` with the suffix the dataset
//! gives it (`rgb.jpg`, `mask.png`, `nocs.exr`, `depth.exr`, `labels.json`, and the MobilePose
//! targets when written), byte for byte. Members are in order, with fixed metadata (mode 0644,
//! mtime 0, uid and gid 0, no user or group names), so the same dataset gives the same bytes.

use super::manifest::{SequenceInfo, WebDatasetSummary};
use super::{read_3d_manifest, refuse_existing, staged_export, update_manifest};
use crate::config::WebDatasetConfig;
use crate::io::dataset_files::DatasetFiles;
use crate::io::layout::{frame_stem, sequence_path, webdataset_key, webdataset_shard, FrameFiles, WEBDATASET_DIR};
use anyhow::{bail, Context, Result};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
struct ManifestView {
    sequences: Vec<SequenceInfo>,
    webdataset: Option<WebDatasetSummary>,
}

/// Exports a dataset folder written by `generate`; an earlier export there is replaced only
/// when `overwrite`.
pub(crate) fn export_dataset(dataset: &Path, settings: &WebDatasetConfig, overwrite: bool, progress: bool) -> Result<WebDatasetSummary> {
    let m: ManifestView = read_3d_manifest(dataset, "export-webdataset")?;
    refuse_existing(dataset, WEBDATASET_DIR, "a WebDataset export", m.webdataset.is_some(), overwrite)?;
    let summary = export(dataset, &m.sequences, settings, progress)?;
    update_manifest(dataset, |m| m.webdataset = Some(summary.clone()))?;
    Ok(summary)
}

/// Staged, then moved into place over any earlier export; `progress` shows a bar on stderr.
pub(crate) fn export(dataset: &Path, sequences: &[SequenceInfo], settings: &WebDatasetConfig, progress: bool) -> Result<WebDatasetSummary> {
    if settings.shard_frames == 0 {
        bail!("frames per WebDataset shard must be at least 1");
    }
    let mut keys = BTreeMap::new();
    for s in sequences {
        let key = webdataset_key(&s.scene, &s.sequence, 0);
        if let Some(other) = keys.insert(key.clone(), format!("{}/{}", s.scene, s.sequence)) {
            bail!("sequences {other} and {}/{} would share the WebDataset key {key} (dots become underscores)", s.scene, s.sequence);
        }
    }
    let files = DatasetFiles::open(dataset)?;
    let bar = crate::progress::bar(progress, sequences.iter().map(|s| s.frames).sum(), "WebDataset export", "frames");
    let summary = staged_export(dataset, WEBDATASET_DIR, |root| write_shards(&files, root, sequences, settings.shard_frames, &bar));
    bar.finish_and_clear();
    summary
}

fn write_shards(
    files: &DatasetFiles,
    root: &Path,
    sequences: &[SequenceInfo],
    shard_frames: usize,
    bar: &indicatif::ProgressBar,
) -> Result<WebDatasetSummary> {
    std::fs::create_dir_all(root.join(WEBDATASET_DIR)).with_context(|| format!("creating {}", root.join(WEBDATASET_DIR).display()))?;
    let mut summary = WebDatasetSummary::default();
    let mut shard: Option<Shard> = None;
    for seq in sequences {
        let members = frame_members(files, &seq.scene, &seq.sequence, seq.frames)?;
        for (index, frame) in members.iter().enumerate() {
            if summary.samples.is_multiple_of(shard_frames) {
                if let Some(s) = shard.take() {
                    s.finish()?;
                }
                let name = webdataset_shard(summary.samples / shard_frames);
                shard = Some(Shard::create(root.join(&name))?);
                summary.shards.push(name);
            }
            let key = webdataset_key(&seq.scene, &seq.sequence, index);
            let s = shard.as_mut().expect("a shard is open");
            for (suffix, rel) in frame {
                let data = files.read(rel)?;
                s.append(&format!("{key}.{suffix}"), &data)?;
            }
            summary.samples += 1;
            bar.inc(1);
        }
    }
    if let Some(s) = shard.take() {
        s.finish()?;
    }
    Ok(summary)
}

/// Per frame of a sequence, its files by suffix (the name after `<stem>.`), sorted: the
/// dataset's own files (its records list them), not whatever else lies in the folder; a frame
/// without its labels (written last) is an error naming the file.
fn frame_members(files: &DatasetFiles, scene: &str, sequence: &str, frames: usize) -> Result<Vec<BTreeMap<String, String>>> {
    let seq = sequence_path(scene, sequence);
    let mut members = Vec::with_capacity(frames);
    for i in 0..frames {
        let stem = format!("{}.", frame_stem(i));
        let frame: BTreeMap<String, String> =
            files.in_folder(&seq, &stem).map(|rel| (rel.rsplit('/').next().unwrap()[stem.len()..].to_string(), rel.to_string())).collect();
        let labels = format!("{seq}/{}", FrameFiles::new(i).labels);
        if !files.contains(&labels) {
            bail!("{} is missing from the dataset's records: its frame {i} of {seq} is not whole", files.path(&labels).display());
        }
        members.push(frame);
    }
    Ok(members)
}

/// One tar shard being written.
struct Shard {
    path: PathBuf,
    builder: tar::Builder<BufWriter<std::fs::File>>,
}

impl Shard {
    fn create(path: PathBuf) -> Result<Shard> {
        let file = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
        Ok(Shard { builder: tar::Builder::new(BufWriter::new(file)), path })
    }

    fn append(&mut self, name: &str, data: &[u8]) -> Result<()> {
        let mut header = tar::Header::new_gnu();
        header.set_entry_type(tar::EntryType::Regular);
        header.set_size(data.len() as u64);
        header.set_mode(0o644);
        header.set_mtime(0);
        header.set_uid(0);
        header.set_gid(0);
        self.builder.append_data(&mut header, name, data).with_context(|| format!("writing {name} into {}", self.path.display()))
    }

    fn finish(self) -> Result<()> {
        let path = self.path;
        let mut out = self.builder.into_inner().with_context(|| format!("finishing {}", path.display()))?;
        out.flush().with_context(|| format!("writing {}", path.display()))?;
        out.get_ref().sync_all().with_context(|| format!("syncing {}", path.display()))
    }
}
