//! `manifest.json`: what made the dataset (resolved config, seed, tool version, adapter),
//! what it holds (counts, scenes, meshes, sequences) and whose data it derives from
//! (attributions). It is assembled from the journals once every unit is done (by `merge`, or
//! at the end of a one-process run), and written last: a dataset without one did not finish.
//! The journals carry what it needs: [`RunInputs`] in each header, a [`SequenceUnit`] per line.

use crate::assets::catalog::MeshSummary;
use crate::assets::CanonicalFrame;
use crate::config::Config;
use crate::conventions::mat3_to_rows;
use crate::plan::{Job, SequencePlan};
use crate::render::AdapterReport;
use crate::scene::Scene;
use serde::{Deserialize, Serialize};

#[derive(Serialize, Deserialize)]
pub(crate) struct Manifest {
    /// The dataset format (`io::layout::DATASET_FORMAT_VERSION`); readers refuse another.
    pub format_version: u32,
    pub tool: String,
    pub version: String,
    /// The folder every input path in the manifest (scenes, meshes, environment maps, in the
    /// config too, and in warnings) is relative to: the only absolute path a dataset records.
    pub input_root: String,
    pub seed: u64,
    pub config: Config,
    pub adapter: AdapterReport,
    pub counts: Counts,
    pub scenes: Vec<SceneInfo>,
    pub meshes: Vec<MeshInfo>,
    pub sequences: Vec<SequenceInfo>,
    /// Licences and credits of third-party data this dataset derives from.
    pub attributions: Vec<String>,
    pub warnings: Vec<String>,
    /// What the Objectron export wrote (`output.objectron.export`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub objectron: Option<ObjectronSummary>,
    /// What the WebDataset export wrote (`output.webdataset`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub webdataset: Option<WebDatasetSummary>,
    /// What the BOP export wrote (`output.bop`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bop: Option<BopSummary>,
}

/// What the BOP export wrote: scenes (one per sequence), images, ground-truth instances, the
/// models (relative to the dataset), depth pixels too far for its 16 bits (written as 0), mask
/// pixels the silhouettes drawn alone lacked (0 when the adapter is the one that drew the
/// frames; a few along edges from another), and the adapter that drew the silhouettes.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(crate) struct BopSummary {
    pub scenes: usize,
    pub images: usize,
    pub instances: usize,
    pub models: Vec<String>,
    pub depth_beyond_range: u64,
    pub silhouette_pixels_added: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapter: Option<AdapterReport>,
    /// What a BOP reader may trip on (PNG frames, image sizes that differ between scenes), and
    /// textures the models' colours had to do without.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// What the WebDataset export wrote: samples (frames) and shards (relative to the dataset).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(crate) struct WebDatasetSummary {
    pub samples: usize,
    pub shards: Vec<String>,
}

/// What the Objectron export wrote (paths relative to the dataset).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(crate) struct ObjectronSummary {
    pub sequences: usize,
    pub frames: usize,
    pub annotations: Vec<String>,
    pub tfrecords: Vec<String>,
    /// SequenceExample shards, when asked for.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sequence_records: Vec<String>,
}

#[derive(Serialize, Deserialize, Default, Clone, Copy)]
pub(crate) struct Counts {
    pub sequences: usize,
    pub frames: usize,
    /// Labelled object instances over all frames.
    pub objects: usize,
    /// Distinct placed objects over all sequences.
    pub placed_objects: usize,
    /// Meshes the config names (folders and globs expanded); `meshes` lists those used.
    pub catalog_meshes: usize,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct SceneInfo {
    pub name: String,
    pub path: String,
    pub frames: usize,
    pub width: u32,
    pub height: u32,
    pub source: String,
    /// The environment map that lit it (the config's or the scene's), if any.
    pub environment: Option<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct MeshInfo {
    pub id: String,
    pub path: String,
    pub category: String,
    pub triangles: usize,
    pub variants: Vec<String>,
    pub box_size: [f64; 3],
    pub canonical_frame: CanonicalFrame,
    pub winding: String,
    pub warnings: Vec<String>,
    /// Which foot it is for, where said.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub foot: Option<crate::config::Foot>,
    /// The mirror image of the mesh at `path` (the other shoe of a pair).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct SequenceInfo {
    pub scene: String,
    pub sequence: String,
    pub frames: usize,
    /// Scene frame indices used, in order.
    pub scene_frames: Vec<usize>,
    pub objects: Vec<PlacedInfo>,
    /// The camera distances its objects were placed within (`SequencePlan::camera_distance_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_distance_m: Option<[f64; 2]>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct PlacedInfo {
    pub id: u16,
    pub mesh: String,
    pub variant: Option<String>,
    pub world_rotation: [[f64; 3]; 3],
    pub world_translation: [f64; 3],
    pub scale: [f64; 3],
    /// Its material variation (base-colour tint, roughness and specular multipliers).
    pub material: crate::assets::MaterialJitter,
    /// The id of the other shoe of its pair.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pair: Option<u16>,
}

/// How a Synthetic-3D dataset identifies itself to its journals: the header's `inputs` is a
/// [`RunInputs`], a unit's `data` a [`SequenceUnit`]. Shards on different machines may render
/// on different adapters (a unit made differently shows in its hashes), and environment maps'
/// warnings are known once they load: neither makes two runs different.
pub(crate) const GENERATE_JOB: crate::io::ledger::JobKind =
    crate::io::ledger::JobKind { name: "generate", config_ignored: &["out"], inputs_ignored: &["adapter", "environment_warnings"] };

/// What every shard knows of a run's inputs (each loads them all), in its journal's header.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct RunInputs {
    pub adapter: AdapterReport,
    pub scenes: Vec<SceneInfo>,
    pub meshes: Vec<MeshInfo>,
    pub attributions: Vec<String>,
    /// Warnings of loading the inputs …
    pub warnings: Vec<String>,
    /// … and of loading the environment maps.
    pub environment_warnings: Vec<String>,
}

impl RunInputs {
    pub(crate) fn of(job: &Job, adapter: AdapterReport) -> RunInputs {
        RunInputs {
            adapter,
            environment_warnings: job.environment_warnings.clone(),
            ..RunInputs::read(&job.config, &job.scenes, &job.catalog.meshes, &job.warnings)
        }
    }

    /// What a run reads (known before planning or rendering): every field but the adapter and
    /// the environment maps' warnings, which [`crate::io::journal::input_differences`] leaves
    /// out when it compares two runs.
    pub(crate) fn read(config: &Config, scenes: &[Scene], meshes: &[MeshSummary], warnings: &[String]) -> RunInputs {
        RunInputs {
            adapter: AdapterReport::default(),
            scenes: scenes.iter().map(|s| SceneInfo::of(s, crate::plan::load::environment_path(config, s).as_deref())).collect(),
            meshes: meshes.iter().map(MeshInfo::of).collect(),
            attributions: attributions(scenes, meshes),
            warnings: warnings.to_vec(),
            environment_warnings: Vec::new(),
        }
    }
}

/// What a journal line holds of a finished sequence.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct SequenceUnit {
    pub sequence: SequenceInfo,
    /// Labelled object instances over its frames.
    pub objects: usize,
    /// Its placement warnings.
    pub warnings: Vec<String>,
}

impl SequenceUnit {
    pub(crate) fn of(job: &Job, plan: &SequencePlan, objects: usize) -> SequenceUnit {
        SequenceUnit { sequence: SequenceInfo::of(job, plan), objects, warnings: plan.warnings.clone() }
    }
}

impl Manifest {
    /// The manifest of a finished dataset: its config, the inputs as `shards[0]` saw them
    /// (`shards`: every shard's, in journal order), its units in order.
    pub(crate) fn assemble(config: Config, shards: &[RunInputs], units: &[SequenceUnit]) -> Manifest {
        let inputs = &shards[0];
        let mut warnings = inputs.warnings.clone();
        warnings.extend(units.iter().flat_map(|u| u.warnings.iter().cloned()));
        warnings.extend(inputs.environment_warnings.iter().cloned());
        if shards.iter().any(|s| s.adapter != inputs.adapter) {
            let all: Vec<String> = shards
                .iter()
                .map(|s| format!("{} ({}; compositing on the {})", s.adapter.name, s.adapter.backend, s.adapter.compositing))
                .collect();
            warnings.push(format!(
                "shards rendered with different adapters ({}); frames from different adapters may differ in their last bits",
                all.join(", ")
            ));
        }
        // The dataset is where the manifest is: its `out` is itself.
        let config = Config { out: ".".into(), ..config };
        let used: std::collections::BTreeSet<&str> =
            units.iter().flat_map(|u| u.sequence.objects.iter().map(|o| o.mesh.as_str())).collect();
        let manifest = Manifest {
            format_version: crate::io::layout::DATASET_FORMAT_VERSION,
            tool: "arsynth".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            input_root: String::new(),
            seed: config.seed,
            config,
            adapter: inputs.adapter.clone(),
            counts: Counts {
                sequences: units.len(),
                frames: units.iter().map(|u| u.sequence.frames).sum(),
                objects: units.iter().map(|u| u.objects).sum(),
                placed_objects: units.iter().map(|u| u.sequence.objects.len()).sum(),
                catalog_meshes: inputs.meshes.len(),
            },
            scenes: inputs.scenes.clone(),
            meshes: inputs.meshes.iter().filter(|m| used.contains(m.id.as_str())).cloned().collect(),
            sequences: units.iter().map(|u| u.sequence.clone()).collect(),
            attributions: inputs.attributions.clone(),
            warnings,
            objectron: None,
            webdataset: None,
            bop: None,
        };
        manifest.portable()
    }

    /// Its input paths relative to the folder that holds them all, recorded as `input_root`.
    fn portable(mut self) -> Manifest {
        use crate::io::fs::{common_folder, portable_path};
        use std::path::{Path, PathBuf};
        let c = &self.config;
        // Scenes and mesh folders are folders; a mesh, a mesh pattern or a map names a file.
        let file = |p: &Path| {
            p.extension().is_some_and(|e| matches!(e.to_ascii_lowercase().to_str(), Some("obj" | "gltf" | "glb" | "exr" | "hdr")))
        };
        let folder = |p: &Path| if file(p) { p.parent().unwrap_or(p).to_path_buf() } else { p.to_path_buf() };
        let inputs: Vec<PathBuf> = c
            .scenes
            .iter()
            .map(|s| folder(&s.path))
            .chain(c.meshes.iter().map(|m| folder(&m.path)))
            .chain(c.lighting.environment.iter().map(|e| folder(e)))
            .chain(self.scenes.iter().flat_map(|s| s.environment.iter().map(|e| folder(Path::new(e)))))
            .collect();
        let root = common_folder(inputs.iter().map(PathBuf::as_path));
        let rel = |p: &Path| PathBuf::from(portable_path(&root, p));
        for s in &mut self.config.scenes {
            s.path = rel(&s.path);
        }
        for m in &mut self.config.meshes {
            m.path = rel(&m.path);
        }
        if let Some(e) = &mut self.config.lighting.environment {
            *e = rel(e);
        }
        let text = |t: &str| portable_path(&root, Path::new(t));
        for s in &mut self.scenes {
            s.path = text(&s.path);
            s.environment = s.environment.as_deref().map(text);
        }
        // Messages name their files too: the same paths, relative to the same folder.
        let message = |m: &mut String| *m = crate::io::fs::portable_message(&root, m);
        for m in &mut self.meshes {
            m.path = text(&m.path);
            m.warnings.iter_mut().for_each(message);
        }
        self.warnings.iter_mut().for_each(message);
        self.attributions.iter_mut().for_each(message);
        self.input_root = root.display().to_string();
        self
    }
}

impl SequenceInfo {
    pub(crate) fn of(job: &Job, p: &SequencePlan) -> SequenceInfo {
        SequenceInfo {
            scene: job.scene_of(p).name.clone(),
            sequence: p.name.clone(),
            frames: p.frames.len(),
            scene_frames: p.frames.clone(),
            objects: p
                .objects
                .iter()
                .zip(&p.materials)
                .map(|(o, material)| PlacedInfo {
                    id: o.id,
                    mesh: job.catalog.meshes[o.mesh].id.clone(),
                    variant: o.variant.map(|v| job.catalog.meshes[o.mesh].variants[v].clone()),
                    world_rotation: mat3_to_rows(&o.world_box.rotation),
                    world_translation: o.world_box.translation.to_array(),
                    scale: o.world_box.scale.to_array(),
                    material: *material,
                    pair: o.pair,
                })
                .collect(),
            camera_distance_m: Some(p.camera_distance_m),
        }
    }
}

impl SceneInfo {
    pub(crate) fn of(scene: &Scene, environment: Option<&std::path::Path>) -> Self {
        SceneInfo {
            environment: environment.map(|p| p.display().to_string()),
            name: scene.name.clone(),
            path: scene.dir.display().to_string(),
            frames: scene.frames.len(),
            width: scene.width,
            height: scene.height,
            source: scene.source.clone(),
        }
    }
}

impl MeshInfo {
    pub(crate) fn of(mesh: &MeshSummary) -> Self {
        MeshInfo {
            id: mesh.id.clone(),
            path: mesh.path.display().to_string(),
            category: mesh.category.clone(),
            triangles: mesh.triangles,
            variants: mesh.variants.clone(),
            box_size: mesh.box_size.to_array(),
            canonical_frame: mesh.frame.clone(),
            winding: mesh.winding.clone(),
            warnings: mesh.warnings.clone(),
            foot: mesh.foot,
            mirrored: mesh.mirrored,
        }
    }
}

/// Attribution lines for every third-party asset used (meshes with a SOURCE/LICENSE file,
/// scenes that name a source).
pub(crate) fn attributions(scenes: &[Scene], meshes: &[MeshSummary]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for m in meshes {
        if let Some(a) = &m.attribution {
            let line = format!("mesh {} ({}): {}", m.id, m.path.display(), a);
            if !out.contains(&line) {
                out.push(line);
            }
        }
    }
    for s in scenes {
        if !s.source.is_empty() {
            out.push(format!("scene {}: {}", s.name, s.source));
        }
    }
    out
}
