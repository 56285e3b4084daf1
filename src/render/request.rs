//! The renderer's plain input and output types: what a frame asks for and what it gives
//! back, with the handles of what was uploaded. No GPU types. The frame's lights
//! (`lighting::Lighting`) and each object's material variation (`assets::MaterialJitter`)
//! are made upstream, by the lighting and the plan, in their own types.

use crate::assets::MaterialJitter;
use crate::conventions::Intrinsics;
use crate::lighting::Lighting;
use glam::DMat4;

/// The plane pass's settings for one frame.
#[derive(Clone, Debug)]
pub(crate) struct ShadowCatcher<'a> {
    pub planes: &'a [PlaneHandle],
    /// 0–1: ambient taken away right at a footprint (0: no contact shadows).
    pub contact_strength: f32,
    /// Falloff distance as a share of each footprint's shorter side.
    pub contact_radius: f32,
    /// The plane every object stands on (world point and unit normal), for its footprint.
    pub support: Vec<(glam::DVec3, glam::DVec3)>,
    /// Luminance of the ambient irradiance on the (horizontal) planes, and of the directional
    /// light's irradiance ÷ π there (see `lighting::plane_light`): what a shadow takes away.
    pub ambient: f32,
    pub sun: f32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct PlaneHandle(pub(in crate::render) usize);

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct EnvironmentHandle(pub(in crate::render) usize);

/// A real object of the scene, uploaded to hide what stands behind it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct HoldoutHandle(pub(in crate::render) usize);

/// The mask value the holdouts write; the readback turns it back into background.
pub(crate) const HOLDOUT_ID: u16 = u16::MAX;

/// One object to draw.
#[derive(Clone, Debug)]
pub(crate) struct DrawInstance {
    pub mesh: MeshHandle,
    pub variant: Option<usize>,
    /// world_from_object, the canonical mesh frame with the instance's uniform scale.
    pub world_from_object: DMat4,
    /// Mask value, 1..65535 (65535 is the holdouts').
    pub id: u16,
    pub material: MaterialJitter,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct MeshHandle(pub(in crate::render) usize);

/// A mesh just uploaded: its handle, the GPU memory it holds, and the textures that could
/// not be decoded (their materials draw the base colour).
#[derive(Debug)]
pub(crate) struct MeshUpload {
    pub handle: MeshHandle,
    pub bytes: u64,
    pub warnings: Vec<String>,
}

pub(crate) struct FrameRequest<'a> {
    pub intrinsics: Intrinsics,
    pub world_from_camera: DMat4,
    pub lighting: Lighting,
    pub instances: &'a [DrawInstance],
    pub environment: Option<EnvironmentHandle>,
    /// `None`: no plane pass (the background stays as it is).
    pub shadow_catcher: Option<ShadowCatcher<'a>>,
    /// Level of detail: each object is drawn with its mesh's coarsest simplified copy that
    /// stays within this many pixels of the full mesh on screen (0: always the full mesh).
    pub lod_max_error_px: f32,
    /// The scene's real objects: they hide what is behind them (and are not drawn).
    pub holdouts: &'a [HoldoutHandle],
    /// The background and camera effects, to composite the frame's RGB on the GPU where the
    /// renderer can (`RenderOutput::rgb`); `None`: the caller composites.
    pub composite: Option<CompositeRequest<'a>>,
}

/// What compositing a frame needs beyond what the renderer drew.
pub(crate) struct CompositeRequest<'a> {
    /// The frame's photo, RGB8, row-major, the renderer's size.
    pub background: &'a [u8],
    /// `None`: the plain composite (camera effects off).
    pub effects: Option<FrameEffects>,
}

/// The camera effects drawn for one frame (`products::camera_effects` applies them on the
/// CPU, `passes::composite` on the GPU).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct FrameEffects {
    /// Linear gain per channel (exposure × white balance).
    pub gain: [f32; 3],
    /// Image motion over the exposure, pixels (the blur is a line this long, centred).
    pub motion_px: [f32; 2],
    /// Gaussian defocus σ, pixels.
    pub defocus_sigma: f32,
    /// Noise σ on object pixels, 8-bit sRGB units.
    pub noise_sigma: f32,
    /// The frame's key into the per-pixel noise (`rng::pixel_normal`).
    pub noise_key: u32,
}

impl FrameEffects {
    pub(crate) const NONE: FrameEffects =
        FrameEffects { gain: [1.0; 3], motion_px: [0.0; 2], defocus_sigma: 0.0, noise_sigma: 0.0, noise_key: 0 };

    /// How far the blurs can spread an object's colour, pixels: the layer's margin.
    pub(crate) fn reach(&self) -> u32 {
        let m = self.motion_px;
        (3.0 * self.defocus_sigma + 0.5 * (m[0].abs().max(m[1].abs())) + 2.0).ceil() as u32
    }
}

/// One drawn instance, by its mask id.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct RenderedObject {
    pub id: u16,
    /// Triangles drawn for it: its mesh at the level of detail the frame chose.
    pub triangles: u32,
    /// Pixels it covers in the image when drawn alone; `None` where no other object can
    /// hide it, so that it equals its visible mask pixels.
    pub solo_pixels: Option<u32>,
    /// Bounds [u0, v0, u1, v1] of its projected mesh, not clipped to the image; `None` where
    /// some of the mesh lies behind the near plane.
    pub mesh_bounds: Option<[f64; 4]>,
}

/// Everything one frame produces, row-major, top row first.
pub(crate) struct RenderOutput {
    pub width: u32,
    pub height: u32,
    /// Shaded colour at each pixel centre an object covers (sRGB RGBA, alpha 255 there, 0 elsewhere).
    pub color: Vec<u8>,
    /// Share of the pixel the objects cover (MSAA samples), 0–255.
    pub coverage: Vec<u8>,
    pub ids: Vec<u16>,
    /// NOCS as half floats, RGBA (A = 1 where covered).
    pub nocs: Vec<half::f16>,
    /// −Z in metres, 0 where nothing was rendered.
    pub depth: Vec<f32>,
    /// How much darker the background looks there (255 = untouched), from the plane pass;
    /// `None` when it did not run. `color`, `coverage` and `shade` are empty when the
    /// renderer composited the frame (`rgb`).
    pub shade: Option<Vec<u8>>,
    /// The frame's RGB8, composited on the GPU (`FrameRequest::composite`).
    pub rgb: Option<Vec<u8>>,
    /// What was found about each drawn instance, by its id.
    pub objects: Vec<RenderedObject>,
    /// Time the caller spent on this frame's GPU work: recording and submitting it, then
    /// waiting for it (the render stage; the GPU may work on it while the caller does other things).
    pub gpu_ms: f64,
    /// Time to copy the mapped targets out (readback stage).
    pub readback_ms: f64,
    /// GPU time of each of [`crate::render::Pass::ALL`], where the adapter writes
    /// timestamps between passes.
    pub pass_ms: Option<Vec<f64>>,
}
