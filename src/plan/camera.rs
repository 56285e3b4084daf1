//! The camera effects of one frame, drawn from its own random stream: exposure and white
//! balance, the motion blur of the camera's own motion over the exposure time, defocus, and
//! the noise multiple. What they do to the pixels is `products::camera_effects`.

use crate::config::CameraConfig;
use crate::scene::Scene;
use glam::{DVec2, DVec3};
use rand::Rng;

/// A frame's drawn camera effects; the noise level itself is the background photo's own
/// (measured when it is decoded), times `noise`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CameraDraw {
    /// Linear gain per channel (exposure × white balance).
    pub gain: [f32; 3],
    /// Image motion over the exposure, pixels (the blur is a line this long, centred).
    pub motion_px: [f32; 2],
    /// Gaussian defocus σ, pixels.
    pub defocus_sigma: f32,
    /// Sensor noise on object pixels as a multiple of the frame's own noise level.
    pub noise: f32,
}

/// Draws one frame's effects. `light_tint`: the colour the frame's lights were tinted with
/// (a colour temperature), which the camera's white balance partly removes; `None` when
/// the lights came from SH or an environment, already in the camera's colours.
pub(crate) fn draw(
    cfg: &CameraConfig,
    scene: &Scene,
    scene_frame: usize,
    object_centres: &[DVec3],
    light_tint: Option<DVec3>,
    rng: &mut impl Rng,
) -> CameraDraw {
    let ev = crate::rng::in_range(rng, cfg.exposure_ev);
    let adapt = crate::rng::in_range(rng, cfg.white_balance);
    let shutter = crate::rng::in_range(rng, cfg.shutter_s);
    let defocus = crate::rng::in_range(rng, cfg.defocus_px);
    let exposure = 2f64.powf(ev);
    let wb = match light_tint {
        Some(t) => {
            let g = DVec3::new(t.x.max(1e-3).powf(-adapt), t.y.max(1e-3).powf(-adapt), t.z.max(1e-3).powf(-adapt));
            // Keep a white surface's brightness: only the colour cast changes.
            let lum = |c: DVec3| c.dot(crate::lighting::sh::LUMINANCE);
            g * (lum(t) / lum(g * t)).max(1e-6)
        }
        None => DVec3::ONE,
    };
    let gain = (wb * exposure).as_vec3().to_array();
    CameraDraw {
        gain,
        motion_px: motion(scene, scene_frame, object_centres, shutter).as_vec2().to_array(),
        defocus_sigma: defocus as f32,
        noise: cfg.noise as f32,
    }
}

/// Image motion of the objects over `shutter` seconds, from the camera poses of the
/// neighbouring scene frames (central difference), mean over the objects.
pub(crate) fn motion(scene: &Scene, f: usize, centres: &[DVec3], shutter: f64) -> DVec2 {
    let n = scene.frames.len();
    if n < 2 || centres.is_empty() || shutter <= 0.0 {
        return DVec2::ZERO;
    }
    let (a, b) = (f.saturating_sub(1), (f + 1).min(n - 1));
    let dt = scene.frames[b].timestamp - scene.frames[a].timestamp;
    if dt <= 0.0 {
        return DVec2::ZERO;
    }
    let project = |i: usize, p: DVec3| {
        let fr = &scene.frames[i];
        fr.intrinsics.project(fr.world_from_camera.inverse().transform_point3(p))
    };
    let mut sum = DVec2::ZERO;
    let mut count = 0;
    for &c in centres {
        if let (Some(pa), Some(pb)) = (project(a, c), project(b, c)) {
            sum += (pb - pa) / dt * shutter;
            count += 1;
        }
    }
    if count == 0 {
        return DVec2::ZERO;
    }
    let v = sum / count as f64;
    // A blur longer than this is a tracking glitch, not a frame a user would keep.
    v.clamp_length_max(40.0)
}
