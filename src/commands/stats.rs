//! `arsynth stats DATASET`: the distribution of a dataset's objects (`stats`), written as
//! `stats.json` and a sheet of histograms; its headline figures printed.

use crate::io::layout::STATS_DIR;
use crate::stats;
use crate::words::plural;
use anyhow::Result;
use std::path::PathBuf;

/// `arsynth stats`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct StatsOptions {
    /// Dataset folder written by `generate` (finished, or still being made: its finished units).
    pub dataset: PathBuf,
    /// Folder for stats.json and stats.png [default: DATASET/stats].
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The whole command; what to print.
pub fn command(o: &StatsOptions) -> Result<String> {
    let s = stats::collect(&o.dataset)?;
    let out = o.out.clone().unwrap_or_else(|| o.dataset.join(STATS_DIR));
    let title = format!("{}: {} in {}", o.dataset.display(), plural(s.objects, "object"), plural(s.frames, "frame"));
    stats::write(&s, &out, &title)?;
    let h = |name: &str| &s.histograms[name];
    let mut text = format!(
        "{} ({} placed) in {}: camera distance median {:.2} m (5–95 %: {:.2}–{:.2}), box area median {:.1} % of the frame, elevation median {:.0}°, visibility median {:.2}, {:.0} % truncated",
        plural(s.objects, "object"),
        s.instances,
        plural(s.frames, "frame"),
        h("camera_distance").median,
        h("camera_distance").p05,
        h("camera_distance").p95,
        100.0 * h("box_area").median,
        h("elevation").median,
        h("visibility").median,
        100.0 * s.truncated_share
    );
    text +=
        &format!(", {:.0} % partly hidden ({}–{} visible)", 100.0 * s.partly_hidden_share, stats::PARTLY_HIDDEN.0, stats::PARTLY_HIDDEN.1);
    if s.paired_instances > 0 {
        text += &format!(", {} of the {} placed in pairs", s.paired_instances, s.instances);
    }
    if let Some(u) = &s.unfinished {
        text += &format!("\nnote: the dataset is unfinished ({u}): these are its finished units");
    }
    Ok(format!("{text}\nwrote {} and {}", out.join(stats::JSON_FILE).display(), out.join(stats::SHEET_FILE).display()))
}
