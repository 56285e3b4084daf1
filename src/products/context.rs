//! What producing a frame reads besides its spec: its scene, its sequence's objects, the
//! meshes and the products' settings.

use crate::assets::catalog::MeshSummary;
use crate::config::{CameraConfig, MobilePoseTargetConfig, TargetsKind};
use crate::plan::{FrameRef, Job, SequencePlan};
use crate::scene::Scene;
/// A frame's scene, sequence, meshes and settings, borrowed from its job.
#[derive(Clone, Copy)]
pub(crate) struct FrameContext<'a> {
    pub scene: &'a Scene,
    pub sequence: &'a SequencePlan,
    pub meshes: &'a [MeshSummary],
    pub camera: &'a CameraConfig,
    /// MobilePose targets' settings, when they are written.
    pub targets: Option<&'a MobilePoseTargetConfig>,
}

impl<'a> FrameContext<'a> {
    pub(crate) fn of(job: &'a Job, frame: FrameRef) -> FrameContext<'a> {
        let sequence = &job.sequences[frame.sequence];
        let output = &job.config.output;
        FrameContext {
            scene: job.scene_of(sequence),
            sequence,
            meshes: &job.catalog.meshes,
            camera: &job.config.camera,
            targets: (output.targets == TargetsKind::Mobilepose).then_some(&output.mobilepose),
        }
    }
}
