//! `arsynth check DATASET`: the label checks (`check/`) run on a dataset, the report
//! written, the summary printed; a self-consistency violation makes the command fail.

use crate::check::{self, reference, report, CheckOptions};
use crate::words::plural;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// `arsynth check`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct CheckCommandOptions {
    /// Dataset folder written by `generate`.
    pub dataset: PathBuf,
    /// Reference model: MediaPipe's two-stage .tflite, or a one-stage MobilePose .onnx.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Report folder (report.json, report.html, thumbs/) [default: DATASET/check].
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Objects with fewer visible pixels are not given to the model.
    #[arg(long, default_value_t = 100)]
    pub min_pixels: u32,
    /// One-stage decoder: heatmap peak threshold.
    #[arg(long, default_value_t = 0.6)]
    pub heatmap_threshold: f32,
    /// One-stage decoder: a peak is the maximum within this many cells.
    #[arg(long, default_value_t = 2)]
    pub local_max_distance: usize,
    /// Worker threads, 0 = all cores; results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Check what an unfinished dataset holds (its finished units) instead of refusing it.
    #[arg(long)]
    pub partial: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The whole command; what to print. With self-consistency violations the summary is
/// printed here and the error names them.
pub fn command(c: &CheckCommandOptions) -> Result<String> {
    if c.threads > 0 {
        rayon::ThreadPoolBuilder::new().num_threads(c.threads).build_global().context("starting the thread pool")?;
    }
    // Not a dataset, or an unfinished one: say so before anything is written.
    let found = check::dataset::dataset_frames(&c.dataset)?;
    if let Some(u) = &found.unfinished {
        if !c.partial {
            bail!("{}", u.refusal(&c.dataset));
        }
        eprintln!("note: a partial check of an unfinished dataset: {u}");
    }
    let report_dir = match &c.report {
        Some(r) => r.clone(),
        None => default_report_dir(&c.dataset),
    };
    let opts = CheckOptions {
        model: c.model.clone(),
        report_dir: report_dir.clone(),
        reference: reference::Options {
            min_pixels: c.min_pixels,
            decoder: crate::products::mobilepose::DecoderConfig {
                local_max_distance: c.local_max_distance,
                heatmap_threshold: c.heatmap_threshold,
            },
        },
    };
    let r = check::run(&c.dataset, found, &opts, !c.quiet)?;
    let s = &r.summary;
    let mut text = format!(
        "checked {}, {} in {:.1} s ({:.0} frames/s)",
        plural(s.frames, "frame"),
        plural(s.objects, "object"),
        s.seconds,
        s.frames_per_second
    );
    if let Some(u) = &s.unfinished {
        text += &format!(" (a partial check: the dataset is unfinished, {u})");
    }
    if let (Some(min), Some(mean)) = (s.epnp_round_trip_min_iou, s.epnp_round_trip_mean_iou) {
        text += &format!("\nEPnP round trip from labelled keypoints: 3D IoU min {min:.6}, mean {mean:.6}");
    }
    if let Some(m) = &s.model {
        text += &format!(
            "\nreference model: {} of {} objects predicted; AP@0.5 3D IoU {:.3} (oracle scale), {:.3} (plane scale); mean 2D error {:.4} ({:.4} modulo symmetry); mean score {:.3}",
            m.detected, m.evaluated, m.ap_oracle_scale.ap_at_50, m.ap_plane_scale.ap_at_50, m.mean_error_2d, m.mean_error_2d_symmetric, m.mean_score
        );
    }
    text += &format!("\nreport: {}", report_dir.join(report::HTML_FILE).display());
    if s.violations > 0 {
        println!("{text}");
        let reasons: Vec<String> = s.violations_by_reason.iter().map(|(k, v)| format!("{k} ×{v}")).collect();
        bail!(
            "{} self-consistency violations: {} (details in {})",
            s.violations,
            reasons.join(", "),
            report_dir.join(report::JSON_FILE).display()
        );
    }
    Ok(text + "\nno self-consistency violations")
}

/// The report's folder when none is given: `DATASET/check`, or where the dataset is read-only,
/// `./arsynth-check-<dataset>` (then the system's temporary folder); said on stderr.
fn default_report_dir(dataset: &Path) -> PathBuf {
    let inside = dataset.join(crate::io::layout::CHECK_DIR);
    let Err(e) = crate::io::fs::ensure_writable_dir(&inside) else { return inside };
    let name = dataset
        .canonicalize()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "dataset".into());
    let here = PathBuf::from(format!("arsynth-check-{name}"));
    let fallback =
        if crate::io::fs::ensure_writable_dir(&here).is_ok() { here } else { std::env::temp_dir().join(format!("arsynth-check-{name}")) };
    eprintln!("note: the report cannot go into the dataset ({e:#}); writing it to {} instead", fallback.display());
    fallback
}
