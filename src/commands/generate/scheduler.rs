//! The streaming pipeline of `generate` and of `stream`: a decoder thread reads background
//! frames ahead, the calling thread derives each frame's spec and renders it (submitting a
//! frame, then reading back the previous one while the GPU works), a pool of encoder threads
//! produces the frames and hands them to the sink. At most `output.max_in_flight` rendered
//! frames wait for their encoder, so memory stays bounded however long the run. The sink
//! ([`FrameSink`]) is what differs: `generate` writes each frame's files and journals a
//! sequence (a unit) when its last frame is written ([`Journaling`]); `stream` hands the
//! arrays to its caller in frame order. A stop signal ends the run between frames, after the
//! frames in flight.

use super::StageTimes;
use crate::cpu_time::thread_ms;
use crate::gpu_job::Renderers;
use crate::io::journal::{FileRecord, Journal, UnitRecord};
use crate::io::layout::{sequence_path, FrameFiles};
use crate::output::frame_writer::write_frame;
use crate::output::manifest::SequenceUnit;
use crate::plan::{FrameRef, FrameSpec, Job};
use crate::products::background::{self, Background};
use crate::products::{produce, FrameContext, FrameProducts};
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
    /// Its place in the run's frames.
    ordinal: usize,
    slot: usize,
    ticket: Ticket,
    spec: FrameSpec,
    background: Background,
}

/// A frame handed from the renderer to an encoder.
struct Rendered {
    ordinal: usize,
    spec: FrameSpec,
    background: Background,
    render: RenderOutput,
}

/// A produced frame on its way back to the rendering thread.
pub(super) struct FrameResult<D> {
    /// Its place in the run's frames.
    pub ordinal: usize,
    /// Index into the job's sequences.
    pub sequence: usize,
    pub objects: usize,
    /// What the sink made of it.
    pub done: D,
    pub composite_labels_ms: f64,
    pub encode_ms: f64,
    pub write_ms: f64,
    pub cpu: crate::cpu_time::CpuStages,
}

/// What becomes of each produced frame.
pub(super) trait FrameSink {
    /// What a frame leaves for [`FrameSink::take`].
    type Done: Send + 'static;
    /// On an encoder thread: frame `index` of the sequence in `rel_dir` (its files named
    /// `files`), its products and what the renderer drew, written or kept; the encode and
    /// write ms.
    fn finish(
        out: Option<&Path>,
        rel_dir: &str,
        index: usize,
        files: &FrameFiles,
        products: FrameProducts,
        render: RenderOutput,
        job: &Job,
    ) -> Result<(Self::Done, crate::output::frame_writer::WriteTimes)>;
    /// On the rendering thread, as frames finish (in any order).
    fn take(&mut self, frame: FrameResult<Self::Done>) -> Result<()>;
    /// Finished frames the sink holds back for an earlier one: rendering waits while more
    /// than `output.max_in_flight` are, so memory stays bounded.
    fn held(&self) -> usize {
        0
    }
}

/// `generate`'s sink: each frame's files written, and each sequence journaled when its last
/// frame is.
pub(super) struct Journaling<'a> {
    pub job: &'a Job,
    pub journal: &'a mut Journal,
    /// Per sequence: frames still to come, files written, objects labelled.
    open: Vec<(usize, Vec<FileRecord>, usize)>,
}

impl<'a> Journaling<'a> {
    pub(super) fn new(job: &'a Job, journal: &'a mut Journal) -> Journaling<'a> {
        let open = job.sequences.iter().map(|p| (p.frames.len(), Vec::new(), 0)).collect();
        Journaling { job, journal, open }
    }
}

impl FrameSink for Journaling<'_> {
    type Done = Vec<FileRecord>;

    fn finish(
        out: Option<&Path>,
        rel_dir: &str,
        _index: usize,
        files: &FrameFiles,
        products: FrameProducts,
        render: RenderOutput,
        job: &Job,
    ) -> Result<(Vec<FileRecord>, crate::output::frame_writer::WriteTimes)> {
        let out = out.expect("generate writes into a dataset folder");
        let (times, records) = write_frame(out, rel_dir, files, &products, &render, &job.config.output)?;
        Ok((records, times))
    }

    fn take(&mut self, fr: FrameResult<Vec<FileRecord>>) -> Result<()> {
        let open = &mut self.open[fr.sequence];
        open.0 -= 1;
        open.1.extend(fr.done);
        open.2 += fr.objects;
        if open.0 == 0 {
            let plan = &self.job.sequences[fr.sequence];
            let data = serde_json::to_value(SequenceUnit::of(self.job, plan, open.2)).expect("a sequence serializes");
            self.journal.append(UnitRecord { unit: plan.unit, files: std::mem::take(&mut open.1), data })?;
        }
        Ok(())
    }
}

/// Renders and produces every frame of `job`, handing each to `sink` (files written into
/// `out` where the sink writes); stops between frames when `stop` is raised.
pub(super) fn stream<S: FrameSink>(
    job: &Arc<Job>,
    out: Option<&Path>,
    renderers: &mut Renderers,
    bar: &ProgressBar,
    sink: &mut S,
    stop: &StopFlag,
) -> Result<Streamed> {
    let pool = encoder_pool(job.config.threads)?;
    let work = job.frames();
    let (backgrounds, decoder) = spawn_decoder(Arc::clone(job), work.clone())?;
    let (sequence_started, loader) = spawn_mesh_loader(Arc::clone(job))?;
    let mut tally = Tally::new(bar, sink);
    let max_in_flight = job.config.output.max_in_flight;
    let (done_tx, done_rx) = crossbeam_channel::unbounded::<Result<FrameResult<S::Done>>>();
    let (token_tx, token_rx) = crossbeam_channel::bounded::<()>(max_in_flight);
    let encoders = Encoders { job, out, done: done_tx, tokens: (token_tx, token_rx) };
    let rendered = pool.in_place_scope(|scope| -> Result<()> {
        let mut pending: Option<Submitted> = None;
        for (ordinal, &frame) in work.iter().enumerate() {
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
            let submitted = submit(job, renderers, ordinal, frame, background?)?;
            tally.stages.cpu.submit += thread_ms() - c;
            if let Some(previous) = pending.replace(submitted) {
                let c = thread_ms();
                let rendered = collect(renderers, previous)?;
                tally.stages.cpu.collect += thread_ms() - c;
                encoders.dispatch::<S>(scope, rendered, &mut tally.stages);
            }
            tally.take_finished(&done_rx, max_in_flight);
        }
        if let Some(last) = pending.take() {
            let c = thread_ms();
            let rendered = collect(renderers, last)?;
            tally.stages.cpu.collect += thread_ms() - c;
            encoders.dispatch::<S>(scope, rendered, &mut tally.stages);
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

/// `threads` encoder threads (0: one per core).
fn encoder_pool(threads: usize) -> Result<rayon::ThreadPool> {
    let threads = match threads {
        0 => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        n => n,
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("arsynth-encode-{i}"))
        .start_handler(|_| yield_to_rendering())
        .build()
        .context("starting encoder threads")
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
fn submit(job: &Job, renderers: &mut Renderers, ordinal: usize, frame: FrameRef, background: Background) -> Result<Submitted> {
    let scene = job.scene_of(&job.sequences[frame.sequence]);
    let slot = renderers.slot(job, (scene.width, scene.height))?;
    let spec = job.frame_spec(frame);
    let ticket = renderers.get(slot).submit(job, &spec, Some(&background))?;
    Ok(Submitted { ordinal, slot, ticket, spec, background })
}

fn collect(renderers: &mut Renderers, s: Submitted) -> Result<Rendered> {
    let render = renderers.get(s.slot).renderer.collect(s.ticket)?;
    Ok(Rendered { ordinal: s.ordinal, spec: s.spec, background: s.background, render })
}

/// Hands rendered frames to the encoder threads, at most `max_in_flight` at a time.
struct Encoders<'a, D> {
    job: &'a Arc<Job>,
    out: Option<&'a Path>,
    done: Sender<Result<FrameResult<D>>>,
    tokens: (Sender<()>, Receiver<()>),
}

impl<D: Send + 'static> Encoders<'_, D> {
    /// Waits while `max_in_flight` frames are queued, then queues this one.
    fn dispatch<'s, S: FrameSink<Done = D>>(&self, scope: &rayon::Scope<'s>, frame: Rendered, stages: &mut StageTimes) {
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
        let out: Option<PathBuf> = self.out.map(Path::to_path_buf);
        scope.spawn(move |_| {
            let r = finish::<S>(&job, out.as_deref(), frame);
            let _ = done.send(r);
            let _ = tokens.recv();
        });
    }
}

/// Produces a rendered frame's RGB, labels and targets, and hands them to the sink.
fn finish<S: FrameSink>(job: &Job, out: Option<&Path>, mut f: Rendered) -> Result<FrameResult<S::Done>> {
    let ctx = FrameContext::of(job, f.spec.frame);
    let (sequence, index) = (f.spec.frame.sequence, f.spec.frame.index);
    let rel_dir = sequence_path(&ctx.scene.name, &ctx.sequence.name);
    let files = FrameFiles::new(index);
    let (t0, c0) = (Instant::now(), thread_ms());
    let products = produce(&ctx, f.spec, f.background, &mut f.render, files.rgb(job.config.output.rgb_format))?;
    let composite_labels_ms = t0.elapsed().as_secs_f64() * 1e3;
    let produce_cpu = thread_ms() - c0;
    let objects = products.labels.objects.len();
    let (done, mut times) = S::finish(out, &rel_dir, index, &files, products, f.render, job)?;
    times.cpu.produce = produce_cpu;
    Ok(FrameResult {
        ordinal: f.ordinal,
        sequence,
        objects,
        done,
        composite_labels_ms,
        encode_ms: times.encode_ms,
        write_ms: times.write_ms,
        cpu: times.cpu,
    })
}

/// Frames done so far: counts, stage times, the first error; the sink they go to.
struct Tally<'a, S> {
    frames: usize,
    objects: usize,
    stages: StageTimes,
    first_error: Option<anyhow::Error>,
    first_frame: Option<Instant>,
    bar: &'a ProgressBar,
    sink: &'a mut S,
}

impl<'a, S: FrameSink> Tally<'a, S> {
    fn new(bar: &'a ProgressBar, sink: &'a mut S) -> Tally<'a, S> {
        Tally { frames: 0, objects: 0, stages: StageTimes::default(), first_error: None, first_frame: None, bar, sink }
    }

    /// The frames finished so far; then, while the sink holds back more than
    /// `max_in_flight`, the next ones as they finish.
    fn take_finished(&mut self, done: &Receiver<Result<FrameResult<S::Done>>>, max_in_flight: usize) {
        while let Ok(r) = done.try_recv() {
            self.add(r);
        }
        while self.sink.held() > max_in_flight && self.first_error.is_none() {
            match done.recv() {
                Ok(r) => self.add(r),
                Err(_) => break,
            }
        }
    }

    fn add(&mut self, r: Result<FrameResult<S::Done>>) {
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
        if let Err(e) = self.sink.take(fr) {
            self.first_error.get_or_insert(e);
        }
    }
}
