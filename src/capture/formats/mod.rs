//! The capture formats `import-capture` reads, each into a [`Capture`]: ARKit-based apps
//! (metric, gravity-aligned, most with LiDAR depth) and `transforms.json` (often COLMAP-made:
//! neither). docs/captures.md says, per format, what is read and where its conventions come from.

pub(crate) mod arkitscenes;
pub(crate) mod record3d;
pub(crate) mod scanner_app;
pub(crate) mod stray;
pub(crate) mod transforms;

use super::Capture;
use anyhow::{bail, Result};
use std::path::Path;

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Format {
    /// 3D Scanner App's "All Data" export.
    Scannerapp,
    /// Record3D's `.r3d`.
    Record3d,
    /// Stray Scanner's export.
    Stray,
    /// Apple's ARKitScenes (raw).
    Arkitscenes,
    /// nerfstudio / instant-ngp `transforms.json`.
    Transforms,
}

impl Format {
    #[cfg(test)]
    pub(crate) const ALL: [Format; 5] = [Format::Scannerapp, Format::Record3d, Format::Stray, Format::Arkitscenes, Format::Transforms];

    /// The name `--format` takes.
    #[cfg(test)]
    pub(crate) fn key(self) -> &'static str {
        match self {
            Format::Scannerapp => "scannerapp",
            Format::Record3d => "record3d",
            Format::Stray => "stray",
            Format::Arkitscenes => "arkitscenes",
            Format::Transforms => "transforms",
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Format::Scannerapp => "3D Scanner App",
            Format::Record3d => "Record3D",
            Format::Stray => "Stray Scanner",
            Format::Arkitscenes => "ARKitScenes",
            Format::Transforms => "transforms.json",
        }
    }
}

/// The format of the capture at `path`, from what it holds.
pub(crate) fn detect(path: &Path) -> Result<Format> {
    if !path.exists() {
        bail!("{}: no such capture (a folder, a .r3d file or a transforms.json)", path.display());
    }
    if path.is_file() {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if name.ends_with(".r3d") {
            return Ok(Format::Record3d);
        }
        if name.ends_with(".json") {
            return Ok(Format::Transforms);
        }
        bail!("{}: a file that is neither a Record3D .r3d nor a transforms.json; pass --format", path.display());
    }
    let has = |name: &str| path.join(name).exists();
    if has("transforms.json") {
        return Ok(Format::Transforms);
    }
    if has("odometry.csv") {
        return Ok(Format::Stray);
    }
    if arkitscenes::frames_dir(path).is_some() {
        return Ok(Format::Arkitscenes);
    }
    let frame_json = std::fs::read_dir(path)?.filter_map(|e| e.ok()).any(|e| {
        let n = e.file_name();
        let n = n.to_string_lossy();
        n.starts_with("frame_") && n.ends_with(".json")
    });
    if frame_json {
        return Ok(Format::Scannerapp);
    }
    bail!(
        "{}: no capture found (looked for frame_NNNNN.json of the 3D Scanner App, odometry.csv of Stray Scanner, lowres_wide.traj of ARKitScenes, transforms.json); pass --format",
        path.display()
    )
}

/// Reads the capture at `path` as `format`.
pub(crate) fn read(format: Format, path: &Path) -> Result<Capture> {
    let capture = match format {
        Format::Scannerapp => scanner_app::read(path)?,
        Format::Record3d => record3d::read(path)?,
        Format::Stray => stray::read(path)?,
        Format::Arkitscenes => arkitscenes::read(path)?,
        Format::Transforms => transforms::read(path)?,
    };
    if capture.frames.iter().all(|f| f.image.is_none()) {
        bail!("{}: no frame with an image", path.display());
    }
    Ok(capture)
}

/// Image extensions a capture's frames may have, in the order an extension-less name is tried.
pub(crate) const IMAGE_EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "exr"];

/// An image's size from its header, the file named in errors.
pub(crate) fn image_size(path: &Path) -> Result<(u32, u32)> {
    use anyhow::Context;
    let (w, h) = image::image_dimensions(path).with_context(|| format!("reading the image {}", path.display()))?;
    if w == 0 || h == 0 {
        bail!("{} has zero size", path.display());
    }
    Ok((w, h))
}

/// Numbers from a JSON array (or an error naming `what`).
pub(crate) fn numbers(v: &serde_json::Value, what: &str) -> Result<Vec<f64>> {
    let Some(a) = v.as_array() else {
        bail!("{what} is not a list of numbers");
    };
    a.iter()
        .flat_map(|x| match x.as_array() {
            Some(row) => row.clone(),
            None => vec![x.clone()],
        })
        .map(|x| x.as_f64().ok_or_else(|| anyhow::anyhow!("{what} holds {x}, not a number")))
        .collect()
}
