//! `arsynth generate`, the Synthetic-3D job. A dataset is an ordered list of units, one per
//! sequence; this process makes the units of its shard (`--shard I/N` or the array job's
//! environment) that no journal records as finished (`dataset`), streaming their frames
//! (`scheduler`) through the renderers and journaling each finished sequence. A one-process
//! run then merges (the manifest, the Objectron export); shards are merged by `arsynth merge`.

mod dataset;
pub(crate) use dataset::merge;
mod scheduler;
pub mod stream;

use super::shard_run::{self, BatchArgs, DatasetRun};
use crate::config::{BackendChoice, Config, SceneEntry, TargetsKind, WebDatasetConfig};
use crate::gpu_job::{Renderers, UploadStats};
use crate::io::earlier_runs;
use crate::io::fs::{ensure_writable_dir, folder_size};
use crate::io::journal::{Header, Journal, UnitRecord};
use crate::io::layout::{sequence_dir, MANIFEST_FILE};
use crate::output::manifest::RunInputs;
use crate::plan::{self, load, Job};
use crate::render::GpuContext;
use crate::scene::Scene;
use crate::shard::Shard;
use crate::signals::StopFlag;
use crate::words::{plural, were};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

pub(crate) use crate::output::manifest::GENERATE_JOB as JOB;

/// `arsynth generate`: the command line's choices; each one given overrides the config.
#[derive(Clone, Debug, Default, clap::Args)]
pub struct GenerateOptions {
    /// TOML config; every field has a default (docs/config.md) [default: the bundled scene and shoe].
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Dataset folder [default: the config's `out`, "out"].
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A scene folder to generate from instead of the config's `[[scenes]]` (e.g. one `import-capture` wrote); give it again for more.
    #[arg(long = "scene")]
    pub scenes: Vec<PathBuf>,
    /// Master seed [default: the config's `seed`, 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Sequences per scene [default: the config's `sequences.per_scene`, 2].
    #[arg(long)]
    pub sequences: Option<usize>,
    /// Frames per sequence, 0 = every frame of the scene [default: the config's `sequences.frames`, 24].
    #[arg(long)]
    pub frames: Option<usize>,
    /// Objects per sequence, N or MIN-MAX [default: the config's `sequences.objects`, 1-3].
    #[arg(long, value_parser = parse_objects)]
    pub objects: Option<[usize; 2]>,
    /// Encoder threads, 0 = all cores; outputs do not depend on it [default: the config's `threads`, 0].
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Also write training targets (sets `output.targets`).
    #[arg(long)]
    pub targets: Option<TargetsKind>,
    /// Also export Objectron annotations and TFRecords (sets `output.objectron.export`).
    #[arg(long)]
    pub objectron: bool,
    /// Also export WebDataset tar shards (sets `output.webdataset`, 1000 samples a shard unless the config says).
    #[arg(long)]
    pub webdataset: bool,
    /// Also export the dataset in the BOP-scenewise layout (sets `output.bop`).
    #[arg(long)]
    pub bop: bool,
    #[command(flatten)]
    pub batch: BatchArgs,
    #[command(flatten)]
    pub cache: super::cache_args::MeshCacheArgs,
}

/// `N` or `MIN-MAX`.
fn parse_objects(text: &str) -> std::result::Result<[usize; 2], String> {
    let number = |s: &str| s.trim().parse::<usize>().map_err(|e| format!("{text:?}: {e} (expected N or MIN-MAX, e.g. 2-4)"));
    match text.split_once('-') {
        Some((lo, hi)) => Ok([number(lo)?, number(hi)?]),
        None => number(text).map(|n| [n, n]),
    }
}

impl GenerateOptions {
    /// The config with the command line's overrides applied, validated.
    pub fn config(&self) -> Result<Config> {
        self.apply(Config::load_or_bundled(self.config.as_deref())?)
    }

    /// `config` (read from elsewhere: the Python package's dict) with these overrides applied, validated.
    pub fn apply(&self, mut config: Config) -> Result<Config> {
        if let Some(t) = self.targets {
            config.output.targets = t;
        }
        config.output.objectron.export |= self.objectron;
        config.output.bop |= self.bop;
        if self.webdataset && config.output.webdataset.is_none() {
            config.output.webdataset = Some(WebDatasetConfig::default());
        }
        let s = &mut config.sequences;
        s.per_scene = self.sequences.unwrap_or(s.per_scene);
        s.frames = self.frames.unwrap_or(s.frames);
        s.objects = self.objects.unwrap_or(s.objects);
        config.seed = self.seed.unwrap_or(config.seed);
        config.threads = self.threads.unwrap_or(config.threads);
        if let Some(out) = &self.out {
            config.out = out.clone();
        }
        if !self.scenes.is_empty() {
            config.scenes = self.scenes.iter().map(|path| SceneEntry { path: path.clone() }).collect();
        }
        config.validate().context("the config with the command line's overrides")?;
        Ok(config)
    }
}

/// Stage timings, milliseconds summed over frames.
#[derive(Clone, Debug, Default)]
pub(crate) struct StageTimes {
    pub decode: f64,
    pub render: f64,
    pub readback: f64,
    /// GPU ms per pass ([`crate::render::Pass::ALL`]) summed over the frames that
    /// were timed, and how many were (none where the adapter cannot time passes).
    pub passes: Vec<f64>,
    pub timed_frames: usize,
    /// Objects drawn and the triangles drawn for them (at their levels of detail).
    pub objects_drawn: usize,
    pub triangles_drawn: u64,
    pub composite_labels: f64,
    pub encode: f64,
    pub write: f64,
    /// The same stages' thread CPU time (`bench` reports it beside the wall times).
    pub cpu: crate::cpu_time::CpuStages,
}

/// What a run did.
#[derive(Clone, Debug)]
pub(crate) struct Summary {
    pub out: PathBuf,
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
    /// Seconds from the command's start to the first frame written.
    pub first_frame_s: Option<f64>,
    /// The run's last line: what the merge said, or what to do once every shard has finished.
    pub merged: Option<String>,
}

impl Summary {
    /// A run that found nothing left to do.
    fn nothing(out: &Path) -> Summary {
        Summary {
            out: out.to_path_buf(),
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
            first_frame_s: None,
            merged: None,
        }
    }

    pub(crate) fn fps(&self) -> f64 {
        self.frames as f64 / self.seconds.max(1e-9)
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mb = self.bytes as f64 / (1024.0 * 1024.0);
        let size = if mb >= 1024.0 { format!("{:.2} GiB", mb / 1024.0) } else { format!("{mb:.1} MiB") };
        write!(
            f,
            "wrote {} ({}), {} to {} in {:.1} s ({:.1} frames/s), {size}; adapter {}",
            plural(self.frames, "frame"),
            plural(self.sequences, "sequence"),
            plural(self.objects, "labelled object"),
            self.out.display(),
            self.seconds,
            self.fps(),
            self.adapter
        )?;
        if let Some(s) = self.first_frame_s {
            write!(f, "; first frame {s:.2} s after start")?;
        }
        if self.skipped > 0 {
            write!(f, "; {} {} already finished and checked, so skipped", plural(self.skipped, "sequence"), were(self.skipped))?;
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
            None => Ok(()),
        }
    }
}

/// The whole command: config, shard, inputs (warnings on stderr), what earlier runs
/// finished, plan, run, and for a one-process run the merge; the summary. `stop` (the
/// caller's: signals in the CLI) ends the run between frames.
pub fn command(opts: &GenerateOptions, stop: &StopFlag) -> Result<String> {
    Prepared::new(opts, opts.config()?)?.run(stop)
}

/// A run whose shard and inputs are read and checked, so that what went wrong so far is the
/// input's (the Python package raises `ValueError` for it), with the GPU opening beside.
pub struct Prepared {
    opts: GenerateOptions,
    config: Config,
    shard: Shard,
    inputs: load::Inputs,
    gpu: Option<OpeningGpu>,
    started: Instant,
}

impl Prepared {
    /// Resolves the shard and reads the inputs of `config` (warnings on stderr).
    pub fn new(opts: &GenerateOptions, config: Config) -> Result<Prepared> {
        let started = Instant::now();
        let shard = opts.batch.shard()?;
        // Opening the GPU takes as long as loading a mesh: one beside the other.
        let gpu = (!opts.batch.dry_run).then(|| OpeningGpu::start(config.render.backend));
        let inputs = load::inputs(&config, opts.cache.open(Some(&config.out))?)?;
        for w in &inputs.warnings {
            eprintln!("warning: {w}");
        }
        Ok(Prepared { opts: opts.clone(), config, shard, inputs, gpu, started })
    }

    /// The dataset folder it writes.
    pub fn out(&self) -> &Path {
        &self.config.out
    }

    /// What earlier runs finished, plan, run, and for a one-process run the merge; the summary.
    pub fn run(self, stop: &StopFlag) -> Result<String> {
        let Prepared { opts, config, shard, inputs, gpu, started } = self;
        let units = plan::units(&config, &inputs.scenes);
        let unit_frames: Vec<usize> =
            units.iter().map(|u| plan::sequence_frames(&config, &inputs.scenes[u.scene], u.sequence).len()).collect();
        if opts.batch.dry_run {
            return Ok(dry_run(&config, &inputs.scenes, &unit_frames, shard));
        }
        let out = config.out.clone();
        // Asked to stop while the inputs were read: before anything is written.
        if let Some(signal) = stop.signal() {
            return Err(crate::signals::Stopped { signal, detail: "before the first frame; nothing written".into() }.into());
        }
        ensure_writable_dir(&out)?;
        let (config_value, read_inputs) = (dataset::config_value(&config)?, dataset::read_inputs(&config, &inputs)?);
        let run = DatasetRun { out: &out, kind: &JOB, config: &config_value, inputs: &read_inputs, merged: &dataset::MERGED };
        let work = run.begin(shard, units.len(), opts.batch.overwrite)?;
        let mut summary = if work.todo.is_empty() {
            Summary::nothing(&out)
        } else {
            let job = plan::plan_units(config, inputs.scenes, inputs.catalog, inputs.warnings, &work.todo)?;
            let gpu = gpu.expect("opened unless a dry run");
            let shard_run = ShardRun { shard, unit_frames, kept: work.kept, progress: !opts.quiet, time_passes: false, started };
            run_shard(job, gpu, &out, shard_run, stop)?
        };
        summary.skipped = work.skipped;
        summary.merged = Some(shard_run::finish(shard, &out, || merge(&out, false, !opts.quiet))?);
        Ok(summary.to_string())
    }
}

/// `--dry-run`: the dataset's and this shard's units and frames.
fn dry_run(config: &Config, scenes: &[Scene], unit_frames: &[usize], shard: Shard) -> String {
    let total: usize = unit_frames.iter().sum();
    let mine: Vec<usize> = (0..unit_frames.len()).filter(|&u| shard.owns(u)).collect();
    let my_frames: usize = mine.iter().map(|&u| unit_frames[u]).sum();
    format!(
        "{} (one per sequence: {} × {}), {}; shard {shard}: {}, {}",
        plural(unit_frames.len(), "unit"),
        plural(scenes.len(), "scene"),
        plural(config.sequences.per_scene, "sequence"),
        plural(total, "frame"),
        plural(mine.len(), "unit"),
        plural(my_frames, "frame")
    )
}

/// Runs the whole dataset into `out` (a writable folder) in this process, then merges.
/// `progress` shows a bar on stderr; `time_passes` times each GPU pass (`bench`).
pub(crate) fn run(job: Job, out: &Path, progress: bool, time_passes: bool) -> Result<Summary> {
    let unit_frames = job.sequences.iter().map(|s| s.frames.len()).collect();
    let run = ShardRun { shard: Shard::WHOLE, unit_frames, kept: Vec::new(), progress, time_passes, started: Instant::now() };
    let gpu = OpeningGpu::start(job.config.render.backend);
    let mut summary = run_shard(job, gpu, out, run, &StopFlag::default())?;
    summary.merged = Some(merge(out, false, progress)?);
    Ok(summary)
}

/// The GPU device being opened on its own thread. Dropped unused (an input error, nothing
/// to do), it still waits for the thread: a process must not exit inside the driver.
struct OpeningGpu(Option<std::thread::JoinHandle<Result<GpuContext>>>);

impl OpeningGpu {
    fn start(backend: BackendChoice) -> OpeningGpu {
        OpeningGpu(Some(std::thread::spawn(move || GpuContext::new(backend))))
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

/// One shard's run: which shard, the frames of every unit of the dataset, the units of this
/// shard an earlier run finished (kept in its journal).
struct ShardRun {
    shard: Shard,
    unit_frames: Vec<usize>,
    kept: Vec<UnitRecord>,
    progress: bool,
    /// GPU time per pass in the summary (`bench`).
    time_passes: bool,
    /// When the command started (its time to the first frame is reported).
    started: Instant,
}

/// Renders the job's sequences into `out`, journaling each finished one.
fn run_shard(job: Job, gpu: OpeningGpu, out: &Path, run: ShardRun, stop: &StopFlag) -> Result<Summary> {
    let start = Instant::now();
    let job = Arc::new(job);
    let mut renderers = Renderers::new(gpu.wait()?, &job);
    renderers.time_passes = run.time_passes;
    let adapter = renderers.adapter.clone();
    let inputs = serde_json::to_value(RunInputs::of(&job, adapter.clone())).context("serializing the run's inputs")?;
    let header = Header::new(JOB.name, run.shard, run.unit_frames, dataset::config_value(&job.config)?, inputs);
    let mut journal = Journal::start(out, header, run.kept)?;
    for plan in &job.sequences {
        let dir = sequence_dir(out, &job.scene_of(plan).name, &plan.name);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        earlier_runs::remove_partial_files(&dir, |_| true)?;
    }
    let bar = progress_bar(job.frame_count(), run.progress);
    bar.println(format!("adapter: {adapter}; compositing on the {}", adapter.compositing));
    let mut sink = scheduler::Journaling::new(&job, &mut journal);
    let streamed = scheduler::stream(&job, Some(out), &mut renderers, &bar, &mut sink, stop);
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
        frames: streamed.frames,
        sequences: job.sequences.len(),
        skipped: 0,
        objects: streamed.objects,
        seconds: start.elapsed().as_secs_f64(),
        bytes: folder_size(out),
        adapter: format!("{adapter}; compositing on the {}", adapter.compositing),
        placement_ms: job.placement_ms,
        stages: streamed.stages,
        uploads: renderers.upload_stats(),
        first_frame_s: streamed.first_frame.map(|t| t.duration_since(run.started).as_secs_f64()),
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
