//! One shard's composites. The dataset's units are blocks of `unit_composites` consecutive
//! composites; each unit's composites are made in parallel, then its COCO fragment (images
//! and annotations without ids) is written and the unit goes into the journal. `merge`
//! numbers the fragments' images and annotations in unit order.

use super::make::{make_annotated, Annotated, Cache, Made};
use super::{CompositeJob, Summary, JOB};
use crate::formats::coco;
use crate::io::fs::write_atomic;
use crate::io::journal::{FileRecord, Header, Journal, UnitRecord};
use crate::io::layout::STATE_DIR;
use crate::signals::{StopFlag, Stopped};
use anyhow::{anyhow, Context, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use std::path::Path;

/// The composites of every unit, in order.
pub(crate) fn units(count: usize, unit_composites: usize) -> Vec<Range<usize>> {
    (0..count.div_ceil(unit_composites)).map(|u| u * unit_composites..((u + 1) * unit_composites).min(count)).collect()
}

/// Where unit `unit`'s COCO fragment lives, relative to the dataset.
pub(crate) fn fragment_path(unit: usize) -> String {
    format!("{STATE_DIR}/coco/unit-{unit:06}.json")
}

/// One composite in a COCO fragment: its renderings, and every labelled object's annotation.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct FragmentComposite {
    pub images: Vec<String>,
    pub annotations: Vec<FragmentAnnotation>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct FragmentAnnotation {
    pub category_id: u32,
    pub segmentation: coco::Rle,
    pub area: u64,
    pub bbox: [f64; 4],
}

/// What a journal line holds of a finished unit.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(crate) struct UnitCounts {
    pub composites: usize,
    pub images: usize,
    pub objects: usize,
    pub dropped: usize,
}

/// Makes units `todo` of the dataset (`header` describes it) into `out`, keeping `kept`
/// (this shard's units an earlier run finished) in the journal; stops between composites when
/// `stop` is raised.
pub(crate) fn run_shard(
    job: &CompositeJob,
    out: &Path,
    header: Header,
    todo: &[usize],
    kept: Vec<UnitRecord>,
    progress: bool,
    stop: &StopFlag,
) -> Result<Summary> {
    debug_assert_eq!(header.kind, JOB.name);
    let all = units(job.config.count, job.config.unit_composites);
    let total: usize = todo.iter().map(|&u| all[u].len()).sum();
    let bar = crate::progress::bar(progress, total, "compositing", "");
    let start = std::time::Instant::now();
    let mut journal = Journal::start(out, header, kept)?;
    let caches = (Cache::new(512), Cache::new(16));
    let mut sum = UnitCounts::default();
    for &unit in todo {
        if let Some(signal) = stop.signal() {
            return Err(stopped(signal, &sum, total));
        }
        let made: Vec<Result<(Made, Vec<Annotated>)>> = all[unit]
            .clone()
            .into_par_iter()
            .map(|i| match stop.signal() {
                Some(_) => Err(anyhow!("stopped")),
                None => make_annotated(job, i, out, &caches, &bar),
            })
            .collect();
        if let Some(signal) = stop.signal() {
            return Err(stopped(signal, &sum, total));
        }
        let (counts, record) = finish_unit(out, unit, &all[unit], made)?;
        journal.append(record)?;
        sum.composites += counts.composites;
        sum.images += counts.images;
        sum.objects += counts.objects;
        sum.dropped += counts.dropped;
    }
    bar.finish_and_clear();
    journal.finish()?;
    Ok(Summary {
        composites: sum.composites,
        images: sum.images,
        objects: sum.objects,
        dropped: sum.dropped,
        rejected: job.rejected.len(),
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn stopped(signal: i32, sum: &UnitCounts, total: usize) -> anyhow::Error {
    let detail = format!(
        "{} of this shard's {total} composites written; the journal records every finished unit; run the same command again to resume",
        sum.composites
    );
    Stopped { signal, detail }.into()
}

/// A unit's composites made: its COCO fragment written, its journal line.
fn finish_unit(
    out: &Path,
    unit: usize,
    range: &Range<usize>,
    made: Vec<Result<(Made, Vec<Annotated>)>>,
) -> Result<(UnitCounts, UnitRecord)> {
    let mut counts = UnitCounts::default();
    let mut fragment = Vec::with_capacity(range.len());
    let mut files: Vec<FileRecord> = Vec::new();
    for (i, r) in range.clone().zip(made) {
        let (m, anns) =
            r.with_context(|| format!("composite {i} failed; the journal records every finished unit, so the same command resumes"))?;
        counts.composites += 1;
        counts.images += m.images.len();
        counts.objects += m.objects.len();
        counts.dropped += m.dropped;
        let annotations = anns
            .iter()
            .map(|(id, rle, area, bbox)| {
                let category_id = m.objects.iter().find(|o| o.0 == *id).expect("an annotated object is labelled").1;
                FragmentAnnotation { category_id, segmentation: rle.clone(), area: *area, bbox: *bbox }
            })
            .collect();
        fragment.push(FragmentComposite { images: m.images, annotations });
        files.extend(m.files);
    }
    let path = fragment_path(unit);
    let bytes = serde_json::to_vec(&fragment).context("serializing a COCO fragment")?;
    let full = out.join(&path);
    std::fs::create_dir_all(full.parent().expect("has a parent")).with_context(|| format!("creating the folder of {}", full.display()))?;
    write_atomic(&full, &bytes)?;
    files.push(FileRecord::of(path, &bytes));
    let data = serde_json::to_value(&counts).expect("counts serialize");
    Ok((counts, UnitRecord { unit, files, data }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_cover_every_composite_once() {
        assert_eq!(units(130, 64), vec![0..64, 64..128, 128..130]);
        assert_eq!(units(64, 64), vec![0..64]);
        assert!(units(0, 64).is_empty());
    }
}
