//! The `arsynth._native` module: a thin PyO3 layer over the arsynth crate's facade, the same
//! code the CLI runs. It converts (configs in, frames out as NumPy arrays and dicts), releases
//! the GIL while Rust works, maps errors to Python's exceptions, and turns Python's own
//! interrupt into the crate's stop flag: it installs no signal handler. The Python package
//! around it (`python/arsynth`) holds the documented API.

use anyhow::Context;
use arsynth::commands::generate::stream::{FrameStream, Next};
use arsynth::commands::generate::{GenerateOptions, Prepared};
use arsynth::dataset::{Config, Dataset, Frame};
use arsynth::{NoAdapter, Shard, StopFlag, Stopped, SIGINT};
use numpy::ndarray::{Array2, Array3};
use numpy::IntoPyArray;
use pyo3::exceptions::{PyKeyboardInterrupt, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How long Rust waits before Python looks at its interrupts again.
const INTERRUPT_POLL: Duration = Duration::from_millis(100);

/// Whether this process has rendered (whose threads may have started rayon's global pool),
/// and whether it is a fork of one that had: a pool's threads stay in the parent at a fork, so
/// a forked child must not render, or it would wait forever for them. Reading needs no such
/// care: it runs in a pool of this process's own ([`pool`]).
static THREADS_STARTED: AtomicBool = AtomicBool::new(false);
static FORKED_AFTER_THREADS: AtomicBool = AtomicBool::new(false);

/// This process's own rayon pool, made again in a forked child (whose copy of the parent's
/// has no threads): a DataLoader worker forked from a parent that read frames reads too.
fn pool() -> PyResult<Arc<rayon::ThreadPool>> {
    static POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);
    let mut pool = POOL.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let pid = std::process::id();
    match pool.as_ref() {
        Some((owner, p)) if *owner == pid => Ok(Arc::clone(p)),
        _ => {
            let made = rayon::ThreadPoolBuilder::new()
                .thread_name(|i| format!("arsynth-pool-{i}"))
                .build()
                .map_err(|e| PyRuntimeError::new_err(format!("starting arsynth's threads: {e}")))?;
            // The parent's pool, copied by a fork, has no threads to stop: forgotten, not dropped.
            if let Some(inherited) = pool.replace((pid, Arc::new(made))) {
                std::mem::forget(inherited);
            }
            Ok(Arc::clone(&pool.as_ref().expect("just set").1))
        }
    }
}

/// Called in the child after `os.fork` (registered by the package).
#[pyfunction]
fn _after_fork_in_child() {
    if THREADS_STARTED.load(Ordering::SeqCst) {
        FORKED_AFTER_THREADS.store(true, Ordering::SeqCst);
    }
}

/// Refuses to start threads in a process forked from one that had (see `THREADS_STARTED`).
fn start_threads() -> PyResult<()> {
    if FORKED_AFTER_THREADS.load(Ordering::SeqCst) {
        return Err(PyRuntimeError::new_err(
            "this process was forked from one that had already rendered with arsynth, whose threads a fork does not copy; \
start it with spawn or forkserver instead (torch: DataLoader(..., multiprocessing_context=\"spawn\")), or render only in the workers",
        ));
    }
    THREADS_STARTED.store(true, Ordering::SeqCst);
    Ok(())
}

/// The seed of `epoch` for a run whose seed is `seed`: itself for epoch 0 (so epoch 0 is
/// what `arsynth generate` writes), else `seed` plus `epoch` times 2^64/φ (mod 2^64), which
/// gives each epoch a distinct seed.
#[pyfunction]
fn epoch_seed(seed: u64, epoch: u64) -> u64 {
    seed.wrapping_add(epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

/// An error of the user's input (config, inputs, dataset folder): `ValueError`; no GPU adapter
/// (from anywhere): `RuntimeError`; a run stopped: `KeyboardInterrupt`.
fn input_error(e: anyhow::Error) -> PyErr {
    run_error(e).unwrap_or_else(|e| PyValueError::new_err(format!("{e:#}")))
}

/// An error while running: `RuntimeError`, unless it is one of the kinds `input_error` names.
fn runtime_error(e: anyhow::Error) -> PyErr {
    run_error(e).unwrap_or_else(|e| PyRuntimeError::new_err(format!("{e:#}")))
}

fn run_error(e: anyhow::Error) -> Result<PyErr, anyhow::Error> {
    if e.chain().any(|c| c.is::<NoAdapter>()) {
        return Ok(PyRuntimeError::new_err(format!("{e:#}")));
    }
    if e.chain().any(|c| c.is::<Stopped>()) {
        return Ok(PyKeyboardInterrupt::new_err(format!("{e:#}")));
    }
    Err(e)
}

/// The config a call names: a TOML file, a dict (as JSON, paths relative to `base`), or the
/// bundled defaults.
fn config_of(path: Option<PathBuf>, json: Option<String>, base: Option<PathBuf>) -> anyhow::Result<Config> {
    match (path, json) {
        (Some(_), Some(_)) => anyhow::bail!("give a config file or a dict, not both"),
        (Some(path), None) => Config::load(&path),
        (None, Some(json)) => {
            let value: serde_json::Value = serde_json::from_str(&json).context("reading the config dict")?;
            let text = toml::to_string(&value).context("the config dict must have the TOML file's structure (tables, arrays, no None)")?;
            let base = match base {
                Some(b) => b,
                None => std::env::current_dir().context("finding the working folder (the config dict's paths are relative to it)")?,
            };
            Config::from_toml(&text, &base).context("config dict")
        }
        (None, None) => Ok(Config::bundled()),
    }
}

fn shard_of(text: Option<String>) -> anyhow::Result<Option<Shard>> {
    text.map(|t| t.parse::<Shard>().with_context(|| format!("shard {t:?}"))).transpose()
}

/// `arsynth.generate`: the CLI's `generate`, run on a thread of its own while this one waits
/// for it, looking at Python's interrupts between frames. The dataset folder and the CLI's report.
#[pyfunction]
#[pyo3(signature = (config_path=None, config_json=None, base=None, out=None, seed=None, shard=None, threads=None, quiet=false))]
#[allow(clippy::too_many_arguments)]
fn generate(
    py: Python<'_>,
    config_path: Option<PathBuf>,
    config_json: Option<String>,
    base: Option<PathBuf>,
    out: Option<PathBuf>,
    seed: Option<u64>,
    shard: Option<String>,
    threads: Option<usize>,
    quiet: bool,
) -> PyResult<(PathBuf, String)> {
    let mut opts = GenerateOptions { out, seed, threads, quiet, ..GenerateOptions::default() };
    opts.batch.shard = shard_of(shard).map_err(input_error)?;
    let config = config_of(config_path, config_json, base).and_then(|c| opts.apply(c)).map_err(input_error)?;
    start_threads()?;
    let pool = pool()?;
    let prepared = py.detach(|| pool.install(|| Prepared::new(&opts, config))).map_err(input_error)?;
    let out = prepared.out().to_path_buf();
    let stop = StopFlag::default();
    let run_stop = stop.clone();
    let run = std::thread::Builder::new()
        .name("arsynth-generate".into())
        .spawn(move || prepared.run(&run_stop))
        .map_err(|e| PyRuntimeError::new_err(format!("starting the generate thread: {e}")))?;
    let mut interrupted = None;
    while !run.is_finished() {
        // Shorter than INTERRUPT_POLL: the call returns this long after the run ends, at most.
        py.detach(|| std::thread::sleep(Duration::from_millis(20)));
        if interrupted.is_none() {
            if let Err(e) = py.check_signals() {
                // The run finishes its frames in flight and records its journal.
                stop.raise(SIGINT);
                interrupted = Some(e);
            }
        }
    }
    let report = py.detach(|| run.join()).unwrap_or_else(|panic| std::panic::resume_unwind(panic));
    if let Some(e) = interrupted {
        return Err(e);
    }
    report.map(|r| (out, r)).map_err(runtime_error)
}

/// A frame as a dict of NumPy arrays, the labels as the JSON file's dict.
fn frame_dict(py: Python<'_>, frame: Frame) -> PyResult<Bound<'_, PyDict>> {
    let (h, w) = (frame.height as usize, frame.width as usize);
    let shape_error = |what: &str| {
        let what = what.to_string();
        move |e: numpy::ndarray::ShapeError| PyRuntimeError::new_err(format!("the frame's {what}: {e}"))
    };
    let d = PyDict::new(py);
    d.set_item("rgb", Array3::from_shape_vec((h, w, 3), frame.rgb).map_err(shape_error("rgb"))?.into_pyarray(py))?;
    d.set_item("mask", Array2::from_shape_vec((h, w), frame.mask).map_err(shape_error("mask"))?.into_pyarray(py))?;
    d.set_item("nocs", Array3::from_shape_vec((h, w, 3), frame.nocs).map_err(shape_error("nocs"))?.into_pyarray(py))?;
    d.set_item("depth", Array2::from_shape_vec((h, w), frame.depth).map_err(shape_error("depth"))?.into_pyarray(py))?;
    let labels = py.import("json")?.call_method1("loads", (PyBytes::new(py, &frame.labels),))?;
    d.set_item("labels", labels)?;
    if let Some(t) = frame.targets {
        let [rows, cols] = t.grid;
        let [shape_rows, shape_cols] = t.shape_grid;
        let offsets = (rows, cols, arsynth::dataset::FrameTargets::OFFSETS);
        d.set_item("heatmap", Array2::from_shape_vec((rows, cols), t.heatmap).map_err(shape_error("heatmap"))?.into_pyarray(py))?;
        d.set_item("offsets", Array3::from_shape_vec(offsets, t.offsets).map_err(shape_error("offsets"))?.into_pyarray(py))?;
        let shape = Array3::from_shape_vec((shape_rows, shape_cols, 4), t.shape).map_err(shape_error("shape"))?;
        d.set_item("shape", shape.into_pyarray(py))?;
    }
    d.set_item("sequence", frame.sequence)?;
    d.set_item("index", frame.index)?;
    Ok(d)
}

/// Frames rendered in this process (`arsynth.stream`); closing it (or dropping it) stops the
/// rendering thread and waits for it.
#[pyclass(module = "arsynth._native", name = "Stream")]
struct PyStream {
    inner: FrameStream,
}

impl Drop for PyStream {
    /// The wait for the frames in flight, without holding other Python threads up.
    fn drop(&mut self) {
        let inner = &mut self.inner;
        // Where Python is shutting down, the plain wait (FrameStream's own drop) is left.
        let _ = Python::try_attach(|py| py.detach(|| inner.close()));
    }
}

#[pymethods]
impl PyStream {
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(mut slf: PyRefMut<'py, Self>, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let inner: &mut FrameStream = &mut slf.inner;
        loop {
            if let Err(e) = py.check_signals() {
                py.detach(|| inner.close());
                return Err(e);
            }
            let next = {
                let waiting: &FrameStream = inner;
                py.detach(|| waiting.next_within(INTERRUPT_POLL))
            };
            match next {
                Ok(Next::Frame(frame)) => {
                    // An interrupt may land in the conversion (json.loads): the stream stops too.
                    return frame_dict(py, *frame).map(Some).inspect_err(|_| py.detach(|| inner.close()));
                }
                Ok(Next::End) => return Ok(None),
                Ok(Next::Waiting) => {}
                Err(e) => {
                    py.detach(|| inner.close());
                    return Err(runtime_error(e));
                }
            }
        }
    }

    /// Stops the rendering between frames and waits for its thread.
    fn close(&mut self, py: Python<'_>) {
        py.detach(|| self.inner.close());
    }
}

/// `arsynth.stream`: checks the config's inputs (`ValueError`), then renders on a thread of its own.
#[pyfunction]
#[pyo3(signature = (config_path=None, config_json=None, base=None, seed=None, shard=None, frames=None, epoch=0))]
#[allow(clippy::too_many_arguments)]
fn stream(
    py: Python<'_>,
    config_path: Option<PathBuf>,
    config_json: Option<String>,
    base: Option<PathBuf>,
    seed: Option<u64>,
    shard: Option<String>,
    frames: Option<usize>,
    epoch: u64,
) -> PyResult<PyStream> {
    let opts = GenerateOptions { seed, ..GenerateOptions::default() };
    let mut config = config_of(config_path, config_json, base).and_then(|c| opts.apply(c)).map_err(input_error)?;
    config.seed = epoch_seed(config.seed, epoch);
    let shard = shard_of(shard).map_err(input_error)?.unwrap_or(Shard::WHOLE);
    start_threads()?;
    let pool = pool()?;
    let inner = py.detach(|| pool.install(|| FrameStream::start(config, shard, frames))).map_err(input_error)?;
    Ok(PyStream { inner })
}

/// A finished dataset's frames (`arsynth.open`); reading decodes in Rust, side by side,
/// without the GIL.
#[pyclass(module = "arsynth._native", name = "Dataset")]
struct PyDataset {
    inner: Dataset,
}

#[pymethods]
impl PyDataset {
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let inner = py.detach(|| Dataset::open(&path)).map_err(input_error)?;
        Ok(PyDataset { inner })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    #[getter]
    fn root(&self) -> PathBuf {
        self.inner.root().to_path_buf()
    }

    /// Frame `index` (0 ≤ index < len).
    fn read<'py>(&self, py: Python<'py>, index: usize) -> PyResult<Bound<'py, PyDict>> {
        let pool = pool()?;
        let frame = py.detach(|| pool.install(|| self.inner.read(index))).map_err(runtime_error)?;
        frame_dict(py, frame)
    }

    /// Frames `indices`, decoded side by side.
    fn read_many<'py>(&self, py: Python<'py>, indices: Vec<usize>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let pool = pool()?;
        let frames = py.detach(|| pool.install(|| self.inner.read_many(&indices))).map_err(runtime_error)?;
        frames.into_iter().map(|f| frame_dict(py, f)).collect()
    }
}

/// Where the wheel keeps the bundled scene and shoe; false when it was set already.
#[pyfunction]
fn set_bundled_root(path: PathBuf) -> bool {
    arsynth::set_bundled_root(path)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // As the CLI's main does first (see its comment): before this module starts a thread.
    arsynth::skip_window_system_probe();
    m.add_function(wrap_pyfunction!(generate, m)?)?;
    m.add_function(wrap_pyfunction!(stream, m)?)?;
    m.add_function(wrap_pyfunction!(set_bundled_root, m)?)?;
    m.add_function(wrap_pyfunction!(epoch_seed, m)?)?;
    m.add_function(wrap_pyfunction!(_after_fork_in_child, m)?)?;
    m.add_class::<PyStream>()?;
    m.add_class::<PyDataset>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
