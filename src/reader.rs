//! Reading a finished Synthetic-3D dataset back frame by frame as arrays (the Python
//! package's `arsynth.open`): the frames its manifest lists, in order, each decoded from its
//! files into the [`Frame`] that `stream` hands out for it. A frame's files decode side by
//! side, and [`Dataset::read_many`] reads frames side by side, on rayon's threads.

use crate::check::consistency::FramePaths;
use crate::check::dataset::dataset_frames;
use crate::io::codec::{depth_from, exr_rgb, mask_from};
use crate::output::frame_arrays::{Frame, FrameTargets};
use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// A finished dataset's frames, in the manifest's order.
pub struct Dataset {
    root: PathBuf,
    frames: Vec<FramePaths>,
}

impl Dataset {
    /// The dataset `generate` (or `merge`) finished in `path`; anything else is an error that
    /// says what the folder is.
    pub fn open(path: &Path) -> Result<Dataset> {
        let found = dataset_frames(path)?;
        if let Some(missing) = found.unfinished {
            bail!(
                "{} is unfinished: {missing}; run the command that made it again to finish it (then `arsynth merge` if it ran in shards)",
                path.display()
            );
        }
        Ok(Dataset { root: path.to_path_buf(), frames: found.frames })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Frame `i` decoded from its files.
    pub fn read(&self, i: usize) -> Result<Frame> {
        let paths = self.frames.get(i).with_context(|| format!("frame {i} of {}: it has {}", self.root.display(), self.len()))?;
        read_frame(paths)
    }

    /// Frames `indices`, read side by side.
    pub fn read_many(&self, indices: &[usize]) -> Result<Vec<Frame>> {
        indices.par_iter().map(|&i| self.read(i)).collect()
    }
}

/// What `read_frame` needs of a labels file.
#[derive(serde::Deserialize)]
struct LabelsHead {
    image: ImageHead,
}

#[derive(serde::Deserialize)]
struct ImageHead {
    file: String,
}

fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("reading {}", path.display()))
}

/// The file at `path` (the frame's `what`) decoded by `decode`.
fn decode<T>(path: &Path, what: &str, decode: impl FnOnce(&[u8]) -> Result<T>) -> Result<T> {
    let bytes = std::fs::read(path).with_context(|| format!("reading the {what} {}", path.display()))?;
    decode(&bytes).with_context(|| format!("decoding the {what} {}", path.display()))
}

fn read_frame(p: &FramePaths) -> Result<Frame> {
    let labels = read_file(&p.labels)?;
    let head: LabelsHead = serde_json::from_slice(&labels).with_context(|| format!("reading the labels {}", p.labels.display()))?;
    let (rgb_path, mask_path, nocs_path, depth_path) =
        (p.dir.join(&head.image.file), p.dir.join(&p.names.mask), p.dir.join(&p.names.nocs), p.dir.join(&p.names.depth));
    let ((rgb, mask), (nocs, depth)) = rayon::join(
        || {
            rayon::join(
                || decode(&rgb_path, "image", |b| Ok(image::load_from_memory(b)?.to_rgb8())),
                || decode(&mask_path, "mask", mask_from),
            )
        },
        || rayon::join(|| decode(&nocs_path, "NOCS", exr_rgb), || decode(&depth_path, "depth", depth_from)),
    );
    let (rgb, (mw, mh, mask), (nw, nh, nocs), (dw, dh, depth)) = (rgb?, mask?, nocs?, depth?);
    let (width, height) = rgb.dimensions();
    for (path, size) in [(&mask_path, (mw as usize, mh as usize)), (&nocs_path, (nw, nh)), (&depth_path, (dw, dh))] {
        if size != (width as usize, height as usize) {
            bail!("{} is {}×{}, but the frame's image {} is {width}×{height}", path.display(), size.0, size.1, rgb_path.display());
        }
    }
    let targets = read_targets(p)?;
    let index = p.names.index().with_context(|| format!("{}: not a frame's labels file", p.labels.display()))?;
    let nocs = nocs.into_iter().flatten().collect();
    Ok(Frame { width, height, rgb: rgb.into_raw(), mask, nocs, depth, labels, targets, sequence: p.rel_dir.clone(), index })
}

/// The frame's MobilePose targets, where its heatmap file is there.
fn read_targets(p: &FramePaths) -> Result<Option<FrameTargets>> {
    let heatmap_path = p.dir.join(&p.names.heatmap);
    if !heatmap_path.exists() {
        return Ok(None);
    }
    let npy = |name: &str, dims: usize| -> Result<(Vec<usize>, Vec<f32>)> {
        let path = p.dir.join(name);
        let bytes = read_file(&path)?;
        let read = || -> Result<(Vec<usize>, Vec<f32>)> {
            let file = npyz::NpyFile::new(&bytes[..])?;
            let shape: Vec<usize> = file.shape().iter().map(|&d| d as usize).collect();
            if shape.len() != dims {
                bail!("expected {dims} dimensions, found the shape {shape:?}");
            }
            Ok((shape, file.into_vec::<f32>()?))
        };
        read().with_context(|| format!("reading the targets {}", path.display()))
    };
    let (grid, heatmap) = npy(&p.names.heatmap, 2)?;
    let (_, offsets) = npy(&p.names.offsets, 3)?;
    let (shape_grid, shape) = npy(&p.names.shape, 3)?;
    Ok(Some(FrameTargets { grid: [grid[0], grid[1]], shape_grid: [shape_grid[0], shape_grid[1]], heatmap, offsets, shape }))
}
