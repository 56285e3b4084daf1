//! The plan: everything decided before the first frame renders. A [`Job`] holds the
//! validated inputs and one [`SequencePlan`] per sequence (its frames, its objects' poses
//! and materials); [`Job::frame_spec`] derives each frame's decisions from them, once.
//! Every random choice draws from a stream keyed by (seed, scene, sequence, frame, purpose),
//! so no choice depends on the order frames are made in.

pub(crate) mod camera;
pub(crate) mod frame;
pub(crate) mod load;
pub(crate) mod placement;

use crate::assets::catalog::{Catalog, MeshSummary};
use crate::assets::MaterialJitter;
use crate::config::{Config, MaterialConfig};
use crate::io::layout::sequence_name;
use crate::lighting::PreparedEnvironment;
use crate::rng;
use crate::scene::Scene;
use anyhow::Result;
pub(crate) use frame::FrameSpec;
use placement::{place, PlacedObject, PlacementRequest};
use rand::Rng;
use std::sync::Arc;
use std::time::Instant;

/// Everything validated and decided before the first frame renders.
pub(crate) struct Job {
    pub config: Config,
    pub scenes: Vec<Scene>,
    pub catalog: Catalog,
    /// The planned sequences (all of the dataset's, or one shard's), in unit order.
    pub sequences: Vec<SequencePlan>,
    /// Per scene: its environment map (the config's wins over the scene's), if any.
    pub environments: Vec<Option<Arc<PreparedEnvironment>>>,
    /// Warnings of loading the inputs; each sequence has its own placement warnings.
    pub warnings: Vec<String>,
    /// Warnings of loading the environment maps.
    pub environment_warnings: Vec<String>,
    pub placement_ms: f64,
}

/// One unit of work, a sequence: scene `scene`'s sequence number `sequence`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct UnitRef {
    pub scene: usize,
    pub sequence: usize,
}

/// The dataset's units in order: every scene's sequences, scene by scene. A unit's files
/// depend only on the config, the seed and the unit.
pub(crate) fn units(config: &Config, scenes: &[Scene]) -> Vec<UnitRef> {
    (0..scenes.len()).flat_map(|scene| (0..config.sequences.per_scene).map(move |sequence| UnitRef { scene, sequence })).collect()
}

pub(crate) struct SequencePlan {
    /// Its unit index in the dataset.
    pub unit: usize,
    pub scene: usize,
    /// Index of the sequence within its scene (the rng streams' key).
    pub sequence: usize,
    pub name: String,
    /// Scene frame of each of its frames.
    pub frames: Vec<usize>,
    pub objects: Vec<PlacedObject>,
    /// Per object: its material variation (constant through the sequence).
    pub materials: Vec<MaterialJitter>,
    /// What placing its objects had to say (objects that did not fit).
    pub warnings: Vec<String>,
    /// The camera distances its objects were placed within (`placement.camera_distance_m`,
    /// or where that is left out, the range near its camera path).
    pub camera_distance_m: [f64; 2],
}

/// One frame of the job: its sequence (index into [`Job::sequences`]), its index within the
/// sequence and the scene frame it is rendered over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct FrameRef {
    pub sequence: usize,
    pub index: usize,
    pub scene_frame: usize,
}

impl Job {
    /// Every frame, sequence by sequence, in order.
    pub(crate) fn frames(&self) -> Vec<FrameRef> {
        self.sequences
            .iter()
            .enumerate()
            .flat_map(|(sequence, p)| {
                p.frames.iter().enumerate().map(move |(index, &scene_frame)| FrameRef { sequence, index, scene_frame })
            })
            .collect()
    }

    pub(crate) fn frame_count(&self) -> usize {
        self.sequences.iter().map(|p| p.frames.len()).sum()
    }

    /// The scene a sequence is rendered over.
    pub(crate) fn scene_of(&self, sequence: &SequencePlan) -> &Scene {
        &self.scenes[sequence.scene]
    }
}

/// Chooses the frames and places the objects of every sequence.
pub(crate) fn plan(config: Config, scenes: Vec<Scene>, catalog: Catalog, warnings: Vec<String>) -> Result<Job> {
    let all: Vec<usize> = (0..units(&config, &scenes).len()).collect();
    plan_units(config, scenes, catalog, warnings, &all)
}

/// Chooses the frames and places the objects of the sequences `selected` (unit indices, in
/// order), as [`plan`] would have for them.
pub(crate) fn plan_units(config: Config, scenes: Vec<Scene>, catalog: Catalog, warnings: Vec<String>, selected: &[usize]) -> Result<Job> {
    let t0 = Instant::now();
    let all = units(&config, &scenes);
    let mut sequences = Vec::new();
    for &unit in selected {
        let u = all[unit];
        sequences.push(plan_sequence(&config, (u, unit), &scenes[u.scene], &catalog.meshes)?);
    }
    let mut environment_warnings = Vec::new();
    let environments = load::environments(&config, &scenes, &mut environment_warnings)?;
    let placement_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(Job { config, scenes, catalog, sequences, environments, warnings, environment_warnings, placement_ms })
}

/// The scene frames sequence `s` of `scene` renders: a run of its (strided) frames.
pub(crate) fn sequence_frames(config: &Config, scene: &Scene, s: usize) -> Vec<usize> {
    let strided: Vec<usize> = (0..scene.frames.len()).step_by(config.sequences.stride).collect();
    let mut frame_rng = rng::stream(config.seed, &scene.name, s, None, "frames");
    let n = config.sequences.frames;
    if n == 0 || n >= strided.len() {
        strided
    } else {
        let start = frame_rng.random_range(0..=strided.len() - n);
        strided[start..start + n].to_vec()
    }
}

/// A sequence (`u`, unit `unit`): its frames, the objects placed on its scene's planes,
/// their materials.
fn plan_sequence(config: &Config, (u, unit): (UnitRef, usize), scene: &Scene, meshes: &[MeshSummary]) -> Result<SequencePlan> {
    let (si, s) = (u.scene, u.sequence);
    let name = sequence_name(s);
    let frames = sequence_frames(config, scene, s);
    let mut place_rng = rng::stream(config.seed, &scene.name, s, None, "placement");
    let [lo, hi] = config.sequences.objects;
    let count = place_rng.random_range(lo..=hi);
    let weights: Vec<f64> = meshes.iter().map(|m| m.weight).collect();
    // The nearest distance range in which any object fits.
    let mut ranges = placement::distance_ranges(&config.placement, scene, &frames).into_iter().peekable();
    let (objects, placement, warnings) = loop {
        let placement = ranges.next().expect("at least one range");
        let request = PlacementRequest { scene, frames: &frames, meshes, weights: &weights, count, config: &placement };
        let mut warnings = Vec::new();
        match place(&request, &mut place_rng, &mut warnings) {
            Ok(objects) => break (objects, placement, warnings),
            Err(_) if ranges.peek().is_some() => continue,
            Err(e) => return Err(e.context(format!("placing objects for {}/{name}", scene.name))),
        }
    };
    let mut material_rng = rng::stream(config.seed, &scene.name, s, None, "materials");
    // The second shoe of a pair has the first one's (one pair of shoes).
    let mut materials: Vec<MaterialJitter> = Vec::with_capacity(objects.len());
    for o in &objects {
        let partner = o.pair.filter(|&p| p < o.id).map(|p| materials[usize::from(p) - 1]);
        materials.push(partner.unwrap_or_else(|| material_jitter(&config.materials, &mut material_rng)));
    }
    let camera_distance_m = placement.distance();
    Ok(SequencePlan { unit, scene: si, sequence: s, name, frames, objects, materials, warnings, camera_distance_m })
}

fn material_jitter(cfg: &MaterialConfig, rng: &mut impl Rng) -> MaterialJitter {
    let mut pick = |r: [f64; 2]| rng::in_range(rng, r) as f32;
    let t = cfg.tint;
    let tint = [pick([1.0 - t, 1.0 + t]), pick([1.0 - t, 1.0 + t]), pick([1.0 - t, 1.0 + t])];
    MaterialJitter { tint, roughness: pick(cfg.roughness_scale), specular: pick(cfg.specular_scale) }
}
