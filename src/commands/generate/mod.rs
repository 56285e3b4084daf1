//! `arsynth generate`, the Synthetic-3D job. A dataset is an ordered list of units, one per
//! sequence; this process makes the units of its shard (`--shard I/N` or the array job's
//! environment) that no journal records as finished (`dataset`), streaming their frames
//! (`scheduler`) through the renderers and journaling each finished sequence. A one-process
//! run then merges (the manifest, the Objectron export); shards are merged by `arsynth merge`.

mod dataset;
mod scheduler;

use crate::config::{Config, TargetsKind};
use crate::io::fs::{ensure_writable_dir, folder_size};
use crate::io::journal::{Header, Journal, UnitRecord};
use crate::io::layout::{sequence_dir, MANIFEST_FILE};
use crate::io::prior::{self, ThisRun};
use crate::output::manifest::RunInputs;
use crate::plan::{self, load, Job, UnitRef};
use crate::render::GpuContext;
use crate::rendering::{Renderers, UploadStats};
use crate::scene::Scene;
use crate::shard::{self, Shard};
use crate::signals::StopFlag;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// The journal kind of a Synthetic-3D dataset.
pub const KIND: &str = crate::io::journal::GENERATE_KIND;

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
    /// Also write the BOP export.
    pub bop: bool,
    pub progress: bool,
    /// This process's shard; `None`: from the environment, else the whole dataset.
    pub shard: Option<Shard>,
    /// The shard count for engines that give only an index (Kubernetes Indexed Jobs).
    pub shards: Option<usize>,
    /// Only say how many units and frames the dataset and this shard have.
    pub dry_run: bool,
    /// Replace a dataset made with another config (or tool version) in the folder.
    pub overwrite: bool,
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
        if self.bop {
            config.output.bop = true;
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
    /// GPU ms per pass ([`crate::render::timing::PASSES`]) summed over the frames that
    /// were timed, and how many were (none where the adapter cannot time passes).
    pub passes: Vec<f64>,
    pub timed_frames: usize,
    /// Objects drawn and the triangles drawn for them (at their levels of detail).
    pub objects_drawn: usize,
    pub triangles_drawn: u64,
    pub composite_labels: f64,
    pub encode: f64,
    pub write: f64,
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct Summary {
    pub out: PathBuf,
    pub shard: Shard,
    /// Frames and sequences written by this run.
    pub frames: usize,
    pub sequences: usize,
    /// Sequences of this shard an earlier run had finished.
    pub skipped: usize,
    pub objects: usize,
    pub seconds: f64,
    pub bytes: u64,
    pub adapter: String,
    pub placement_ms: f64,
    pub stages: StageTimes,
    /// Mesh uploads and frees within `render.mesh_memory_mb`.
    pub uploads: UploadStats,
    /// What the merge said, when this run merged.
    pub merged: Option<String>,
}

impl Summary {
    /// A run that found nothing left to do.
    fn nothing(out: &Path, shard: Shard) -> Summary {
        Summary {
            out: out.to_path_buf(),
            shard,
            frames: 0,
            sequences: 0,
            skipped: 0,
            objects: 0,
            seconds: 0.0,
            bytes: folder_size(out),
            adapter: "none (nothing to render)".into(),
            placement_ms: 0.0,
            stages: StageTimes::default(),
            uploads: UploadStats::default(),
            merged: None,
        }
    }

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
            "wrote {} frames ({} sequence{}), {} labelled objects to {} in {:.1} s ({:.1} frames/s), {size}; adapter {}",
            self.frames,
            self.sequences,
            if self.sequences == 1 { "" } else { "s" },
            self.objects,
            self.out.display(),
            self.seconds,
            self.fps(),
            self.adapter
        )?;
        if self.skipped > 0 {
            write!(f, "; {} sequences were already finished and checked, so skipped", self.skipped)?;
        }
        let u = &self.uploads;
        if u.evictions > 0 {
            let peak = u.peak_bytes as f64 / (1024.0 * 1024.0);
            write!(f, "; meshes uploaded {} times, {} freed for the memory budget (peak {peak:.0} MiB)", u.uploads, u.evictions)?;
        }
        if u.for_variants > 0 {
            write!(f, "; {} variants' materials added to meshes on the GPU", u.for_variants)?;
        }
        match &self.merged {
            Some(m) => write!(f, "\n{m}"),
            None => write!(f, "\nshard {} done; run `arsynth merge {}` once every shard has finished", self.shard, self.out.display()),
        }
    }
}

/// The whole command: config, shard, inputs (warnings on stderr), what earlier runs
/// finished, plan, run, and for a one-process run the merge; the summary.
pub fn command(opts: &GenerateOptions) -> Result<String> {
    let config = opts.config()?;
    let resolved = shard::resolve(opts.shard, opts.shards, |k| std::env::var(k).ok())?;
    eprintln!("shard {} ({})", resolved.shard, resolved.source);
    // Opening the GPU takes as long as loading a mesh: one beside the other.
    let gpu = (!opts.dry_run).then(|| OpeningGpu::start(config.render.backend.backends()));
    let inputs = load::inputs(&config)?;
    for w in &inputs.warnings {
        eprintln!("warning: {w}");
    }
    let units = plan::units(&config, &inputs.scenes);
    if opts.dry_run {
        return Ok(dry_run(&config, &inputs.scenes, &units, resolved.shard));
    }
    let out = config.out.clone();
    ensure_writable_dir(&out)?;
    let stop = StopFlag::on_signals().context("installing the SIGTERM handler")?;
    let (config_value, read_inputs) = (dataset::config_value(&config)?, dataset::read_inputs(&config, &inputs)?);
    let this_run = ThisRun {
        kind: KIND,
        config: &config_value,
        inputs: &read_inputs,
        shard: resolved.shard,
        overwrite: opts.overwrite,
        merged: &dataset::MERGED,
    };
    let prior = prior::read(&out, &this_run)?;
    for note in &prior.notes {
        eprintln!("note: {note}");
    }
    let todo: Vec<usize> = (0..units.len()).filter(|&u| resolved.shard.owns(u) && !prior.done.contains(&u)).collect();
    if todo.is_empty() && !(0..units.len()).any(|u| resolved.shard.owns(u)) {
        eprintln!("note: shard {} has no units (the dataset has {}); nothing to do", resolved.shard, units.len());
    }
    let skipped = (0..units.len()).filter(|&u| resolved.shard.owns(u)).count() - todo.len();
    if !todo.is_empty() {
        prior::invalidate_merged(&out, &dataset::MERGED)?;
    }
    let mut summary = if todo.is_empty() {
        Summary::nothing(&out, resolved.shard)
    } else {
        let job = plan::plan_units(config, inputs.scenes, inputs.meshes, inputs.warnings, &todo)?;
        let gpu = gpu.expect("opened unless a dry run");
        run_shard(
            job,
            gpu,
            &out,
            ShardRun { shard: resolved.shard, units: units.len(), kept: prior.kept, progress: opts.progress, time_passes: false },
            &stop,
        )?
    };
    summary.skipped = skipped;
    if resolved.shard.count == 1 {
        summary.merged = Some(super::merge::merge_generate(&out, false, opts.progress)?);
    }
    Ok(summary.to_string())
}

/// `--dry-run`: the dataset's and this shard's units and frames.
fn dry_run(config: &Config, scenes: &[Scene], units: &[UnitRef], shard: Shard) -> String {
    let frames = |u: &UnitRef| plan::sequence_frames(config, &scenes[u.scene], u.sequence).len();
    let total: usize = units.iter().map(frames).sum();
    let mine: Vec<&UnitRef> = units.iter().enumerate().filter(|(i, _)| shard.owns(*i)).map(|(_, u)| u).collect();
    let my_frames: usize = mine.iter().map(|u| frames(u)).sum();
    format!(
        "{} units (one per sequence: {} scenes × {} sequences), {total} frames; shard {shard}: {} units, {my_frames} frames",
        units.len(),
        scenes.len(),
        config.sequences.per_scene,
        mine.len()
    )
}

/// Runs the whole dataset into `out` (a writable folder) in this process, then merges.
/// `progress` shows a bar on stderr; `time_passes` times each GPU pass (`bench`).
pub fn run(job: Job, out: &Path, progress: bool, time_passes: bool) -> Result<Summary> {
    let run = ShardRun { shard: Shard::WHOLE, units: job.sequences.len(), kept: Vec::new(), progress, time_passes };
    let gpu = OpeningGpu::start(job.config.render.backend.backends());
    let mut summary = run_shard(job, gpu, out, run, &StopFlag::default())?;
    summary.merged = Some(super::merge::merge_generate(out, false, progress)?);
    Ok(summary)
}

/// The GPU device being opened on its own thread. Dropped unused (an input error, nothing
/// to do), it still waits for the thread: a process must not exit inside the driver.
struct OpeningGpu(Option<std::thread::JoinHandle<Result<GpuContext>>>);

impl OpeningGpu {
    fn start(backends: wgpu::Backends) -> OpeningGpu {
        OpeningGpu(Some(std::thread::spawn(move || GpuContext::new(backends))))
    }

    fn wait(mut self) -> Result<GpuContext> {
        let thread = self.0.take().expect("waited for once");
        thread.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
    }
}

impl Drop for OpeningGpu {
    fn drop(&mut self) {
        if let Some(thread) = self.0.take() {
            let _ = thread.join();
        }
    }
}

/// One shard's run: which shard, how many units the dataset has, the units of this shard an
/// earlier run finished (kept in its journal).
struct ShardRun {
    shard: Shard,
    units: usize,
    kept: Vec<UnitRecord>,
    progress: bool,
    /// GPU time per pass in the summary (`bench`).
    time_passes: bool,
}

/// Renders the job's sequences into `out`, journaling each finished one.
fn run_shard(job: Job, gpu: OpeningGpu, out: &Path, run: ShardRun, stop: &StopFlag) -> Result<Summary> {
    let start = Instant::now();
    let job = Arc::new(job);
    let mut renderers = Renderers::new(gpu.wait()?, job.config.render.backend.backends());
    renderers.time_passes = run.time_passes;
    let adapter = renderers.adapter.clone();
    let inputs = serde_json::to_value(RunInputs::of(&job, adapter.clone())).context("serializing the run's inputs")?;
    let header = Header::new(KIND, run.shard, run.units, dataset::config_value(&job.config)?, inputs);
    let mut journal = Journal::start(out, header, run.kept)?;
    for plan in &job.sequences {
        let dir = sequence_dir(out, &job.scene_of(plan).name, &plan.name);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        prior::remove_partial_files(&dir, |_| true)?;
    }
    let bar = progress_bar(job.frame_count(), run.progress);
    bar.println(format!("adapter: {} ({}, {})", adapter.name, adapter.backend, adapter.device_type));
    let streamed = scheduler::stream(&job, out, &mut renderers, &bar, &mut journal, stop);
    bar.finish_and_clear();
    let streamed = streamed.map_err(|e| {
        e.context(format!(
            "generation into {} stopped; the dataset is incomplete (no {MANIFEST_FILE}); the journal records every finished sequence, so the same command resumes",
            out.display()
        ))
    })?;
    journal.finish()?;
    Ok(Summary {
        out: out.to_path_buf(),
        shard: run.shard,
        frames: streamed.frames,
        sequences: job.sequences.len(),
        skipped: 0,
        objects: streamed.objects,
        seconds: start.elapsed().as_secs_f64(),
        bytes: folder_size(out),
        adapter: format!("{} ({}, {})", adapter.name, adapter.backend, adapter.device_type),
        placement_ms: job.placement_ms,
        stages: streamed.stages,
        uploads: renderers.upload_stats(),
        merged: None,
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
