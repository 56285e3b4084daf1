//! The frame's RGB: the background darkened by the shadow catcher, the objects composited
//! over it, with the camera effects when they are on.

use super::background::Background;
use super::camera_effects::{self, FrameEffects};
use super::FrameContext;
use crate::color::{composite_covered, darken};
use crate::plan::FrameSpec;
use crate::render::RenderOutput;

/// The RGB bytes, and the JPEG quality to encode them with when it must match the background's.
pub(super) fn compose(ctx: &FrameContext, spec: FrameSpec, background: Background, render: &mut RenderOutput) -> (Vec<u8>, Option<u8>) {
    let (w, h) = (render.width, render.height);
    let noise_sigma = background.noise_sigma;
    let jpeg = background.jpeg_quality;
    // The objects get the frame's own compression.
    let quality = jpeg.filter(|_| spec.camera.is_some() && ctx.camera.match_jpeg).map(|q| q.clamp(30, 100));
    if let Some(rgb) = render.rgb.take() {
        // Composited on the GPU (`render::passes::composite`), the same steps as below.
        return (rgb, quality);
    }
    let mut bg = background.image.into_raw();
    if let Some(shade) = &render.shade {
        darken(&mut bg, shade);
    }
    let Some(camera) = spec.camera else {
        let mut rgb = vec![0u8; (w * h * 3) as usize];
        composite_covered(&render.color, &render.coverage, w as usize, &bg, &mut rgb);
        return (rgb, None);
    };
    let fx = FrameEffects::of(&camera.draw, noise_sigma, camera.noise_key);
    let rgb = camera_effects::composite(&render.color, &render.coverage, w as usize, bg, &fx);
    (rgb, quality)
}
