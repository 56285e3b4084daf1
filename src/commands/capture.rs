//! `arsynth import-capture PATH --out scenes/NAME`: a capture recorded with a phone app as a
//! native scene (`capture/`), with a summary of what was found and dropped and a picture of it.

use super::choices::FormatChoice;
use crate::capture::{self, ImportOptions};
use crate::words::plural;
use anyhow::Result;
use std::path::PathBuf;

/// `arsynth import-capture`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct ImportCaptureOptions {
    /// The capture: a 3D Scanner App "All Data" folder, a Record3D .r3d, a Stray Scanner folder, an ARKitScenes folder, or a transforms.json (or its folder).
    pub path: PathBuf,
    /// Scene folder to write (scene.json, frames/, NAME.import.png).
    #[arg(long)]
    pub out: PathBuf,
    /// The capture's format [default: detected from what it holds].
    #[arg(long, default_value = "auto")]
    pub format: FormatChoice,
    /// Keep every N-th frame with an image.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Resample the frames to WIDTHxHEIGHT (e.g. 640x480), the intrinsics scaled exactly [default: the capture's size].
    #[arg(long, value_parser = super::make_assets::parse_size)]
    pub size: Option<(u32, u32)>,
    /// Metres per unit of a non-metric capture (COLMAP): sets its scale.
    #[arg(long)]
    pub metres_per_unit: Option<f64>,
    /// The cameras' median height above the surface they look at, metres: sets the scale of a non-metric capture.
    #[arg(long)]
    pub camera_height: Option<f64>,
    /// Scene name [default: the output folder's name].
    #[arg(long)]
    pub name: Option<String>,
    /// Replace a scene folder that exists.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bars.
    #[arg(long)]
    pub quiet: bool,
}

/// The whole command: the import, its summary.
pub fn command(opts: &ImportCaptureOptions) -> Result<String> {
    let format = opts.format.format();
    let r = capture::import(&ImportOptions {
        path: opts.path.clone(),
        out: opts.out.clone(),
        format,
        every: opts.every,
        size: opts.size,
        metres_per_unit: opts.metres_per_unit,
        camera_height: opts.camera_height,
        name: opts.name.clone(),
        overwrite: opts.overwrite,
        progress: !opts.quiet,
    })?;
    let mut text = format!(
        "imported {} capture {}: {} of {} frames with images, {}×{}, into {}\nworld: {}\nlight: ambient {:.0}–{:.0} lm, {:.0}–{:.0} K (estimated from the frames)\n{}:",
        r.format.name(),
        opts.path.display(),
        r.frames,
        r.frames_in_capture,
        r.size.0,
        r.size.1,
        r.out.display(),
        r.world,
        r.intensity.0,
        r.intensity.1,
        r.temperature.0,
        r.temperature.1,
        plural(r.planes.len(), "plane")
    );
    for p in &r.planes {
        text += &format!(
            "\n  {}: y = {:.3} m, {:.2} m² of free surface, {} (where real objects stand), its points {:.1}° off level",
            p.id,
            p.height,
            p.area,
            plural(p.holes.len(), "hole"),
            p.tilt_deg
        );
    }
    if !r.dropped.is_empty() {
        text += "\ndropped or ignored:";
        for d in &r.dropped {
            text += &format!("\n  {d}");
        }
    }
    text += &format!("\npicture: {}", r.picture.display());
    Ok(text)
}
