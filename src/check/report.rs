//! `report.json` (everything) and `report.html` (summary table, AP-vs-IoU plot, flagged
//! items, the 20 worst objects as thumbnails with label and prediction drawn).

use super::model::crop::{self, CropWindow};
use super::model::CROP_SIZE;
use super::{ObjectReport, Report};
use crate::conventions::BOX_EDGES;
use crate::draw::draw_line;
use crate::geometry::metrics::ApSummary;
use crate::io::fs::write_atomic;
use crate::products::labels::FrameLabels;
use anyhow::{Context, Result};
use glam::DVec2;
use image::RgbImage;
use std::fmt::Write as _;
use std::path::Path;

const WORST: usize = 20;
const LABEL_COLOUR: [u8; 3] = [40, 220, 60];
const PREDICTION_COLOUR: [u8; 3] = [240, 40, 200];

/// The report's files in its folder.
pub(crate) const JSON_FILE: &str = "report.json";
pub(crate) const HTML_FILE: &str = "report.html";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Objects ordered worst first: by model IoU when there is a model; else by flags, then the
/// weaker of the NOCS and depth pass rates, then the EPnP round trip, each placed object
/// (its sequence and id) once, at its worst frame: a dataset without a fault would otherwise
/// show one perfect shoe in twenty frames.
fn worst(report: &Report) -> Vec<&ObjectReport> {
    let flagged = |o: &ObjectReport| report.flags.iter().filter(|f| f.object == Some(o.id) && f.frame == o.frame).count();
    let mut v: Vec<&ObjectReport> = report.objects.iter().collect();
    if report.summary.model.is_some() {
        v.retain(|o| o.prediction.is_some());
        v.sort_by(|a, b| a.prediction.as_ref().unwrap().iou_oracle.total_cmp(&b.prediction.as_ref().unwrap().iou_oracle));
    } else {
        let pass = |o: &ObjectReport| o.consistency.nocs_pass.min(o.consistency.depth_pass);
        v.sort_by(|a, b| {
            flagged(b)
                .cmp(&flagged(a))
                .then(pass(a).total_cmp(&pass(b)))
                .then(a.consistency.epnp_iou.unwrap_or(0.0).total_cmp(&b.consistency.epnp_iou.unwrap_or(0.0)))
                .then(a.frame.cmp(&b.frame))
        });
        let mut seen = std::collections::HashSet::new();
        v.retain(|o| seen.insert((Path::new(&o.frame).parent().map(Path::to_path_buf), o.id)));
    }
    v.truncate(WORST);
    v
}

/// A 224×224 crop around the object with the label (green) and prediction (magenta).
fn thumbnail(dataset: &Path, o: &ObjectReport) -> Result<RgbImage> {
    let labels_path = dataset.join(&o.frame);
    let labels: FrameLabels =
        serde_json::from_slice(&std::fs::read(&labels_path)?).with_context(|| format!("reading {}", labels_path.display()))?;
    let label = labels.objects.iter().find(|l| l.id == o.id).context("object vanished from its labels")?;
    let rgb_path = labels_path.parent().unwrap().join(&labels.image.file);
    let img = image::open(&rgb_path).with_context(|| format!("reading {}", rgb_path.display()))?.to_rgb8();
    let window = match o.prediction.as_ref().and_then(|p| p.crop) {
        Some([x, y, side]) => CropWindow { origin: DVec2::new(x, y), side },
        None => CropWindow::around(if label.pixels > 0 { label.bbox_mask } else { label.bbox_projected }),
    };
    let pixels = crop::crop(&img, &window);
    let mut thumb = RgbImage::from_fn(CROP_SIZE as u32, CROP_SIZE as u32, |x, y| {
        let i = (y as usize * CROP_SIZE + x as usize) * 3;
        image::Rgb([0, 1, 2].map(|c| (pixels[i + c] * 255.0).round() as u8))
    });
    let mut draw = |kp: &[[f64; 2]], colour: [u8; 3]| {
        let to_crop = |p: [f64; 2]| window.to_crop(DVec2::from_array(p)).to_array();
        for [a, b] in BOX_EDGES {
            draw_line(&mut thumb, to_crop(kp[a]), to_crop(kp[b]), colour, 2);
        }
    };
    draw(&label.keypoints_2d, LABEL_COLOUR);
    if let Some(p) = &o.prediction {
        draw(&p.keypoints_2d, PREDICTION_COLOUR);
    }
    Ok(thumb)
}

/// AP against IoU threshold as an inline SVG.
fn ap_plot(curves: &[(&str, &ApSummary, &str)]) -> String {
    let (w, h, pad) = (420.0, 260.0, 40.0);
    let x = |t: f64| pad + t * (w - 1.5 * pad);
    let y = |ap: f64| h - pad - ap * (h - 1.5 * pad);
    let mut s = format!(r#"<svg width="{w}" height="{h}" viewBox="0 0 {w} {h}" xmlns="http://www.w3.org/2000/svg" font-size="11">"#);
    for i in 0..=4 {
        let v = i as f64 / 4.0;
        let _ = write!(
            s,
            r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#ddd"/><text x="{}" y="{}" text-anchor="end">{v:.2}</text>"##,
            x(0.0),
            y(v),
            x(1.0),
            y(v),
            x(0.0) - 4.0,
            y(v) + 4.0
        );
        let _ = write!(s, r##"<text x="{}" y="{}" text-anchor="middle">{v:.2}</text>"##, x(v), y(0.0) + 16.0);
    }
    let _ = write!(
        s,
        r##"<text x="{}" y="{}" text-anchor="middle">3D IoU threshold</text><text x="12" y="{}" transform="rotate(-90 12 {})" text-anchor="middle">AP</text>"##,
        x(0.5),
        h - 4.0,
        y(0.5),
        y(0.5)
    );
    for (k, (name, ap, colour)) in curves.iter().enumerate() {
        let pts: Vec<String> = ap.curve.iter().map(|(t, a)| format!("{:.1},{:.1}", x(*t), y(*a))).collect();
        let _ = write!(s, r##"<polyline fill="none" stroke="{colour}" stroke-width="2" points="{}"/>"##, pts.join(" "));
        let _ = write!(
            s,
            r##"<text x="{}" y="{}" fill="{colour}">{} (AP@0.5 {:.3})</text>"##,
            x(0.55),
            20.0 + 14.0 * k as f64,
            esc(name),
            ap.ap_at_50
        );
    }
    s.push_str("</svg>");
    s
}

fn fmt_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("—".into(), |v| format!("{v:.digits$}"))
}

pub(crate) fn write(report: &Report, dataset: &Path, dir: &Path) -> Result<()> {
    let json = serde_json::to_vec_pretty(report).context("serializing the report")?;
    write_atomic(&dir.join(JSON_FILE), &json)?;
    let s = &report.summary;
    let mut html = String::new();
    let _ = write!(
        html,
        r#"<!doctype html><html><head><meta charset="utf-8"><title>arsynth check: {ds}</title><style>
body{{font-family:system-ui,sans-serif;margin:24px;color:#222;max-width:1100px}} table{{border-collapse:collapse;margin:8px 0 20px}}
td,th{{border:1px solid #ccc;padding:4px 10px;text-align:left;vertical-align:top}} th{{background:#f4f4f4}}
.ok{{color:#187a2f;font-weight:600}} .bad{{color:#b00020;font-weight:600}} .grid{{display:flex;flex-wrap:wrap;gap:12px}}
.cell{{width:224px;font-size:12px}} .cell img{{display:block;border:1px solid #999}} code{{background:#f4f4f4;padding:0 3px}}
</style></head><body><h1>arsynth check</h1><p>Dataset <code>{ds}</code></p>"#,
        ds = esc(&s.dataset)
    );
    summary_table(&mut html, s);
    flagged_table(&mut html, report);
    worst_objects(&mut html, report, dataset, dir)?;
    html.push_str("<p>All numbers per object are in <code>report.json</code>.</p></body></html>");
    write_atomic(&dir.join(HTML_FILE), html.as_bytes())
}

/// The summary table, and the AP plot with a model.
fn summary_table(html: &mut String, s: &super::Summary) {
    let verdict = if s.violations == 0 {
        r#"<span class="ok">no self-consistency violations</span>"#
    } else {
        r#"<span class="bad">self-consistency violations found</span>"#
    };
    let _ = write!(html, "<h2>Summary: {verdict}</h2><table>");
    let mut row = |k: &str, v: String| {
        let _ = write!(html, "<tr><th>{}</th><td>{}</td></tr>", esc(k), v);
    };
    row("frames", s.frames.to_string());
    row("objects", s.objects.to_string());
    row("violations", s.violations.to_string());
    for (reason, n) in &s.violations_by_reason {
        row(&format!("  {reason}"), n.to_string());
    }
    row(
        "EPnP round trip (labelled keypoints → box, oracle scale): min / mean 3D IoU",
        format!("{} / {}", fmt_opt(s.epnp_round_trip_min_iou, 6), fmt_opt(s.epnp_round_trip_mean_iou, 6)),
    );
    row("check speed", format!("{:.1} s, {:.0} frames/s", s.seconds, s.frames_per_second));
    if let Some(m) = &s.model {
        row("reference model", format!("<code>{}</code> ({})", esc(&m.model), esc(&m.kind)));
        row("objects evaluated / with a prediction", format!("{} / {}", m.evaluated, m.detected));
        row("AP@0.5 3D IoU, oracle scale", format!("{:.3}", m.ap_oracle_scale.ap_at_50));
        row("AP@0.5 3D IoU, plane scale", format!("{:.3}", m.ap_plane_scale.ap_at_50));
        row("mean AP over IoU 0…1 (oracle / plane)", format!("{:.3} / {:.3}", m.ap_oracle_scale.mean_ap, m.ap_plane_scale.mean_ap));
        row("mean 2D keypoint error (normalized), as labelled", format!("{:.4}", m.mean_error_2d));
        row("mean 2D keypoint error, modulo box symmetries", format!("{:.4}", m.mean_error_2d_symmetric));
        row(
            "median azimuth / elevation error",
            format!("{}° / {}°", fmt_opt(m.median_azimuth_error_deg, 1), fmt_opt(m.median_elevation_error_deg, 1)),
        );
        row("mean presence score", format!("{:.3}", m.mean_score));
    }
    html.push_str("</table>");
    if let Some(m) = &s.model {
        bucket_table(html, "By camera distance (m)", &m.by_distance);
        bucket_table(html, "By on-screen size (mask box, share of the frame)", &m.by_box_area);
        html.push_str("<h2>AP against 3D IoU threshold</h2>");
        html.push_str(&ap_plot(&[("oracle scale", &m.ap_oracle_scale, "#1f77b4"), ("plane scale", &m.ap_plane_scale, "#ff7f0e")]));
    }
}

/// The model's agreement per bucket: a row each.
fn bucket_table(html: &mut String, title: &str, buckets: &[super::Bucket]) {
    let _ = write!(
        html,
        "<h2>{}</h2><table><tr><th>range</th><th>objects</th><th>predicted</th><th>recovered at 3D IoU ≥ 0.5</th><th>AP@0.5</th><th>mean 2D error</th></tr>",
        esc(title)
    );
    for b in buckets {
        let hi = if b.range[1].is_finite() { format!("{}", b.range[1]) } else { "∞".into() };
        let _ = write!(
            html,
            "<tr><td>{}–{hi}</td><td>{}</td><td>{}</td><td>{:.0} %</td><td>{:.3}</td><td>{}</td></tr>",
            b.range[0],
            b.evaluated,
            b.detected,
            100.0 * b.recovered_at_50,
            b.ap_at_50,
            fmt_opt(b.mean_error_2d, 4)
        );
    }
    html.push_str("</table>");
}

/// The flagged items, the first 500 of them.
fn flagged_table(html: &mut String, report: &Report) {
    let _ = write!(html, "<h2>Flagged items ({})</h2>", report.flags.len());
    if report.flags.is_empty() {
        html.push_str("<p>None.</p>");
    } else {
        html.push_str("<table><tr><th>frame</th><th>object</th><th>reason</th><th>detail</th></tr>");
        for f in report.flags.iter().take(500) {
            let _ = write!(
                html,
                "<tr><td>{}</td><td>{}</td><td><code>{}</code></td><td>{}</td></tr>",
                esc(&f.frame),
                f.object.map_or("—".into(), |i| i.to_string()),
                f.reason.code(),
                esc(&f.detail)
            );
        }
        html.push_str("</table>");
        if report.flags.len() > 500 {
            html.push_str("<p>… the rest are in report.json.</p>");
        }
    }
}

/// Thumbnails of the worst objects, written into `dir/thumbs/`.
fn worst_objects(html: &mut String, report: &Report, dataset: &Path, dir: &Path) -> Result<()> {
    let s = &report.summary;
    let worst = worst(report);
    let (title, legend) = if s.model.is_some() {
        (
            "lowest 3D IoU with the model (oracle scale)",
            r#"<span style="color:#28dc3c">■</span> label &nbsp; <span style="color:#f028c8">■</span> model prediction"#,
        )
    } else {
        (
            "most flagged, then the lowest NOCS or depth pass rate, then the lowest EPnP round-trip IoU; each placed object once",
            r#"<span style="color:#28dc3c">■</span> label (no model was given: <code>check --model</code> adds its predictions)"#,
        )
    };
    let _ = write!(html, "<h2>The {} worst objects: {title}</h2><p>{legend}</p><div class=\"grid\">", worst.len());
    let thumbs = dir.join("thumbs");
    std::fs::create_dir_all(&thumbs).with_context(|| format!("creating {}", thumbs.display()))?;
    for (i, o) in worst.iter().enumerate() {
        let name = format!("thumbs/{i:02}.png");
        let caption = match &o.prediction {
            Some(p) => {
                format!("IoU {:.3} (plane {}), 2D err {:.4}, score {:.2}", p.iou_oracle, fmt_opt(p.iou_plane, 3), p.error_2d, p.score)
            }
            None => format!("EPnP IoU {}, NOCS pass {:.3}", fmt_opt(o.consistency.epnp_iou, 4), o.consistency.nocs_pass),
        };
        match thumbnail(dataset, o) {
            Ok(img) => {
                let mut png = Vec::new();
                img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).context("encoding a thumbnail")?;
                write_atomic(&dir.join(&name), &png)?;
                let _ = write!(
                    html,
                    r#"<div class="cell"><img src="{name}" width="224" height="224"><b>{}</b> id {}<br>{}</div>"#,
                    esc(&o.frame),
                    o.id,
                    esc(&caption)
                );
            }
            Err(e) => {
                let _ = write!(
                    html,
                    r#"<div class="cell"><b>{}</b> id {}<br>no thumbnail: {}</div>"#,
                    esc(&o.frame),
                    o.id,
                    esc(&format!("{e:#}"))
                );
            }
        }
    }
    html.push_str("</div>");
    Ok(())
}
