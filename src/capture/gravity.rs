//! Up and scale. ARKit-based captures are metric with world +y against gravity: both kept.
//! A COLMAP-made `transforms.json` has neither: up is the normal of the dominant plane under
//! the cameras (the floor or table they look down at, in the capture's point cloud or points
//! triangulated from its images), and the scale must come from the user, as metres per unit
//! (`--metres-per-unit`) or as the cameras' median height above that plane
//! (`--camera-height`). ARKitScenes is metric, but its world's up axis is found the same way
//! and snapped to the nearest world axis.

use super::{planes, Capture, Format, ImportOptions};
use anyhow::{bail, Result};
use glam::{DMat3, DVec3};

/// Brings `capture` into a metric, +y up world; how up and scale were found.
pub(crate) fn settle(capture: &mut Capture, opts: &ImportOptions) -> Result<String> {
    if capture.arkit_world {
        if opts.metres_per_unit.is_some() || opts.camera_height.is_some() {
            capture.notes.push(format!("--metres-per-unit / --camera-height ignored: a {} capture is metric", capture.format.name()));
        }
        return Ok("ARKit's world, kept: metres, +y against gravity".into());
    }
    let metric = capture.format == Format::Arkitscenes;
    if !metric && opts.metres_per_unit.is_none() && opts.camera_height.is_none() {
        bail!(
            "a {} capture's poses are neither metric nor gravity-aligned (COLMAP's are not): up comes from the plane under the cameras, but the scale must come from you: pass --camera-height H (the cameras' median height above that surface, metres) or --metres-per-unit X",
            capture.format.name()
        );
    }
    let points = match &capture.points {
        Some(p) => p.clone(),
        // Metric depth (ARKitScenes) gives the surfaces densely; every 8th point is plenty.
        None if metric && capture.frames.iter().any(|f| f.depth.is_some()) => {
            planes::cloud::depth_points(capture, opts.progress, &mut Vec::new())?.into_iter().step_by(8).map(|(p, _)| p).collect()
        }
        None => {
            let t = planes::sparse::triangulate(capture, opts.progress)?;
            capture.notes.push(format!("no depth: up and the planes from {} points triangulated between the frames", t.points.len()));
            capture.seen_from = Some(t.seen_from);
            t.points
        }
    };
    let cameras: Vec<DVec3> = capture.frames.iter().map(|f| f.world_from_camera.w_axis.truncate()).collect();
    // Which way is up, roughly: a phone is held image-up and looks level or down, so up lies
    // within 45° of its image's up plus its backward axis (y + z of its camera) however it
    // is pitched; the plane's normal must agree with their mean.
    let ups: Vec<DVec3> = capture.frames.iter().map(|f| f.world_from_camera.transform_vector3(DVec3::Y + DVec3::Z).normalize()).collect();
    // How far the points are from the cameras sets the inlier distance (the units are any).
    let few_cameras: Vec<DVec3> = cameras.iter().step_by((cameras.len() / 100).max(1)).copied().collect();
    let nearest = |p: &DVec3| few_cameras.iter().map(|c| (*p - *c).length()).fold(f64::INFINITY, f64::min);
    let reach = median(points.iter().step_by((points.len() / 2000).max(1)).map(nearest).collect());
    let tolerance = 0.01 * reach.max(1e-9);
    let Some((mut up, origin)) = planes::dominant_plane(&points, &cameras, &ups, tolerance) else {
        bail!("no plane under the cameras in the capture's {} points: up cannot be found", points.len());
    };
    if metric {
        up = snap_to_axis(up);
    }
    let height = median(cameras.iter().map(|c| (*c - origin).dot(up)).collect());
    if height.is_nan() || height <= 0.0 {
        bail!("the cameras are not above the plane found (median height {height}): up cannot be found");
    }
    let scale = match (opts.metres_per_unit, opts.camera_height) {
        _ if metric => 1.0,
        (Some(m), _) => m,
        (_, Some(h)) => h / height,
        _ => unreachable!("refused above"),
    };
    let rotation = DMat3::from_quat(glam::DQuat::from_rotation_arc(up, DVec3::Y));
    capture.points = Some(points);
    capture.transform(rotation, scale, origin);
    capture.arkit_world = true;
    Ok(format!(
        "up from the dominant plane under the cameras; scale {scale:.5} m per unit ({}); cameras {:.3} m above it (median)",
        match (metric, opts.metres_per_unit) {
            (true, _) => "metric capture".to_string(),
            (_, Some(_)) => "--metres-per-unit".to_string(),
            _ => "--camera-height".to_string(),
        },
        height * scale
    ))
}

/// The world axis nearest `v` (within 10°), else `v`.
fn snap_to_axis(v: DVec3) -> DVec3 {
    let axes = [DVec3::X, DVec3::NEG_X, DVec3::Y, DVec3::NEG_Y, DVec3::Z, DVec3::NEG_Z];
    let best = axes.into_iter().max_by(|a, b| a.dot(v).total_cmp(&b.dot(v))).expect("six axes");
    if best.dot(v) > 10f64.to_radians().cos() {
        best
    } else {
        v
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}
