//! `[camera]`: camera effects matched to each background frame. They change RGB only, never a label.

use super::check::{range, within};
use anyhow::Result;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Master switch: off leaves the rendered objects exactly as shaded.
    pub enabled: bool,
    /// Exposure jitter of the objects, EV range (uniform).
    pub exposure_ev: [f64; 2],
    /// Share of the light's colour cast the camera's white balance removes (uniform range;
    /// for frames lit by a colour temperature, not by SH or an environment).
    pub white_balance: [f64; 2],
    /// Sensor noise on object pixels, as a multiple of the frame's own noise level.
    pub noise: f64,
    /// Exposure time, seconds (uniform range): motion blur from the camera's motion.
    pub shutter_s: [f64; 2],
    /// Gaussian defocus blur of the objects, σ in pixels (uniform range).
    pub defocus_px: [f64; 2],
    /// Encode the RGB JPEG at the background frame's own JPEG quality (estimated from its
    /// quantization table) instead of `output.jpeg_quality`.
    pub match_jpeg: bool,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            enabled: true,
            exposure_ev: [-0.3, 0.3],
            white_balance: [0.5, 0.9],
            noise: 1.0,
            shutter_s: [1.0 / 120.0, 1.0 / 40.0],
            defocus_px: [0.0, 0.8],
            match_jpeg: true,
        }
    }
}

impl CameraConfig {
    pub(super) fn validate(&self) -> Result<()> {
        range("camera.exposure_ev", self.exposure_ev, -4.0, 4.0)?;
        range("camera.white_balance", self.white_balance, 0.0, 1.0)?;
        range("camera.shutter_s", self.shutter_s, 0.0, 0.25)?;
        range("camera.defocus_px", self.defocus_px, 0.0, 8.0)?;
        within("camera.noise", self.noise, 0.0, 10.0)
    }
}
