//! One frame as arrays: what `stream` hands its caller in place of the files `generate`
//! writes, and what a dataset's files decode to (`reader`). Both sides build it here, so a
//! streamed frame and the same frame read back from disk are the same values: the mask's
//! ids, NOCS as the half floats the EXR keeps, depth as the float EXR keeps it, the labels
//! as the labels file's bytes.

use crate::products::mobilepose::{Targets, NUM_OFFSETS};
use crate::products::{labels::FrameLabels, FrameProducts};
use crate::render::RenderOutput;
use anyhow::{Context, Result};

/// A frame's images and labels. Arrays are row-major, `height` rows of `width` pixels.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// RGB8, 3 bytes a pixel: the image before it is encoded (a PNG file's pixels).
    pub rgb: Vec<u8>,
    /// Instance ids (0: none), as the 16-bit mask PNG holds them.
    pub mask: Vec<u16>,
    /// NOCS, 3 floats a pixel (0 where uncovered), the half floats of the NOCS EXR.
    pub nocs: Vec<f32>,
    /// −Z in metres, 0 where nothing was rendered.
    pub depth: Vec<f32>,
    /// The labels file's JSON, byte for byte.
    pub labels: Vec<u8>,
    /// The MobilePose targets, where the config writes them.
    pub targets: Option<FrameTargets>,
    /// The sequence's folder relative to the dataset (`scene/sequence`), and the frame's index in it.
    pub sequence: String,
    pub index: usize,
}

/// The MobilePose training targets of a frame, as its `.npy` files hold them.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameTargets {
    /// `[rows, cols]` of the heatmap and offsets grid, `[shape_rows, shape_cols]` of the shape's.
    pub grid: [usize; 2],
    pub shape_grid: [usize; 2],
    /// rows × cols.
    pub heatmap: Vec<f32>,
    /// rows × cols × [`FrameTargets::OFFSETS`].
    pub offsets: Vec<f32>,
    /// shape_rows × shape_cols × 4.
    pub shape: Vec<f32>,
}

impl FrameTargets {
    /// Offsets per heatmap cell: x and y of the 8 box vertices.
    pub const OFFSETS: usize = NUM_OFFSETS;

    fn of(t: Targets) -> FrameTargets {
        FrameTargets {
            grid: [t.rows, t.cols],
            shape_grid: [t.shape_rows, t.shape_cols],
            heatmap: t.heatmap,
            offsets: t.offsets,
            shape: t.shape,
        }
    }
}

/// A labels file's bytes: the one serialization both the writer and `stream` use.
pub(crate) fn labels_json(labels: &FrameLabels) -> Result<Vec<u8>> {
    serde_json::to_vec_pretty(labels).context("serializing labels")
}

impl Frame {
    /// The frame `generate` would write for these products, as arrays.
    pub(crate) fn produced(sequence: &str, index: usize, products: FrameProducts, render: RenderOutput) -> Result<Frame> {
        let labels = labels_json(&products.labels)?;
        let nocs = render.nocs.chunks_exact(4).flat_map(|c| [c[0].to_f32(), c[1].to_f32(), c[2].to_f32()]).collect();
        Ok(Frame {
            width: render.width,
            height: render.height,
            rgb: products.rgb,
            mask: render.ids,
            nocs,
            depth: render.depth,
            labels,
            targets: products.targets.map(FrameTargets::of),
            sequence: sequence.to_string(),
            index,
        })
    }
}
