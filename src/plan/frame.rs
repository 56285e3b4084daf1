//! One frame's decisions, derived once from the plan: the camera, the objects to draw, the
//! lights, the shadow catcher and the camera effects. The renderer's
//! request, the compositing and the labels all read this one spec.

use super::camera::{draw as draw_camera, CameraDraw};
use super::{FrameRef, Job};
use crate::assets::MaterialJitter;
use crate::conventions::Intrinsics;
use crate::lighting::Lighting;
use crate::lighting::{frame_lights, plane_light, to_render, PreparedEnvironment};
use crate::rng;
use glam::{DMat4, DVec2, DVec3};
use std::sync::Arc;

/// One object of the frame as the renderer draws it.
#[derive(Clone, Debug)]
pub(crate) struct InstanceSpec {
    /// Index into [`Job::meshes`].
    pub mesh: usize,
    pub variant: Option<usize>,
    /// world_from_object: the canonical mesh frame with the instance's uniform scale.
    pub world_from_object: DMat4,
    /// Its value in the mask.
    pub id: u16,
    pub material: MaterialJitter,
}

/// The plane pass: how the objects darken the planes they stand on.
#[derive(Clone, Debug)]
pub(crate) struct CatcherSpec {
    /// 0–1: ambient taken away right at a footprint (0: no contact shadows).
    pub contact_strength: f32,
    /// Contact falloff as a share of each footprint's shorter side.
    pub contact_radius: f32,
    /// Per object: the plane it stands on (world point and unit normal).
    pub support: Vec<(DVec3, DVec3)>,
    /// The planes' ambient and sun luminance (`lighting::plane_light`).
    pub ambient: f32,
    pub sun: f32,
}

/// The camera effects of a frame: what was drawn, and the key of its sensor noise
/// (`rng::pixel_normal`).
#[derive(Clone)]
pub(crate) struct CameraSpec {
    pub draw: CameraDraw,
    pub noise_key: u32,
}

/// Everything decided about one frame before it renders.
#[derive(Clone)]
pub(crate) struct FrameSpec {
    pub frame: FrameRef,
    pub intrinsics: Intrinsics,
    pub world_from_camera: DMat4,
    /// The renderer's lights.
    pub lighting: Lighting,
    pub instances: Vec<InstanceSpec>,
    /// `None`: no plane pass (shadows and contact shadows off).
    pub catcher: Option<CatcherSpec>,
    /// The scene's environment map, if one lights it.
    pub environment: Option<Arc<PreparedEnvironment>>,
    /// The camera effects, when they are on.
    pub camera: Option<CameraSpec>,
}

impl Job {
    /// The spec of one frame.
    pub(crate) fn frame_spec(&self, frame: FrameRef) -> FrameSpec {
        let plan = &self.sequences[frame.sequence];
        let scene = &self.scenes[plan.scene];
        let scene_frame = &scene.frames[frame.scene_frame];
        let cfg = &self.config.lighting;
        let environment = self.environments[plan.scene].clone();
        let lights = frame_lights(&scene_frame.light, cfg, environment.as_deref());
        let lighting = to_render(&lights, cfg);
        let instances = plan
            .objects
            .iter()
            .zip(&plan.materials)
            .map(|(o, m)| InstanceSpec {
                mesh: o.mesh,
                variant: o.variant,
                world_from_object: o.world_from_object_scaled(),
                id: o.id,
                material: *m,
            })
            .collect();
        let catcher = (cfg.shadows.enabled || cfg.contact_shadow.enabled).then(|| {
            let support: Vec<(DVec3, DVec3)> =
                plan.objects.iter().map(|o| (scene.planes[o.plane].world_point(DVec2::ZERO), scene.planes[o.plane].normal())).collect();
            // The planes are horizontal: their ambient and sun terms are the same everywhere.
            let (ambient, sun) = plane_light(&lighting, support.first().map_or(DVec3::Y, |s| s.1));
            CatcherSpec {
                contact_strength: if cfg.contact_shadow.enabled { cfg.contact_shadow.strength as f32 } else { 0.0 },
                contact_radius: cfg.contact_shadow.radius as f32,
                support,
                ambient,
                sun,
            }
        });
        let camera = self.config.camera.enabled.then(|| {
            let mut rng = rng::stream(self.config.seed, &scene.name, plan.sequence, Some(frame.index), "camera");
            let centres: Vec<DVec3> = plan.objects.iter().map(|o| o.world_box.translation).collect();
            // The white balance partly removes a colour temperature's tint (not SH or environment light's).
            let draw = draw_camera(&self.config.camera, scene, frame.scene_frame, &centres, lights.temperature_tint, &mut rng);
            CameraSpec { draw, noise_key: rng::noise_key(rand::Rng::random(&mut rng)) }
        });
        FrameSpec {
            frame,
            intrinsics: scene_frame.intrinsics,
            world_from_camera: scene_frame.world_from_camera,
            lighting,
            instances,
            catcher,
            environment,
            camera,
        }
    }
}
