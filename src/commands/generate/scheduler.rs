//! The streaming pipeline of `generate`: a decoder thread reads background frames ahead,
//! the calling thread derives each frame's spec and renders it (submitting a frame, then
//! reading back the previous one while the GPU works), a pool of encoder threads produces
//! and writes the frames. At most `output.max_in_flight` rendered frames wait for their
//! encoder, so memory stays bounded however long the run. When a sequence's last frame is
//! written, the sequence (a unit) goes into the journal; a stop signal ends the run between
//! frames, after the frames in flight.

use super::StageTimes;
use crate::cpu_time::thread_ms;
use crate::gpu_job::Renderers;
use crate::io::journal::{FileRecord, Journal, UnitRecord};
use crate::io::layout::{sequence_path, FrameFiles};
use crate::output::frame_writer::write_frame;
use crate::output::manifest::SequenceUnit;
use crate::plan::{FrameRef, FrameSpec, Job};
use crate::products::background::{self, Background};
use crate::products::{produce, FrameContext};
use crate::render::{RenderOutput, Ticket};
use crate::signals::{StopFlag, Stopped};
use anyhow::{Context, Result};
use crossbeam_channel::{Receiver, Sender};
use indicatif::ProgressBar;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// What the frames gave, summed.
pub(super) struct Streamed {
    pub frames: usize,
    pub objects: usize,
    pub stages: StageTimes,
    /// When the first frame was written.
    pub first_frame: Option<Instant>,
}

/// A frame submitted to renderer `slot`, not yet read back.
struct Submitted {
    slot: usize,
    ticket: Ticket,
    spec: FrameSpec,
    background: Background,
}

/// A frame handed from the renderer to an encoder.
struct Rendered {
    spec: FrameSpec,
    background: Background,
    render: RenderOutput,
}

struct FrameResult {
    /// Index into the job's sequences.
    sequence: usize,
    objects: usize,
    files: Vec<FileRecord>,
    composite_labels_ms: f64,
    encode_ms: f64,
    write_ms: f64,
    cpu: crate::cpu_time::CpuStages,
}

/// Renders, produces and writes every frame of `job` into `out`, journaling each finished
/// sequence; stops between frames when `stop` is raised.
pub(super) fn stream(
    job: &Arc<Job>,
    out: &Path,
    renderers: &mut Renderers,
    bar: &ProgressBar,
    journal: &mut Journal,
    stop: &StopFlag,
) -> Result<Streamed> {
    let threads = match job.config.threads {
        0 => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        n => n,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("arsynth-encode-{i}"))
        .start_handler(|_| yield_to_rendering())
        .build()
        .context("starting encoder threads")?;
    let work = job.frames();
    let (backgrounds, decoder) = spawn_decoder(Arc::clone(job), work.clone())?;
    let (sequence_started, loader) = spawn_mesh_loader(Arc::clone(job))?;
    let mut tally = Tally::new(job, bar, journal);
    let (done_tx, done_rx) = crossbeam_channel::unbounded::<Result<FrameResult>>();
    let (token_tx, token_rx) = crossbeam_channel::bounded::<()>(job.config.output.max_in_flight);
    let encoders = Encoders { job, out, done: done_tx, tokens: (token_tx, token_rx) };
    let rendered = pool.in_place_scope(|scope| -> Result<()> {
        let mut pending: Option<Submitted> = None;
        for &frame in &work {
            if tally.first_error.is_some() || stop.signal().is_some() {
                break;
            }
            if frame.index == 0 {
                let _ = sequence_started.send(frame.sequence);
            }
            let (background, decode_ms, decode_cpu) = backgrounds.recv().context("background decoder stopped")?;
            tally.stages.decode += decode_ms;
            tally.stages.cpu.decode += decode_cpu;
            let c = thread_ms();
            let submitted = submit(job, renderers, frame, background?)?;
            tally.stages.cpu.submit += thread_ms() - c;
            if let Some(previous) = pending.replace(submitted) {
                let c = thread_ms();
                let rendered = collect(renderers, previous)?;
                tally.stages.cpu.collect += thread_ms() - c;
                encoders.dispatch(scope, rendered, &mut tally.stages);
            }
            while let Ok(r) = done_rx.try_recv() {
                tally.add(r);
            }
        }
        if let Some(last) = pending.take() {
            let c = thread_ms();
            let rendered = collect(renderers, last)?;
            tally.stages.cpu.collect += thread_ms() - c;
            encoders.dispatch(scope, rendered, &mut tally.stages);
        }
        Ok(())
    });
    drop(encoders);
    for r in done_rx.iter() {
        tally.add(r);
    }
    drop(backgrounds);
    drop(sequence_started);
    let _ = decoder.join();
    let _ = loader.join();
    if let Err(e) = rendered {
        tally.first_error.get_or_insert(e);
    }
    if let Some(e) = tally.first_error {
        return Err(e);
    }
    if let Some(signal) = stop.signal() {
        let detail = format!("{} of {} frames written", tally.frames, work.len());
        return Err(Stopped { signal, detail }.into());
    }
    Ok(Streamed { frames: tally.frames, objects: tally.objects, stages: tally.stages, first_frame: tally.first_frame })
}

/// Encoder threads run at the lowest priority: rendering (this thread, the driver's and a
/// software rasterizer's threads) is the pipeline's critical path, and encoding fills the CPU
/// it leaves idle, bounded by `output.max_in_flight`. Where cores are spare this changes
/// nothing; on 2 cores under llvmpipe it gave 13–15 % more frames/s (bytes unchanged).
fn yield_to_rendering() {
    // Linux keeps a nice value per thread, and `setpriority(PRIO_PROCESS, 0)` sets the
    // calling thread's (elsewhere it would be the whole process's). Best effort.
    #[cfg(target_os = "linux")]
    let _ = rustix::process::setpriority_process(None, 19);
}

/// Background decoding runs ahead on its own thread, in frame order.
/// A background, and its decode's wall and thread CPU milliseconds.
type Decoded = (Result<Background>, f64, f64);

fn spawn_decoder(job: Arc<Job>, work: Vec<FrameRef>) -> Result<(Receiver<Decoded>, std::thread::JoinHandle<()>)> {
    let (tx, rx) = crossbeam_channel::bounded::<Decoded>(4);
    let handle = std::thread::Builder::new().name("arsynth-decode".into()).spawn(move || {
        for frame in work {
            let scene = job.scene_of(&job.sequences[frame.sequence]);
            let (t, c) = (Instant::now(), thread_ms());
            let img = background::decode(&scene.frames[frame.scene_frame].image, scene.width, scene.height, job.config.camera.enabled);
            if tx.send((img, t.elapsed().as_secs_f64() * 1e3, thread_ms() - c)).is_err() {
                return;
            }
        }
    })?;
    Ok((rx, handle))
}

/// Meshes load ahead on their own thread: the first sequence's at once, and each next
/// sequence's when the renderer starts the one before (told through the channel), so a
/// mesh's CPU side (its levels of detail derived, on a cold cache) is ready when its frames
/// come. A mesh that fails to load is left for the renderer to report.
fn spawn_mesh_loader(job: Arc<Job>) -> Result<(Sender<usize>, std::thread::JoinHandle<()>)> {
    let (tx, rx) = crossbeam_channel::unbounded::<usize>();
    let load = move |s: usize| {
        for o in job.sequences.get(s).map(|p| p.objects.as_slice()).unwrap_or_default() {
            let _ = job.catalog.mesh(o.mesh);
        }
    };
    let handle = std::thread::Builder::new().name("arsynth-meshes".into()).spawn(move || {
        load(0);
        for started in rx {
            load(started + 1);
        }
    })?;
    Ok((tx, handle))
}

/// Derives the frame's spec and submits it to the renderer for its size.
fn submit(job: &Job, renderers: &mut Renderers, frame: FrameRef, background: Background) -> Result<Submitted> {
    let scene = job.scene_of(&job.sequences[frame.sequence]);
    let slot = renderers.slot(job, (scene.width, scene.height))?;
    let spec = job.frame_spec(frame);
    let ticket = renderers.get(slot).submit(job, &spec)?;
    Ok(Submitted { slot, ticket, spec, background })
}

fn collect(renderers: &mut Renderers, s: Submitted) -> Result<Rendered> {
    let render = renderers.get(s.slot).renderer.collect(s.ticket)?;
    Ok(Rendered { spec: s.spec, background: s.background, render })
}

/// Hands rendered frames to the encoder threads, at most `max_in_flight` at a time.
struct Encoders<'a> {
    job: &'a Arc<Job>,
    out: &'a Path,
    done: Sender<Result<FrameResult>>,
    tokens: (Sender<()>, Receiver<()>),
}

impl Encoders<'_> {
    /// Waits while `max_in_flight` frames are queued, then queues this one.
    fn dispatch<'s>(&self, scope: &rayon::Scope<'s>, frame: Rendered, stages: &mut StageTimes) {
        stages.render += frame.render.gpu_ms;
        stages.readback += frame.render.readback_ms;
        stages.objects_drawn += frame.render.objects.len();
        stages.triangles_drawn += frame.render.objects.iter().map(|o| o.triangles as u64).sum::<u64>();
        if let Some(passes) = &frame.render.pass_ms {
            stages.passes.resize(passes.len(), 0.0);
            stages.passes.iter_mut().zip(passes).for_each(|(sum, ms)| *sum += ms);
            stages.timed_frames += 1;
        }
        self.tokens.0.send(()).expect("token channel open");
        let job = Arc::clone(self.job);
        let done = self.done.clone();
        let tokens = self.tokens.1.clone();
        let out: PathBuf = self.out.to_path_buf();
        scope.spawn(move |_| {
            let r = finish(&job, &out, frame);
            let _ = done.send(r);
            let _ = tokens.recv();
        });
    }
}

/// Produces a rendered frame's RGB, labels and targets, and writes its files.
fn finish(job: &Job, out: &Path, f: Rendered) -> Result<FrameResult> {
    let ctx = FrameContext::of(job, f.spec.frame);
    let sequence = f.spec.frame.sequence;
    let rel_dir = sequence_path(&ctx.scene.name, &ctx.sequence.name);
    let files = FrameFiles::new(f.spec.frame.index);
    let (t0, c0) = (Instant::now(), thread_ms());
    let products = produce(&ctx, f.spec, f.background, &f.render, files.rgb(job.config.output.rgb_format))?;
    let composite_labels_ms = t0.elapsed().as_secs_f64() * 1e3;
    let produce_cpu = thread_ms() - c0;
    let (mut times, files) = write_frame(out, &rel_dir, &files, &products, &f.render, &job.config.output)?;
    times.cpu.produce = produce_cpu;
    Ok(FrameResult {
        sequence,
        objects: products.labels.objects.len(),
        files,
        composite_labels_ms,
        encode_ms: times.encode_ms,
        write_ms: times.write_ms,
        cpu: times.cpu,
    })
}

/// Frames done so far: counts, stage times, the first error; each sequence's files until
/// its last frame is written and it goes into the journal.
struct Tally<'a> {
    job: &'a Job,
    frames: usize,
    objects: usize,
    stages: StageTimes,
    first_error: Option<anyhow::Error>,
    first_frame: Option<Instant>,
    bar: &'a ProgressBar,
    journal: &'a mut Journal,
    /// Per sequence: frames still to come, files written, objects labelled.
    open: Vec<(usize, Vec<FileRecord>, usize)>,
}

impl<'a> Tally<'a> {
    fn new(job: &'a Job, bar: &'a ProgressBar, journal: &'a mut Journal) -> Tally<'a> {
        let open = job.sequences.iter().map(|p| (p.frames.len(), Vec::new(), 0)).collect();
        Tally { job, frames: 0, objects: 0, stages: StageTimes::default(), first_error: None, first_frame: None, bar, journal, open }
    }

    fn add(&mut self, r: Result<FrameResult>) {
        let fr = match r {
            Ok(fr) => fr,
            Err(e) => {
                self.first_error.get_or_insert(e);
                return;
            }
        };
        self.frames += 1;
        self.first_frame.get_or_insert_with(Instant::now);
        self.objects += fr.objects;
        self.stages.composite_labels += fr.composite_labels_ms;
        self.stages.encode += fr.encode_ms;
        self.stages.write += fr.write_ms;
        self.stages.cpu.add(&fr.cpu);
        self.bar.inc(1);
        let open = &mut self.open[fr.sequence];
        open.0 -= 1;
        open.1.extend(fr.files);
        open.2 += fr.objects;
        if open.0 == 0 {
            let plan = &self.job.sequences[fr.sequence];
            let data = serde_json::to_value(SequenceUnit::of(self.job, plan, open.2)).expect("a sequence serializes");
            if let Err(e) = self.journal.append(UnitRecord { unit: plan.unit, files: std::mem::take(&mut open.1), data }) {
                self.first_error.get_or_insert(e);
            }
        }
    }
}
