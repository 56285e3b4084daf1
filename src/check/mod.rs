//! `arsynth check DATASET`: label sanity by geometry (self-consistency and the EPnP round
//! trip) and, with `--model`, agreement with a reference model. Writes `report.json`
//! and `report.html`; any self-consistency violation makes the run fail.

pub(crate) mod consistency;
pub(crate) mod dataset;
pub(crate) mod model;
pub(crate) mod reference;
pub(crate) mod report;

use crate::geometry::metrics::{self, ApSummary, ScoredMatch};
use crate::products::labels::FrameLabels;
use anyhow::{bail, Context, Result};
use consistency::{FramePaths, ObjectCheck};
use model::ReferenceModel;
use rayon::prelude::*;
use reference::Prediction;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Why an item was flagged. The codes are stable: scripts may match on them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Reason {
    MissingFile,
    BadFile,
    SizeMismatch,
    NonFinite,
    DuplicateId,
    UnknownMaskId,
    KeypointsVsPose,
    WorldVsCamera,
    MaskVsLabels,
    MaskOutsideBox,
    NocsReprojection,
    DepthVsNocs,
    DepthVsMask,
    Visibility,
    IdUnstable,
    EpnpRoundTrip,
    /// A file differs from what the dataset's records (`BLAKE3SUMS` or the journals) say was written.
    FileChanged,
}

impl Reason {
    pub(crate) fn code(self) -> String {
        serde_json::to_value(self).ok().and_then(|v| v.as_str().map(str::to_string)).unwrap_or_default()
    }
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct Flag {
    pub frame: String,
    pub object: Option<u16>,
    pub reason: Reason,
    pub detail: String,
}

pub(crate) struct CheckOptions {
    pub model: Option<PathBuf>,
    pub report_dir: PathBuf,
    pub reference: reference::Options,
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct ObjectReport {
    pub frame: String,
    pub id: u16,
    pub mesh: String,
    /// From the camera to its box centre, metres.
    pub distance_m: f64,
    /// Its mask's bounding box as a share of the frame.
    pub box_area: f64,
    pub consistency: ObjectCheck,
    pub prediction: Option<Prediction>,
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct ModelSummary {
    pub model: String,
    pub kind: String,
    pub evaluated: usize,
    pub detected: usize,
    pub false_positives: usize,
    pub ap_oracle_scale: ApSummary,
    pub ap_plane_scale: ApSummary,
    pub mean_error_2d: f64,
    pub mean_error_2d_symmetric: f64,
    pub median_azimuth_error_deg: Option<f64>,
    pub median_elevation_error_deg: Option<f64>,
    pub mean_score: f64,
    /// The same agreement by camera distance and by on-screen size.
    pub by_distance: Vec<Bucket>,
    pub by_box_area: Vec<Bucket>,
}

/// The model's agreement over the objects whose distance (or box area) is in `range`.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Bucket {
    pub range: [f64; 2],
    /// Objects big enough to evaluate, and those the model predicted.
    pub evaluated: usize,
    pub detected: usize,
    /// Share of the evaluated objects recovered at 3D IoU ≥ 0.5 (oracle scale).
    pub recovered_at_50: f64,
    /// AP@0.5 (oracle scale) over these objects; a false positive belongs to no bucket.
    pub ap_at_50: f64,
    pub mean_error_2d: Option<f64>,
}

/// Bucket edges: camera distance (m) and box area (share of the frame).
const DISTANCE_EDGES: [f64; 8] = [0.0, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, f64::INFINITY];
const AREA_EDGES: [f64; 7] = [0.0, 0.01, 0.03, 0.06, 0.12, 0.25, 1.0];

/// The agreement per bucket of `of` (an object's distance or area) over `edges`.
fn buckets(eligible: &[&ObjectReport], edges: &[f64], of: fn(&ObjectReport) -> f64) -> Vec<Bucket> {
    edges
        .windows(2)
        .map(|w| {
            let inside: Vec<&&ObjectReport> =
                eligible.iter().filter(|o| of(o) >= w[0] && (of(o) < w[1] || w[1] == edges[edges.len() - 1])).collect();
            let preds: Vec<&Prediction> = inside.iter().filter_map(|o| o.prediction.as_ref()).collect();
            let matches: Vec<ScoredMatch> = preds.iter().map(|p| ScoredMatch { score: p.score, iou: p.iou_oracle }).collect();
            let errors: Vec<f64> = preds.iter().map(|p| p.error_2d).collect();
            Bucket {
                range: [w[0], w[1]],
                evaluated: inside.len(),
                detected: preds.len(),
                recovered_at_50: preds.iter().filter(|p| p.iou_oracle >= 0.5).count() as f64 / inside.len().max(1) as f64,
                ap_at_50: metrics::ap_summary(&matches, inside.len()).ap_at_50,
                mean_error_2d: (!errors.is_empty()).then(|| errors.iter().sum::<f64>() / errors.len() as f64),
            }
        })
        .collect()
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct Summary {
    pub dataset: String,
    pub frames: usize,
    /// Checked with `--partial`: what the unfinished dataset lacks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unfinished: Option<dataset::Unfinished>,
    /// Where the files were checked against: `BLAKE3SUMS`, the journals, or nothing.
    pub file_records: &'static str,
    pub objects: usize,
    pub violations: usize,
    pub violations_by_reason: BTreeMap<String, usize>,
    pub epnp_round_trip_min_iou: Option<f64>,
    pub epnp_round_trip_mean_iou: Option<f64>,
    pub model: Option<ModelSummary>,
    pub seconds: f64,
    pub frames_per_second: f64,
}

#[derive(Clone, Debug, Serialize)]
pub(crate) struct Report {
    pub summary: Summary,
    pub flags: Vec<Flag>,
    pub objects: Vec<ObjectReport>,
}

/// Frames checked at once: bounds memory (decoded masks, NOCS, depth) on long datasets.
const CHUNK: usize = 64;

/// Checks `found`'s frames of `dataset` (a partial check when it is unfinished).
pub(crate) fn run(dataset: &Path, found: dataset::DatasetFrames, opts: &CheckOptions, progress: bool) -> Result<Report> {
    let dataset::DatasetFrames { frames, unfinished } = found;
    if frames.is_empty() {
        bail!("the dataset in {} holds no finished frame to check", dataset.display());
    }
    let records = match crate::io::dataset_files::DatasetFiles::open(dataset) {
        Ok(r) => Some(r),
        Err(e) => {
            eprintln!("note: {e:#}; the files are checked without it");
            None
        }
    };
    let file_records = match records.as_ref().map(|r| r.records) {
        Some(crate::io::dataset_files::Records::Checksums) => crate::io::layout::CHECKSUMS_FILE,
        Some(crate::io::dataset_files::Records::Journals) => "journals",
        None => "none",
    };
    let model = match &opts.model {
        Some(p) => Some(ReferenceModel::load(p)?),
        None => None,
    };
    crate::io::fs::ensure_writable_dir(&opts.report_dir)?;

    let start = std::time::Instant::now();
    let bar = crate::progress::bar(progress, frames.len(), "checking", "frames");
    let mut found = Findings::default();
    for chunk in frames.chunks(CHUNK) {
        let results: Vec<Result<FrameResult>> =
            chunk.par_iter().map(|f| check_one(f, records.as_ref(), model.as_ref(), &opts.reference)).collect();
        for (files, r) in chunk.iter().zip(results) {
            found.add(dataset, files, r?);
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    let Findings { mut flags, objects, unmatched_scores, .. } = found;
    // Frames named relative to the dataset, as objects are.
    for f in &mut flags {
        f.frame = relative(dataset, Path::new(&f.frame));
    }
    let mut by_reason: BTreeMap<String, usize> = BTreeMap::new();
    for f in &flags {
        *by_reason.entry(f.reason.code()).or_default() += 1;
    }
    let epnp: Vec<f64> = objects.iter().filter_map(|o| o.consistency.epnp_iou).collect();
    let model_summary =
        model.as_ref().map(|m| model_summary(m, opts.model.as_deref().unwrap(), &objects, &unmatched_scores, opts.reference.min_pixels));
    let report = Report {
        summary: Summary {
            dataset: dataset.display().to_string(),
            frames: frames.len(),
            unfinished,
            file_records,
            objects: objects.len(),
            violations: flags.len(),
            violations_by_reason: by_reason,
            epnp_round_trip_min_iou: epnp.iter().copied().reduce(f64::min),
            epnp_round_trip_mean_iou: (!epnp.is_empty()).then(|| epnp.iter().sum::<f64>() / epnp.len() as f64),
            model: model_summary,
            seconds,
            frames_per_second: frames.len() as f64 / seconds.max(1e-9),
        },
        flags,
        objects,
    };
    report::write(&report, dataset, &opts.report_dir)?;
    Ok(report)
}

fn relative(dataset: &Path, p: &Path) -> String {
    p.strip_prefix(dataset).unwrap_or(p).display().to_string()
}

/// What the frames checked so far found.
#[derive(Default)]
struct Findings {
    flags: Vec<Flag>,
    objects: Vec<ObjectReport>,
    unmatched_scores: Vec<f64>,
    /// Per (scene, sequence), per id: the mesh and world pose it first had.
    sequences: HashMap<(String, String), HashMap<u16, FirstSeen>>,
}

/// An object's mesh, world translation and world rotation where it was first seen.
type FirstSeen = (String, [f64; 3], [[f64; 3]; 3]);

impl Findings {
    fn add(&mut self, dataset: &Path, files: &FramePaths, r: FrameResult) {
        self.flags.extend(r.flags);
        let Some(labels) = r.labels else { return };
        self.check_ids_stable(files, &labels);
        self.unmatched_scores.extend(r.unmatched_scores);
        for ((o, c), p) in labels.objects.iter().zip(r.objects).zip(r.predictions) {
            self.objects.push(ObjectReport {
                frame: relative(dataset, &files.labels),
                id: o.id,
                mesh: o.mesh.clone(),
                distance_m: o.camera_distance(),
                box_area: o.mask_box_share(&labels.image),
                consistency: c,
                prediction: p,
            });
        }
    }

    /// Ids stable within a sequence: the same mesh and world pose in every frame.
    fn check_ids_stable(&mut self, files: &FramePaths, labels: &FrameLabels) {
        let seq = self.sequences.entry((labels.frame.scene.clone(), labels.frame.sequence.clone())).or_default();
        for o in &labels.objects {
            let entry = seq.entry(o.id).or_insert((o.mesh.clone(), o.world_translation, o.world_rotation));
            let moved = entry.1.iter().zip(&o.world_translation).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            let turned = entry.2.iter().flatten().zip(o.world_rotation.iter().flatten()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            if entry.0 != o.mesh || moved > 1e-6 || turned > 1e-6 {
                self.flags.push(Flag {
                    frame: files.labels.display().to_string(),
                    object: Some(o.id),
                    reason: Reason::IdUnstable,
                    detail: format!(
                        "id {} was {} earlier in the sequence; now {} (moved {moved:.2e} m, turned {turned:.2e})",
                        o.id, entry.0, o.mesh
                    ),
                });
            }
        }
    }
}

struct FrameResult {
    labels: Option<FrameLabels>,
    objects: Vec<ObjectCheck>,
    flags: Vec<Flag>,
    predictions: Vec<Option<Prediction>>,
    unmatched_scores: Vec<f64>,
}

fn check_one(
    files: &FramePaths,
    records: Option<&crate::io::dataset_files::DatasetFiles>,
    model: Option<&ReferenceModel>,
    opts: &reference::Options,
) -> Result<FrameResult> {
    let check = consistency::check_frame(files, records);
    let mut predictions = vec![None; check.objects.len()];
    let mut unmatched_scores = vec![];
    if let (Some(model), Some(labels)) = (model, &check.labels) {
        let rgb_path = files.dir.join(&labels.image.file);
        // A missing or broken RGB is already flagged by the consistency check.
        if let Ok(img) = image::open(&rgb_path) {
            // Objects skipped by the consistency check (non-finite) have no entry.
            let evaluated: Vec<_> = labels.objects.iter().filter(|o| check.objects.iter().any(|c| c.id == o.id)).cloned().collect();
            let subset = FrameLabels { objects: evaluated, ..labels.clone() };
            let (p, u) = reference::predict_frame(model, &subset, &img.to_rgb8(), opts)
                .with_context(|| format!("running the model on {}", rgb_path.display()))?;
            predictions = p;
            unmatched_scores = u;
        }
    }
    let labels = check.labels.map(|mut l| {
        l.objects.retain(|o| check.objects.iter().any(|c| c.id == o.id));
        l
    });
    Ok(FrameResult { labels, objects: check.objects, flags: check.flags, predictions, unmatched_scores })
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

fn model_summary(model: &ReferenceModel, path: &Path, objects: &[ObjectReport], unmatched: &[f64], min_pixels: u32) -> ModelSummary {
    // Every object big enough to evaluate is a ground truth; a one-stage model may miss it.
    let eligible: Vec<&ObjectReport> = objects.iter().filter(|o| o.consistency.pixels >= min_pixels).collect();
    let preds: Vec<&Prediction> = objects.iter().filter_map(|o| o.prediction.as_ref()).collect();
    let fps = unmatched.iter().map(|&score| ScoredMatch { score, iou: 0.0 });
    let oracle: Vec<ScoredMatch> = preds.iter().map(|p| ScoredMatch { score: p.score, iou: p.iou_oracle }).chain(fps.clone()).collect();
    let plane: Vec<ScoredMatch> =
        preds.iter().map(|p| ScoredMatch { score: p.score, iou: p.iou_plane.unwrap_or(0.0) }).chain(fps).collect();
    let n = preds.len().max(1) as f64;
    ModelSummary {
        model: path.display().to_string(),
        kind: model.kind().to_string(),
        evaluated: eligible.len(),
        detected: preds.len(),
        false_positives: unmatched.len(),
        ap_oracle_scale: metrics::ap_summary(&oracle, eligible.len()),
        ap_plane_scale: metrics::ap_summary(&plane, eligible.len()),
        mean_error_2d: preds.iter().map(|p| p.error_2d).sum::<f64>() / n,
        mean_error_2d_symmetric: preds.iter().map(|p| p.error_2d_symmetric).sum::<f64>() / n,
        median_azimuth_error_deg: median(preds.iter().filter_map(|p| p.azimuth_error).collect()),
        median_elevation_error_deg: median(preds.iter().filter_map(|p| p.elevation_error).collect()),
        mean_score: preds.iter().map(|p| p.score).sum::<f64>() / n,
        by_distance: buckets(&eligible, &DISTANCE_EDGES, |o| o.distance_m),
        by_box_area: buckets(&eligible, &AREA_EDGES, |o| o.box_area),
    }
}
