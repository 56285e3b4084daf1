//! Merging a Synthetic-2D dataset once every unit is done: `coco.json` (the units' fragments
//! in order, images and annotations numbered 1, 2, … in that order), `rejected.json` and the
//! manifest, from the journals alone.

use super::inputs::Rejected;
use super::run::{FragmentComposite, UnitCounts};
use super::{config::CompositeConfig, JOB};
use crate::formats::coco;
use crate::io::fs::write_atomic;
use crate::io::layout::{COCO_FILE, MANIFEST_FILE, REJECTED_FILE};
use crate::io::ledger::Ledger;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// What every shard knows of the composite run's inputs, in its journal's header.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct CompositeInputs {
    pub cutouts_root: String,
    pub backgrounds_root: String,
    pub cutouts: usize,
    pub distractors: usize,
    pub backgrounds: usize,
    /// Rejected cut-outs (and distractors) and backgrounds, with their reasons.
    pub rejected: Vec<Rejected>,
    pub rejected_cutouts: usize,
    pub rejected_backgrounds: usize,
    /// Sorted; a category's COCO id and semantic value is its index + 1.
    pub categories: Vec<String>,
    pub attributions: Vec<String>,
    /// BLAKE3 of every usable input's path, size and category in order: the composites'
    /// indices into the lists depend on them, so shards and resumed runs must agree on it.
    pub listing: String,
}

/// A journal header's config: the composite config and the input roots it ran on.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct RunConfig {
    pub config: CompositeConfig,
    pub cutouts: String,
    pub backgrounds: String,
    pub distractors: Option<String>,
}

#[derive(Serialize)]
struct Manifest<'a> {
    /// The dataset format (`io::layout::DATASET_FORMAT_VERSION`).
    format_version: u32,
    tool: String,
    config: &'a CompositeConfig,
    /// The input roots (absolute): the labels' `cutout` and `background` paths and
    /// `rejected.json`'s files are relative to them.
    cutouts: &'a str,
    backgrounds: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    distractors: Option<&'a str>,
    counts: ManifestCounts,
    rejected_by_reason: BTreeMap<String, usize>,
    categories: &'a [String],
    attributions: &'a [String],
}

#[derive(Serialize)]
struct ManifestCounts {
    composites: usize,
    images: usize,
    objects: usize,
    dropped_objects: usize,
    cutouts_accepted: usize,
    cutouts_rejected: usize,
    distractors: usize,
    backgrounds: usize,
    backgrounds_rejected: usize,
}

/// Merges the Synthetic-2D dataset in `dataset`; what it wrote.
pub(crate) fn merge(dataset: &Path, hashes: bool) -> Result<String> {
    let all = Ledger::read_of(dataset, &JOB)?.assemble(dataset, &JOB, hashes)?;
    crate::io::dataset_files::write_checksums(dataset, &all.units)?;
    let run: RunConfig = serde_json::from_value(all.header.config.clone()).context("reading the config a journal recorded")?;
    let inputs: CompositeInputs = serde_json::from_value(all.header.inputs.clone()).context("reading the inputs a journal recorded")?;
    let (w, h) = (run.config.width, run.config.height);
    let mut coco = coco::Dataset {
        info: serde_json::json!({"description": "arsynth composite (Synthetic-2D)", "version": env!("CARGO_PKG_VERSION")}),
        images: vec![],
        annotations: vec![],
        categories: inputs
            .categories
            .iter()
            .enumerate()
            .map(|(i, c)| coco::Category { id: i as u32 + 1, name: c.clone(), supercategory: c.clone() })
            .collect(),
    };
    let mut sum = UnitCounts::default();
    for unit in &all.units {
        let counts: UnitCounts =
            serde_json::from_value(unit.data.clone()).with_context(|| format!("reading unit {} of a journal", unit.unit))?;
        sum.composites += counts.composites;
        sum.objects += counts.objects;
        sum.dropped += counts.dropped;
        let path = dataset.join(super::run::fragment_path(unit.unit));
        let bytes = std::fs::read(&path).with_context(|| format!("reading the COCO fragment {}", path.display()))?;
        let fragment: Vec<FragmentComposite> =
            serde_json::from_slice(&bytes).with_context(|| format!("parsing the COCO fragment {}", path.display()))?;
        for composite in fragment {
            add_to_coco(&mut coco, composite, w, h);
        }
    }
    write_atomic(&dataset.join(REJECTED_FILE), &serde_json::to_vec_pretty(&inputs.rejected)?)?;
    write_atomic(&dataset.join(COCO_FILE), &serde_json::to_vec(&coco)?)?;
    let mut by_reason = BTreeMap::new();
    for r in &inputs.rejected {
        *by_reason.entry(serde_json::to_value(r.reason)?.as_str().unwrap_or("").to_string()).or_default() += 1;
    }
    let manifest = Manifest {
        format_version: crate::io::layout::DATASET_FORMAT_VERSION,
        tool: format!("arsynth {}", env!("CARGO_PKG_VERSION")),
        config: &run.config,
        cutouts: &inputs.cutouts_root,
        backgrounds: &inputs.backgrounds_root,
        distractors: run.distractors.as_deref(),
        counts: ManifestCounts {
            composites: sum.composites,
            images: coco.images.len(),
            objects: sum.objects,
            dropped_objects: sum.dropped,
            cutouts_accepted: inputs.cutouts,
            cutouts_rejected: inputs.rejected_cutouts,
            distractors: inputs.distractors,
            backgrounds: inputs.backgrounds,
            backgrounds_rejected: inputs.rejected_backgrounds,
        },
        rejected_by_reason: by_reason,
        categories: &inputs.categories,
        attributions: &inputs.attributions,
    };
    write_atomic(&dataset.join(MANIFEST_FILE), &serde_json::to_vec_pretty(&manifest)?)?;
    Ok(format!(
        "merged {} composites ({} images) from {} journal{} into {}, {COCO_FILE} and {REJECTED_FILE}",
        sum.composites,
        coco.images.len(),
        all.headers.len(),
        if all.headers.len() == 1 { "" } else { "s" },
        dataset.join(MANIFEST_FILE).display()
    ))
}

/// One COCO image per rendering of the composite, each with every object's annotation.
fn add_to_coco(coco: &mut coco::Dataset, composite: FragmentComposite, width: u32, height: u32) {
    for file in composite.images {
        let image_id = coco.images.len() as u64 + 1;
        coco.images.push(coco::Image { id: image_id, file_name: file, width, height });
        for a in &composite.annotations {
            coco.annotations.push(coco::Annotation {
                id: coco.annotations.len() as u64 + 1,
                image_id,
                category_id: a.category_id,
                segmentation: a.segmentation.clone(),
                area: a.area,
                bbox: a.bbox,
                iscrowd: 0,
            });
        }
    }
}
