//! `arsynth stats`: how a Synthetic-3D dataset's objects are distributed, from its labels
//! only (no image is read): camera distance, on-screen box area and height, box aspect, the
//! camera's azimuth and elevation in each object's frame, visibility, truncation, objects per
//! frame, instances per mesh and variant. `stats.json` and one sheet of histograms. A dataset
//! still being made, or made in shards not merged yet, is read as far as its finished units.
//!
//! Each labelled object of a frame is one observation (the labels list the objects with at
//! least one visible pixel); an instance is one placed object of a sequence.

use crate::check::dataset::{dataset_frames, Unfinished};
use crate::conventions::{mat3_from_rows, OrientedBox};
use crate::draw::{draw_line, draw_text, text_width};
use crate::products::labels::{FrameLabels, ObjectLabel};
use crate::words::plural;
use anyhow::{Context, Result};
use glam::DVec3;
use image::RgbImage;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The file names `stats` writes in its folder.
pub(crate) const JSON_FILE: &str = "stats.json";
pub(crate) const SHEET_FILE: &str = "stats.png";

/// One quantity over every observation: fixed bins, what fell outside them, and summary
/// figures over the values themselves.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub(crate) struct Histogram {
    pub unit: &'static str,
    /// Bin `i` holds values in `[edges[i], edges[i + 1])`; the last bin also holds its upper edge.
    pub edges: Vec<f64>,
    pub counts: Vec<u64>,
    pub below: u64,
    pub above: u64,
    pub count: u64,
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub p05: f64,
    pub median: f64,
    pub p95: f64,
}

impl Histogram {
    /// `values` binned by `edges` (ascending, at least two).
    fn of(unit: &'static str, mut values: Vec<f64>, edges: Vec<f64>) -> Histogram {
        values.retain(|v| v.is_finite());
        values.sort_by(f64::total_cmp);
        let bins = edges.len() - 1;
        let (mut counts, mut below, mut above) = (vec![0u64; bins], 0, 0);
        let (lo, hi) = (edges[0], edges[bins]);
        for &v in &values {
            if v < lo {
                below += 1;
            } else if v > hi {
                above += 1;
            } else {
                // The bin whose lower edge is the last at or below v (v = hi: the last bin).
                let i = edges.partition_point(|&e| e <= v).saturating_sub(1).min(bins - 1);
                counts[i] += 1;
            }
        }
        let at = |q: f64| if values.is_empty() { f64::NAN } else { values[((values.len() - 1) as f64 * q).round() as usize] };
        let n = values.len();
        Histogram {
            unit,
            edges,
            counts,
            below,
            above,
            count: n as u64,
            min: values.first().copied().unwrap_or(f64::NAN),
            max: values.last().copied().unwrap_or(f64::NAN),
            mean: if n == 0 { f64::NAN } else { values.iter().sum::<f64>() / n as f64 },
            p05: at(0.05),
            median: at(0.5),
            p95: at(0.95),
        }
    }
}

/// What `stats.json` holds.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Stats {
    pub frames: usize,
    /// Labelled objects over all frames (observations).
    pub objects: usize,
    /// Placed objects (an object of a sequence counts once), and with at least one frame.
    pub instances: usize,
    /// Set when the dataset is unfinished: what was not read.
    pub unfinished: Option<Unfinished>,
    /// Share of observations cut by the image edge.
    pub truncated_share: f64,
    /// Share of observations partly hidden: visibility in (`PARTLY_HIDDEN`).
    pub partly_hidden_share: f64,
    /// Instances that are one shoe of a pair (`placement.pairs`).
    pub paired_instances: usize,
    /// Instances by foot (`left`, `right`, `unknown`), from the labels' `foot`.
    pub instances_per_foot: BTreeMap<&'static str, usize>,
    /// Frames by the number of objects they label.
    pub objects_per_frame: BTreeMap<usize, usize>,
    /// Instances per mesh, and per mesh and variant (`mesh/variant`, `mesh` without one).
    pub instances_per_mesh: BTreeMap<String, usize>,
    pub instances_per_variant: BTreeMap<String, usize>,
    /// By quantity name, in the sheet's order.
    pub histograms: BTreeMap<&'static str, Histogram>,
}

/// The visibilities, exclusive, of an object `stats` counts as partly hidden by others.
pub(crate) const PARTLY_HIDDEN: (f64, f64) = (0.2, 0.9);

/// One labelled object's quantities.
struct Observation {
    distance: f64,
    area_share: f64,
    height_px: f64,
    aspect: f64,
    azimuth: f64,
    elevation: f64,
    visibility: f64,
    truncated: bool,
}

/// The camera's azimuth and elevation in the frame of an object whose box is at
/// `translation` with `rotation` (rows) in camera coordinates
/// ([`crate::conventions::OrientedBox::viewpoint_of`]).
pub(crate) fn camera_in_object(rotation: &[[f64; 3]; 3], translation: [f64; 3]) -> (f64, f64) {
    let b = OrientedBox { rotation: mat3_from_rows(rotation), translation: DVec3::from_array(translation), scale: DVec3::ONE };
    b.viewpoint_of(DVec3::ZERO)
}

fn observe(labels: &FrameLabels) -> Vec<Observation> {
    labels
        .objects
        .iter()
        .map(|o| {
            let (bw, bh) = o.mask_box_size();
            let (azimuth, elevation) = camera_in_object(&o.rotation, o.translation);
            Observation {
                distance: o.camera_distance(),
                area_share: o.mask_box_share(&labels.image),
                height_px: bh,
                aspect: if bh > 0.0 { bw / bh } else { f64::NAN },
                azimuth,
                elevation,
                visibility: o.visibility,
                truncated: o.truncated,
            }
        })
        .collect()
}

/// Evenly spaced edges from `lo` to `hi` in `n` bins.
fn edges(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..=n).map(|i| lo + (hi - lo) * i as f64 / n as f64).collect()
}

/// The statistics of `dataset`'s labels (read side by side).
pub(crate) fn collect(dataset: &Path) -> Result<Stats> {
    let found = dataset_frames(dataset)?;
    let read: Vec<FrameLabels> = found
        .frames
        .par_iter()
        .map(|f| {
            let bytes = std::fs::read(&f.labels).with_context(|| format!("reading {}", f.labels.display()))?;
            serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", f.labels.display()))
        })
        .collect::<Result<_>>()?;
    let obs: Vec<Observation> = read.par_iter().flat_map_iter(observe).collect();
    let mut objects_per_frame = BTreeMap::new();
    let mut placed: BTreeMap<(String, String, u16), &ObjectLabel> = BTreeMap::new();
    for l in &read {
        *objects_per_frame.entry(l.objects.len()).or_insert(0) += 1;
        for o in &l.objects {
            placed.insert((l.frame.scene.clone(), l.frame.sequence.clone(), o.id), o);
        }
    }
    let (mut per_mesh, mut per_variant, mut per_foot) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
    for o in placed.values() {
        *per_mesh.entry(o.mesh.clone()).or_insert(0) += 1;
        let key = o.variant.as_ref().map_or_else(|| o.mesh.clone(), |v| format!("{}/{v}", o.mesh));
        *per_variant.entry(key).or_insert(0) += 1;
        let foot = match o.foot {
            Some(crate::config::Foot::Left) => "left",
            Some(crate::config::Foot::Right) => "right",
            None => "unknown",
        };
        *per_foot.entry(foot).or_insert(0) += 1;
    }
    let tallest = read.iter().map(|l| l.image.height).max().unwrap_or(480) as f64;
    let column = |f: fn(&Observation) -> f64| obs.iter().map(f).collect::<Vec<f64>>();
    let mut histograms = BTreeMap::new();
    histograms.insert("camera_distance", Histogram::of("m", column(|o| o.distance), edges(0.0, 4.0, 40)));
    histograms.insert("box_area", Histogram::of("share of the frame", column(|o| o.area_share), edges(0.0, 0.3, 30)));
    histograms.insert("box_height", Histogram::of("px", column(|o| o.height_px), edges(0.0, tallest, 32)));
    histograms.insert("box_aspect", Histogram::of("width / height", column(|o| o.aspect), edges(0.0, 4.0, 32)));
    histograms.insert("azimuth", Histogram::of("degrees", column(|o| o.azimuth), edges(0.0, 360.0, 24)));
    histograms.insert("elevation", Histogram::of("degrees", column(|o| o.elevation), edges(-90.0, 90.0, 18)));
    histograms.insert("visibility", Histogram::of("share", column(|o| o.visibility), edges(0.0, 1.0, 20)));
    Ok(Stats {
        frames: read.len(),
        objects: obs.len(),
        instances: placed.len(),
        unfinished: found.unfinished,
        truncated_share: obs.iter().filter(|o| o.truncated).count() as f64 / obs.len().max(1) as f64,
        partly_hidden_share: obs.iter().filter(|o| PARTLY_HIDDEN.0 < o.visibility && o.visibility < PARTLY_HIDDEN.1).count() as f64
            / obs.len().max(1) as f64,
        paired_instances: placed.values().filter(|o| o.pair.is_some()).count(),
        instances_per_foot: per_foot,
        objects_per_frame,
        instances_per_mesh: per_mesh,
        instances_per_variant: per_variant,
        histograms,
    })
}

/// Writes `stats.json` and the sheet into `out`.
pub(crate) fn write(stats: &Stats, out: &Path, title: &str) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let json = serde_json::to_vec_pretty(stats).context("serializing the statistics")?;
    crate::io::fs::write_atomic(&out.join(JSON_FILE), &json)?;
    let mut png = Vec::new();
    sheet(stats, title).write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).context("encoding the stats sheet")?;
    crate::io::fs::write_atomic(&out.join(SHEET_FILE), &png)
}

const PANEL: (u32, u32) = (360, 220);
const COLUMNS: u32 = 3;
const TITLE_HEIGHT: u32 = 28;

/// One bar chart of the sheet: its name, its bars (label, count) left to right, a note under it.
struct Panel {
    name: String,
    bars: Vec<(String, u64)>,
    note: String,
}

/// The sheet: one panel per histogram, then objects per frame and instances per mesh.
fn sheet(stats: &Stats, title: &str) -> RgbImage {
    let order = ["camera_distance", "box_area", "box_height", "box_aspect", "azimuth", "elevation", "visibility"];
    let mut panels: Vec<Panel> = order
        .iter()
        .map(|name| {
            let h = &stats.histograms[name];
            let bars = h.counts.iter().enumerate().map(|(i, &c)| (short(h.edges[i]), c)).collect();
            let note = format!("median {} {}, {} outside", short(h.median), h.unit, h.below + h.above);
            Panel { name: name.replace('_', " "), bars, note }
        })
        .collect();
    let per_frame = stats.objects_per_frame.iter().map(|(k, v)| (k.to_string(), *v as u64)).collect();
    panels.push(Panel { name: "objects per frame".into(), bars: per_frame, note: plural(stats.frames, "frame") });
    let mut meshes: Vec<(String, u64)> = stats.instances_per_mesh.iter().map(|(k, v)| (k.clone(), *v as u64)).collect();
    meshes.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
    let shown = meshes.len().min(12);
    let note = format!(
        "{}, {}, {:.0} % truncated",
        plural(meshes.len(), "mesh"),
        plural(stats.instances, "instance"),
        100.0 * stats.truncated_share
    );
    panels.push(Panel { name: "instances per mesh (most first)".into(), bars: meshes[..shown].to_vec(), note });
    let rows = (panels.len() as u32).div_ceil(COLUMNS);
    let mut img = RgbImage::from_pixel(PANEL.0 * COLUMNS, TITLE_HEIGHT + PANEL.1 * rows, image::Rgb([255, 255, 255]));
    draw_text(&mut img, title, 8, 8, [0, 0, 0], 2);
    for (i, p) in panels.iter().enumerate() {
        let (x, y) = ((i as u32 % COLUMNS) * PANEL.0, TITLE_HEIGHT + (i as u32 / COLUMNS) * PANEL.1);
        draw_panel(&mut img, (x as i64, y as i64), p);
    }
    img
}

/// A number as a tick label: whole from 10 up, else two decimals at most.
fn short(v: f64) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    if v.abs() >= 10.0 || v == v.round() {
        format!("{v:.0}")
    } else {
        format!("{v:.2}").trim_end_matches('0').to_string()
    }
}

/// Draws `p` with its top left corner at (x, y).
fn draw_panel(img: &mut RgbImage, (x, y): (i64, i64), p: &Panel) {
    let (name, bars, note) = (&p.name, &p.bars, &p.note);
    let (w, h) = (PANEL.0 as i64, PANEL.1 as i64);
    draw_text(img, name, x + 10, y + 8, [0, 0, 0], 1);
    let (left, right, top, bottom) = (x + 10, x + w - 10, y + 24, y + h - 40);
    draw_line(img, [left as f64, bottom as f64], [right as f64, bottom as f64], [90, 90, 90], 1);
    let peak = bars.iter().map(|b| b.1).max().unwrap_or(0).max(1);
    draw_text(img, &peak.to_string(), right - text_width(&peak.to_string(), 1), y + 8, [90, 90, 90], 1);
    let n = bars.len().max(1) as i64;
    let step = (right - left) / n;
    for (i, (label, count)) in bars.iter().enumerate() {
        let bx = left + i as i64 * step;
        let bh = ((bottom - top) as f64 * *count as f64 / peak as f64).round() as i64;
        for px in bx + 1..bx + step.max(2) - 1 {
            for py in bottom - bh..bottom {
                crate::draw::put(img, px, py, [60, 110, 200]);
            }
        }
        // A tick label where it fits: every bar's when few, else every fourth.
        let every = if n <= 12 { 1 } else { 4 };
        if i as i64 % every == 0 {
            let label: String = label.chars().take((step * every / 8).max(1) as usize).collect();
            draw_text(img, &label, bx, bottom + 4, [60, 60, 60], 1);
        }
    }
    draw_text(img, note, x + 10, y + h - 20, [0, 0, 0], 1);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_fall_in_their_bins_and_the_edges_are_kept() {
        let h = Histogram::of("m", vec![-1.0, 0.0, 0.5, 0.99, 1.0, 1.5, 2.0, 2.5, f64::NAN], edges(0.0, 2.0, 2));
        assert_eq!(h.counts, vec![3, 3], "[0, 1): 0, 0.5, 0.99; [1, 2]: 1, 1.5, 2 (the upper edge in the last bin)");
        assert_eq!((h.below, h.above, h.count), (1, 1, 8), "NaN is no observation");
        assert_eq!((h.min, h.max), (-1.0, 2.5));
        assert_eq!(h.median, 1.0);
    }

    #[test]
    fn the_camera_seen_from_an_object_frame() {
        // An object 1 m ahead (−z), unrotated: the camera is at +z of the object, level with it.
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        let (az, el) = camera_in_object(&id, [0.0, 0.0, -1.0]);
        assert!(az.abs() < 1e-9 && el.abs() < 1e-9, "{az} {el}");
        // The object 1 m below the camera's line of sight and 1 m ahead: seen from 45° above.
        let (_, el) = camera_in_object(&id, [0.0, -1.0, -1.0]);
        assert!((el - 45.0).abs() < 1e-9, "{el}");
        // Turned 90° about y (its +z toward the camera's +x): the camera is on its −x side.
        let turned = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]];
        let (az, _) = camera_in_object(&turned, [0.0, 0.0, -1.0]);
        assert!((az - 270.0).abs() < 1e-9, "{az}");
    }
}
