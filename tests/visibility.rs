//! Visibility with a planted occlusion: one shoe placed right in front of another along the
//! camera's view must leave the far one partly hidden (visibility < 1) and the near one whole.

use arsynth::config::Config;
use arsynth::gpu_job::PreparedRenderer;
use arsynth::plan::placement::{lying_box, Lying, PlacedObject};
use arsynth::plan::{load, FrameRef, Job, SequencePlan};
use arsynth::products::labels::frame_labels;
use arsynth::products::FrameContext;
use arsynth::render::GpuContext;
use glam::{DVec2, DVec3};

#[test]
fn an_occluded_object_has_visibility_below_one() {
    let config = Config::bundled();
    let load::Inputs { scenes, meshes, .. } = load::inputs(&config).unwrap();
    let scene = &scenes[0];
    let plane = &scene.planes[0];
    let frame = &scene.frames[0];
    let eye = frame.world_from_camera.transform_point3(DVec3::ZERO);
    let centre_ray =
        frame.world_from_camera.transform_vector3(frame.intrinsics.ray(DVec2::new(scene.width as f64 / 2.0, scene.height as f64 / 2.0)));
    let far_xz = plane.intersect_ray(eye, centre_ray).expect("the camera sees the floor");
    let plane_from_world = plane.world_from_plane.inverse();
    let eye_xz = plane_from_world.transform_point3(eye);
    let away = (far_xz - DVec2::new(eye_xz.x, eye_xz.z)).normalize();
    let near_xz = far_xz - away * 0.12;
    // The near shoe stands on a raised stand (a copy of the floor 6 cm up), so that it hides
    // the lower part of the far one whatever the camera's elevation.
    let mut stand = plane.clone();
    stand.world_from_plane = glam::DMat4::from_translation(DVec3::new(0.0, 0.06, 0.0)) * plane.world_from_plane;
    // Broadside to the camera: the shoe's +z across the view direction.
    let yaw = (-away.y).atan2(away.x);
    let size = meshes[0].box_size;
    let object = |id: u16, xz: DVec2, on: &arsynth::scene::Plane| PlacedObject {
        id,
        mesh: 0,
        variant: None,
        plane: 0,
        scale: 1.0,
        lying: Lying::Upright,
        yaw,
        plane_xz: xz,
        world_box: lying_box(on, xz, yaw, size, &Lying::Upright),
    };
    let objects = vec![object(1, near_xz, &stand), object(2, far_xz, plane)];
    let materials = vec![Default::default(); objects.len()];
    let plan =
        SequencePlan { unit: 0, scene: 0, sequence: 0, name: "occlusion".into(), frames: vec![0], objects, materials, warnings: vec![] };
    let job = Job {
        config: config.clone(),
        scenes: scenes.clone(),
        meshes: meshes.clone(),
        sequences: vec![plan],
        environments: vec![None],
        warnings: vec![],
        environment_warnings: vec![],
        placement_ms: 0.0,
    };
    let ctx = GpuContext::new(config.render.backend).unwrap();
    let mut renderer = PreparedRenderer::new(ctx, &job, scene.width, scene.height).unwrap();
    let frame = FrameRef { sequence: 0, index: 0, scene_frame: 0 };
    let spec = job.frame_spec(frame);
    let out = renderer.render(&job, &spec).unwrap();
    let labels = frame_labels(&FrameContext::of(&job, frame), &spec, &out, String::new());
    assert_eq!(labels.objects.len(), 2);
    let near = &labels.objects[0];
    let far = &labels.objects[1];
    assert_eq!(near.visibility, 1.0, "nothing stands in front of the near shoe");
    assert!(far.visibility < 0.95 && far.visibility > 0.05, "far shoe visibility {}", far.visibility);
    // The denominator is the far shoe's own unoccluded coverage: more than what is visible.
    let solo = |id: u16| out.objects.iter().find(|o| o.id == id).unwrap().solo_pixels;
    assert!(solo(2).unwrap() > far.pixels);
    assert_eq!(solo(1), Some(near.pixels));
}
