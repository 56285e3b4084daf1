//! `arsynth generate`, the Synthetic-3D job: load and validate every input, plan the
//! sequences, stream the frames (`scheduler`) through the renderers (`renderers`), then write
//! the Objectron export if asked for and the manifest last.

mod scheduler;

use crate::config::{Config, TargetsKind};
use crate::io::fs::{ensure_writable_dir, folder_size, write_atomic};
use crate::io::layout::{sequence_dir, MANIFEST_FILE};
use crate::output::manifest::Manifest;
use crate::output::objectron;
use crate::plan::{self, load, Job};
use crate::render::GpuContext;
use crate::rendering::Renderers;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The command line's choices; each `Some` overrides the config.
#[derive(Clone, Debug, Default)]
pub struct GenerateOptions {
    /// TOML config; `None`: the bundled defaults.
    pub config: Option<PathBuf>,
    pub out: Option<PathBuf>,
    pub seed: Option<u64>,
    pub threads: Option<usize>,
    pub targets: Option<TargetsKind>,
    /// Also write the Objectron export.
    pub objectron: bool,
    pub progress: bool,
}

impl GenerateOptions {
    /// The config with the command line's overrides applied.
    pub fn config(&self) -> Result<Config> {
        let mut config = Config::load_or_bundled(self.config.as_deref())?;
        if let Some(t) = self.targets {
            config.output.targets = t;
        }
        if self.objectron {
            config.output.objectron.export = true;
        }
        if let Some(s) = self.seed {
            config.seed = s;
        }
        if let Some(t) = self.threads {
            config.threads = t;
        }
        if let Some(out) = &self.out {
            config.out = out.clone();
        }
        Ok(config)
    }
}

/// Stage timings, milliseconds summed over frames.
#[derive(Clone, Debug, Default)]
pub struct StageTimes {
    pub decode: f64,
    pub render: f64,
    pub readback: f64,
    pub composite_labels: f64,
    pub encode: f64,
    pub write: f64,
}

#[derive(Clone, Debug)]
pub struct Summary {
    pub out: PathBuf,
    pub frames: usize,
    pub objects: usize,
    pub seconds: f64,
    pub bytes: u64,
    pub adapter: String,
    pub placement_ms: f64,
    pub stages: StageTimes,
}

impl Summary {
    pub fn fps(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mb = self.bytes as f64 / (1024.0 * 1024.0);
        let size = if mb >= 1024.0 { format!("{:.2} GiB", mb / 1024.0) } else { format!("{mb:.1} MiB") };
        write!(
            f,
            "wrote {} frames, {} labelled objects to {} in {:.1} s ({:.1} frames/s), {size}; adapter {}",
            self.frames,
            self.objects,
            self.out.display(),
            self.seconds,
            self.fps(),
            self.adapter
        )
    }
}

/// The whole command: config, inputs (warnings on stderr), plan, run; the summary.
pub fn command(opts: &GenerateOptions) -> Result<String> {
    let config = opts.config()?;
    let out = config.out.clone();
    ensure_writable_dir(&out)?;
    let inputs = load::inputs(&config)?;
    for w in &inputs.warnings {
        eprintln!("warning: {w}");
    }
    let job = plan::plan(config, inputs.scenes, inputs.meshes, inputs.warnings)?;
    Ok(run(job, &out, opts.progress)?.to_string())
}

/// Runs the job into `out`, a writable folder. `progress` shows a bar on stderr.
pub fn run(job: Job, out: &Path, progress: bool) -> Result<Summary> {
    let job = Arc::new(job);
    let backends = job.config.render.backend.backends();
    let mut renderers = Renderers::new(GpuContext::new(backends)?, backends);
    let adapter = renderers.adapter.clone();
    // A dataset already here is incomplete from now until this run writes its manifest.
    let old_manifest = out.join(MANIFEST_FILE);
    if old_manifest.exists() {
        std::fs::remove_file(&old_manifest).with_context(|| format!("removing the old {}", old_manifest.display()))?;
        log::warn!("{} held a dataset; its files are overwritten where they coincide", out.display());
    }
    let start = Instant::now();
    for plan in &job.sequences {
        let dir = sequence_dir(out, &job.scene_of(plan).name, &plan.name);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let bar = progress_bar(job.frame_count(), progress);
    bar.println(format!("adapter: {} ({}, {})", adapter.name, adapter.backend, adapter.device_type));
    let streamed = scheduler::stream(&job, out, &mut renderers, &bar);
    bar.finish_and_clear();
    let streamed = streamed.map_err(|e| {
        e.context(format!("generation into {} stopped; {MANIFEST_FILE} was not written, so the dataset is incomplete", out.display()))
    })?;

    let mut manifest = Manifest::of_job(&job, adapter.clone(), streamed.objects);
    let export = &job.config.output.objectron;
    if export.export {
        let categories = job.meshes.iter().map(|m| (m.id.clone(), m.category.clone())).collect();
        let t = Instant::now();
        let s = objectron::export(out, &manifest.sequences, &categories, export.shard_frames)
            .with_context(|| format!("Objectron export into {}; {MANIFEST_FILE} was not written", out.display()))?;
        log::info!("Objectron export: {} frames in {:.1} s", s.frames, t.elapsed().as_secs_f64());
        manifest.objectron = Some(s);
    }
    let json = serde_json::to_vec_pretty(&manifest).context("serializing the manifest")?;
    write_atomic(&out.join(MANIFEST_FILE), &json)?;
    Ok(Summary {
        out: out.to_path_buf(),
        frames: job.frame_count(),
        objects: streamed.objects,
        seconds: start.elapsed().as_secs_f64(),
        bytes: folder_size(out),
        adapter: format!("{} ({}, {})", adapter.name, adapter.backend, adapter.device_type),
        placement_ms: job.placement_ms,
        stages: streamed.stages,
    })
}

fn progress_bar(frames: usize, show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(frames as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} frames  {per_sec}  eta {eta}")
            .expect("valid template"),
    );
    bar
}
