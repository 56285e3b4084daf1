//! Per-frame products: from a frame's spec, its background photo and what the renderer
//! drew, the RGB image (the objects' shadows on the background, the objects composited with
//! the camera effects), the labels and the training targets. One step, [`produce`], used
//! alike by `generate`, `preview` and `bench`. Only RGB depends on realism: labels, masks,
//! NOCS and depth are the renderer's, exact.

pub(crate) mod background;
pub(crate) mod camera_effects;
mod context;
pub(crate) mod labels;
pub(crate) mod mobilepose;
mod rgb;

use crate::plan::FrameSpec;
use crate::render::RenderOutput;
use anyhow::Result;
use background::Background;
pub(crate) use context::FrameContext;
use labels::{frame_labels, FrameLabels};

/// Everything a frame writes besides the renderer's own mask, NOCS and depth.
pub(crate) struct FrameProducts {
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
    /// Encode at this JPEG quality (the background's own) instead of the config's.
    pub jpeg_quality: Option<u8>,
    pub labels: FrameLabels,
    pub targets: Option<mobilepose::Targets>,
}

/// The frame's RGB (taken from `render` where the GPU composited it), labels (naming
/// `image_file`) and targets.
pub(crate) fn produce(
    ctx: &FrameContext,
    spec: FrameSpec,
    background: Background,
    render: &mut RenderOutput,
    image_file: String,
) -> Result<FrameProducts> {
    let labels = frame_labels(ctx, &spec, render, image_file);
    let (rgb, jpeg_quality) = rgb::compose(ctx, spec, background, render);
    let targets = match ctx.targets {
        None => None,
        Some(cfg) => {
            let nocs: Vec<[f32; 3]> = render.nocs.chunks_exact(4).map(|c| [c[0].to_f32(), c[1].to_f32(), c[2].to_f32()]).collect();
            Some(mobilepose::targets(&labels.objects, render.width, render.height, &render.ids, &nocs, cfg)?)
        }
    };
    Ok(FrameProducts { rgb, jpeg_quality, labels, targets })
}
