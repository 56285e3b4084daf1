//! `arsynth.stream` (the Python package): `generate`'s frames rendered in this process and
//! handed to the caller as arrays, in frame order, with no file written. The plan, renderer
//! and products are `generate`'s, so a streamed frame equals the one `generate` writes for
//! the same config and seed; only the sink differs ([`Delivery`]): the frames go through a
//! bounded channel instead of the encoders.

use super::scheduler::{self, FrameResult, FrameSink};
use super::OpeningGpu;
use crate::commands::cache_args::MeshCacheArgs;
use crate::config::Config;
use crate::gpu_job::Renderers;
use crate::io::layout::FrameFiles;
use crate::output::frame_arrays::Frame;
use crate::output::frame_writer::WriteTimes;
use crate::plan::{self, load, Job};
use crate::products::FrameProducts;
use crate::render::RenderOutput;
use crate::shard::Shard;
use crate::signals::{StopFlag, SIGINT};
use anyhow::Result;
use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Frames being rendered on their own thread. Dropping it stops the rendering between
/// frames and waits for the thread: none is left behind.
pub struct FrameStream {
    frames: Option<Receiver<Result<Frame>>>,
    stop: StopFlag,
    thread: Option<std::thread::JoinHandle<()>>,
    total: usize,
}

/// What [`FrameStream::next_within`] found.
pub enum Next {
    Frame(Box<Frame>),
    /// Nothing yet within the wait: ask again (a caller checks its own interrupts between).
    Waiting,
    /// Every frame was handed out, or the stream was stopped.
    End,
}

impl FrameStream {
    /// Checks `config`'s inputs here, so that an error returned is the input's, then renders
    /// the units of `shard` (at most `limit` frames) on a thread of its own.
    pub fn start(config: Config, shard: Shard, limit: Option<usize>) -> Result<FrameStream> {
        let gpu = OpeningGpu::start(config.render.backend);
        // Nothing written: the user's mesh cache read (what generate or inspect derived), never written.
        let inputs = load::inputs(&config, MeshCacheArgs::default().open_read_only())?;
        for w in &inputs.warnings {
            eprintln!("warning: {w}");
        }
        let units = plan::units(&config, &inputs.scenes);
        let unit_frames = |u: usize| plan::sequence_frames(&config, &inputs.scenes[units[u].scene], units[u].sequence).len();
        let (mut todo, mut total) = (Vec::new(), 0);
        for u in (0..units.len()).filter(|&u| shard.owns(u)) {
            if limit.is_some_and(|l| total >= l) {
                break;
            }
            todo.push(u);
            total += unit_frames(u);
        }
        let total = limit.map_or(total, |l| l.min(total));
        let stop = StopFlag::default();
        // A frame or two ahead of the caller: the encoders' queue bounds the rest.
        let (tx, rx) = crossbeam_channel::bounded(2);
        let job = plan::plan_units(config, inputs.scenes, inputs.catalog, inputs.warnings, &todo)?;
        let thread_stop = stop.clone();
        let thread =
            std::thread::Builder::new().name("arsynth-stream".into()).spawn(move || render_all(job, gpu, total, tx, thread_stop))?;
        Ok(FrameStream { frames: Some(rx), stop, thread: Some(thread), total })
    }

    /// The frames this stream hands out in all.
    pub fn len(&self) -> usize {
        self.total
    }

    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// The next frame, waiting at most `wait` for it; an error ends the stream.
    pub fn next_within(&self, wait: Duration) -> Result<Next> {
        let Some(frames) = &self.frames else { return Ok(Next::End) };
        match frames.recv_timeout(wait) {
            Ok(Ok(frame)) => Ok(Next::Frame(Box::new(frame))),
            Ok(Err(e)) => Err(e),
            Err(RecvTimeoutError::Timeout) => Ok(Next::Waiting),
            Err(RecvTimeoutError::Disconnected) => Ok(Next::End),
        }
    }

    /// Stops rendering between frames and waits for the thread to end.
    pub fn close(&mut self) {
        self.stop.raise(SIGINT);
        // The renderer may wait to hand a frame on: no one will take it.
        self.frames.take();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for FrameStream {
    fn drop(&mut self) {
        self.close();
    }
}

/// The rendering thread: every frame of `job` (the first `total`) into `tx`, or the error
/// that ended it. A stop asked for by the caller, or the last frame handed out, ends it
/// without one.
fn render_all(job: Job, gpu: OpeningGpu, total: usize, tx: Sender<Result<Frame>>, stop: StopFlag) {
    let run = || -> Result<()> {
        let job = Arc::new(job);
        let mut renderers = Renderers::new(gpu.wait()?, &job);
        let mut sink = Delivery { next: 0, total, held: BTreeMap::new(), to: tx.clone(), stop: stop.clone(), finished: false };
        let bar = indicatif::ProgressBar::hidden();
        scheduler::stream(&job, None, &mut renderers, &bar, &mut sink, &stop).map(|_| ())
    };
    // A panic is an error the caller sees, not a stream that ends early.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(run)).unwrap_or_else(|panic| {
        let why = panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned());
        Err(anyhow::anyhow!("the rendering thread panicked: {}", why.unwrap_or_else(|| "(no message)".into())))
    });
    if let Err(e) = result {
        if stop.signal().is_none() {
            let _ = tx.send(Err(e));
        }
    }
}

/// `stream`'s sink: frames handed on in frame order (those that finish early held back), the
/// stream stopped once `total` are, or once the caller is gone; frames that finish after that
/// are dropped, so that nothing waits for them.
struct Delivery {
    next: usize,
    total: usize,
    held: BTreeMap<usize, Frame>,
    to: Sender<Result<Frame>>,
    stop: StopFlag,
    finished: bool,
}

impl Delivery {
    fn finish(&mut self) {
        self.finished = true;
        self.held.clear();
        self.stop.raise(SIGINT);
    }
}

impl FrameSink for Delivery {
    type Done = Frame;

    fn finish(
        _out: Option<&Path>,
        rel_dir: &str,
        index: usize,
        _files: &FrameFiles,
        products: FrameProducts,
        render: RenderOutput,
        _job: &Job,
    ) -> Result<(Frame, WriteTimes)> {
        let t = Instant::now();
        let frame = Frame::produced(rel_dir, index, products, render)?;
        Ok((frame, WriteTimes { encode_ms: t.elapsed().as_secs_f64() * 1e3, ..WriteTimes::default() }))
    }

    fn take(&mut self, frame: FrameResult<Frame>) -> Result<()> {
        if self.finished {
            return Ok(());
        }
        self.held.insert(frame.ordinal, frame.done);
        while let Some(next) = self.held.remove(&self.next) {
            // The caller gone, or every frame handed on: stop.
            if self.to.send(Ok(next)).is_err() {
                self.finish();
                break;
            }
            self.next += 1;
            if self.next == self.total {
                self.finish();
                break;
            }
        }
        Ok(())
    }

    fn held(&self) -> usize {
        self.held.len()
    }
}
