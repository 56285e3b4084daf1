//! `[render]`: anti-aliasing, the GPU backend, levels of detail and the mesh memory budgets.

use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Colour samples per pixel (1 or 4); labels are always one sample at the pixel centre.
    pub msaa: u32,
    pub backend: BackendChoice,
    /// Level of detail: each object is drawn with the coarsest simplified copy of its mesh
    /// whose geometric error, projected, stays within this many pixels of the full mesh (the
    /// labels' box is the full mesh's either way; masks, NOCS and depth come from what was
    /// drawn). 0 draws every mesh in full.
    pub lod_max_error_px: f32,
    /// Where the frame's RGB is composited (the background shaded, the objects blended with
    /// the camera effects): on the GPU beside the targets, or on the CPU after the readback.
    /// The two differ only in rounding (docs/rendering.md); an adapter that cannot composite
    /// falls back to the CPU. The manifest's `adapter.compositing` says which ran, and why.
    pub compositing: Compositing,
    /// GPU memory (MiB) the uploaded meshes may hold; the least recently drawn are freed past
    /// it. Outputs do not depend on it, so the manifest leaves it out.
    #[serde(skip_serializing)]
    pub mesh_memory_mb: u64,
    /// CPU memory (MiB) the meshes loaded for frames may hold beyond those on the GPU (which
    /// keep theirs); the least recently drawn are freed past it. Outputs do not depend on it.
    #[serde(skip_serializing)]
    pub mesh_cpu_memory_mb: u64,
}

/// `render.lod_max_error_px` by default: a quarter of a pixel, below what the mask's and the
/// coverage's sampling resolve.
pub(crate) const DEFAULT_LOD_MAX_ERROR_PX: f32 = 0.25;
/// Past a few pixels a level of detail would visibly change the shape.
const MAX_LOD_ERROR_PX: f32 = 4.0;

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            msaa: 4,
            backend: BackendChoice::Auto,
            lod_max_error_px: DEFAULT_LOD_MAX_ERROR_PX,
            compositing: Compositing::Auto,
            mesh_memory_mb: 1024,
            mesh_cpu_memory_mb: 256,
        }
    }
}

/// `render.compositing`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Compositing {
    /// On a hardware GPU (as `gpu`); on a software rasterizer (lavapipe, llvmpipe) on the
    /// CPU, where its compute passes cost several times the CPU path's time (docs/speed.md).
    #[default]
    Auto,
    /// On the GPU where the adapter can (`render::passes::composite`), else on the CPU.
    Gpu,
    /// On the CPU (`products::rgb`), the reference the GPU's is measured against.
    Cpu,
}

/// Which GPU backend to open (`render::gpu` maps it to wgpu's).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// Vulkan when an adapter exists, else GL (llvmpipe through EGL), else anything.
    #[default]
    Auto,
    Vulkan,
    Gl,
}

impl RenderConfig {
    pub(super) fn validate(&self) -> Result<()> {
        let lod = self.lod_max_error_px;
        if !(0.0..=MAX_LOD_ERROR_PX).contains(&lod) {
            bail!("render.lod_max_error_px must be between 0 (full meshes) and {MAX_LOD_ERROR_PX} pixels, got {lod}");
        }
        if !matches!(self.msaa, 1 | 4) {
            bail!("render.msaa must be 1 or 4, got {}", self.msaa);
        }
        Ok(())
    }
}
