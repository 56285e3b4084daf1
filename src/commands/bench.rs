//! `arsynth bench`: the whole generate pipeline on a fixed workload (640×480 bundled scene,
//! 3 shoes, every output), printing frames/s and per-stage milliseconds per frame.

use super::generate::{self, Summary};
use crate::check::model::{ReferenceModel, CROP_SIZE};
use crate::check::{self, reference, CheckOptions};
use crate::config::{Config, MeshEntry};
use crate::plan::{self, load};
use crate::products::mobilepose::DecoderConfig;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `arsynth bench`: the command line's choices.
#[derive(Clone, Debug, clap::Args)]
pub struct BenchOptions {
    /// Frames to generate and time.
    #[arg(long, default_value_t = 120)]
    pub frames: usize,
    /// Shoes per frame (placement may fit fewer on the scene's planes: see the labelled count).
    #[arg(long, default_value_t = 3)]
    pub objects: usize,
    /// Mesh to use for the objects [default: the bundled ~23k-triangle shoe].
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Encoder threads, 0 = all cores.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// TOML config to time (its scene and settings) [default: the bundled defaults].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Then time `check` on the frames written (self-consistency frames/s).
    #[arg(long)]
    pub check: bool,
    /// With --check: also time the reference model (crops/s).
    #[arg(long, requires = "check")]
    pub model: Option<PathBuf>,
    #[command(flatten)]
    pub cache: super::cache_args::MeshCacheArgs,
}

/// The whole command: the workload (its figures printed as soon as they are known), then
/// `check` when asked; what is left to print.
pub fn command(opts: &BenchOptions) -> Result<String> {
    let (summary, workload, dataset) = run(opts)?;
    let report = report(&summary, &workload);
    if !opts.check {
        return Ok(report);
    }
    println!("{report}");
    check(dataset.path(), opts.model.as_deref())
}

/// What the report says of the workload besides the run's summary.
pub(crate) struct Workload {
    /// Of the first mesh, in full.
    pub triangles: usize,
    pub lod_max_error_px: f32,
    /// CPU every thread of the process spent in the run (start-up included), milliseconds.
    pub process_cpu_ms: f64,
}

/// Runs the workload; returns the summary, the workload and the (temporary) dataset it wrote.
pub(crate) fn run(opts: &BenchOptions) -> Result<(Summary, Workload, tempfile::TempDir)> {
    let mut config = Config::load_or_bundled(opts.config.as_deref())?;
    if let Some(mesh) = &opts.mesh {
        config.meshes = vec![MeshEntry { path: mesh.clone(), weight: 1.0, overrides: Default::default() }];
    }
    config.sequences.objects = [opts.objects, opts.objects];
    config.threads = opts.threads;
    config.validate().context("bench --objects")?;
    let out = tempfile::Builder::new().prefix("arsynth-bench").tempdir()?;
    let inputs = load::inputs(&config, opts.cache.open(None)?)?;
    // As many sequences of the first scene as the frame count needs.
    let scene_frames = inputs.scenes[0].frames.len().max(1);
    config.scenes.truncate(1);
    let scenes = inputs.scenes.into_iter().take(1).collect();
    config.sequences.frames = opts.frames.min(scene_frames);
    config.sequences.per_scene = opts.frames.div_ceil(scene_frames).max(1);
    let mut workload =
        Workload { triangles: inputs.catalog.meshes[0].triangles, lod_max_error_px: config.render.lod_max_error_px, process_cpu_ms: 0.0 };
    let job = plan::plan(config, scenes, inputs.catalog, inputs.warnings)?;
    let cpu = crate::cpu_time::process_ms();
    let summary = generate::run(job, out.path(), true, true)?;
    workload.process_cpu_ms = crate::cpu_time::process_ms() - cpu;
    Ok((summary, workload, out))
}

pub(crate) fn report(s: &Summary, workload: &Workload) -> String {
    let per = |ms: f64| ms / s.frames.max(1) as f64;
    let st = &s.stages;
    format!(
        "adapter: {}\nframes: {}  objects labelled: {}  triangles per shoe: {} (drawn: {:.0} on average, render.lod_max_error_px = {})\n\
         end to end: {:.2} frames/s ({:.1} ms/frame wall)\n\
         per frame (ms): placement {:.3} | decode bg {:.2} | render {:.2} | readback {:.2} | composite+labels {:.2} | encode {:.2} | write {:.2}\n\
         (render and readback run on the calling thread; decode, composite, encode and write overlap them on other threads)\n\
         {}\n\
         {}",
        s.adapter,
        s.frames,
        s.objects,
        workload.triangles,
        st.triangles_drawn as f64 / st.objects_drawn.max(1) as f64,
        workload.lod_max_error_px,
        s.fps(),
        s.seconds * 1e3 / s.frames.max(1) as f64,
        per(s.placement_ms),
        per(st.decode),
        per(st.render),
        per(st.readback),
        per(st.composite_labels),
        per(st.encode),
        per(st.write),
        pass_times(st),
        cpu_times(s, workload),
    )
}

/// Thread CPU per stage per frame, and what they leave of the process's CPU: the
/// rasterizer's and the driver's threads (on a software adapter, the rendering itself).
fn cpu_times(s: &Summary, workload: &Workload) -> String {
    let n = s.frames.max(1) as f64;
    let stages = s.stages.cpu.named();
    let sum: f64 = stages.iter().map(|(_, ms)| ms).sum();
    let each: Vec<String> = stages.iter().map(|(name, ms)| format!("{name} {:.2}", ms / n)).collect();
    format!(
        "thread CPU per frame (ms-core): {} | sum {:.1}\nprocess CPU per frame (ms-core, every thread): {:.1}; {:.1} outside those stages (rasterizer and driver threads, start-up)",
        each.join(" | "),
        sum / n,
        workload.process_cpu_ms / n,
        (workload.process_cpu_ms - sum) / n
    )
}

/// The GPU's time per pass, per frame, or why there is none.
fn pass_times(st: &crate::commands::generate::StageTimes) -> String {
    if st.timed_frames == 0 {
        return "GPU ms per pass: not offered by this adapter (it needs TIMESTAMP_QUERY and TIMESTAMP_QUERY_INSIDE_ENCODERS, which lavapipe and llvmpipe have)".into();
    }
    let n = st.timed_frames as f64;
    let each: Vec<String> =
        crate::render::Pass::ALL.iter().zip(&st.passes).map(|(pass, ms)| format!("{} {:.2}", pass.name(), ms / n)).collect();
    format!("GPU ms per pass ({} frames timed): {} | sum {:.2}", st.timed_frames, each.join(" | "), st.passes.iter().sum::<f64>() / n)
}

/// Times `check` on a dataset: self-consistency alone (frames/s), then with a reference
/// model (objects/s end to end, and single-thread inference ms per crop).
pub(crate) fn check(dataset: &Path, model: Option<&Path>) -> Result<String> {
    let report_dir = tempfile::Builder::new().prefix("arsynth-bench-check").tempdir()?;
    let opts = |model: Option<&Path>| CheckOptions {
        model: model.map(Path::to_path_buf),
        report_dir: report_dir.path().to_path_buf(),
        reference: reference::Options { min_pixels: 100, decoder: DecoderConfig::default() },
    };
    let plain = check::run(dataset, check::dataset::dataset_frames(dataset)?, &opts(None), false)?;
    let s = &plain.summary;
    let mut text = format!(
        "check, self-consistency + EPnP round trip: {} frames, {} objects in {:.2} s: {:.0} frames/s ({} violations)",
        s.frames, s.objects, s.seconds, s.frames_per_second, s.violations
    );
    if let Some(model) = model {
        let with = check::run(dataset, check::dataset::dataset_frames(dataset)?, &opts(Some(model)), false)?;
        let m = with.summary.model.as_ref().expect("a model summary");
        text += &format!(
            "\ncheck with {}: {} crops in {:.2} s: {:.1} crops/s end to end (crop, inference, EPnP, all checks; {} threads)",
            model.display(),
            m.detected,
            with.summary.seconds,
            m.detected as f64 / with.summary.seconds,
            rayon::current_num_threads()
        );
        if let ReferenceModel::TwoStage(two) = ReferenceModel::load(model)? {
            let crop = vec![0.5f32; CROP_SIZE * CROP_SIZE * 3];
            two.infer(&crop)?;
            let n = 30;
            let t = Instant::now();
            for _ in 0..n {
                two.infer(&crop)?;
            }
            let ms = t.elapsed().as_secs_f64() * 1e3 / n as f64;
            text += &format!("\ninference alone, one thread: {ms:.1} ms per crop ({:.1} crops/s)", 1e3 / ms);
        }
    }
    Ok(text)
}
