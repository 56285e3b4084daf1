//! Stopping cleanly when asked: a long run checks a [`StopFlag`] between frames, finishes the
//! frames in flight, records its journal and returns [`Stopped`]. The caller owns the flag: the
//! CLI has SIGTERM (what Slurm preemption and Kubernetes eviction send) and SIGINT (Ctrl-C) set
//! it ([`StopFlag::on_signals`]) and turns [`Stopped`] into the exit status 128 + signal, so a
//! requeued task resumes where this one stopped; the Python package raises it on
//! `KeyboardInterrupt`, with no process-wide handler. The library never installs one.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

/// The signal that asked the run to stop (0: none yet); clones share it.
#[derive(Clone, Debug, Default)]
pub struct StopFlag(Arc<AtomicUsize>);

/// SIGINT's number, which a caller without signals (Python's `KeyboardInterrupt`) raises.
pub const SIGINT: i32 = signal_hook::consts::SIGINT;

impl StopFlag {
    /// A flag set by SIGTERM and SIGINT from now on; a second SIGINT ends the process at
    /// once (exit status 130). Process-wide: only the CLI calls it.
    pub fn on_signals() -> std::io::Result<StopFlag> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let flag = StopFlag::default();
        let stopping = Arc::new(AtomicBool::new(false));
        // The shutdown must be registered first: the first SIGINT finds `stopping` false.
        signal_hook::flag::register_conditional_shutdown(SIGINT, 130, Arc::clone(&stopping))?;
        signal_hook::flag::register(SIGINT, stopping)?;
        for signal in [SIGTERM, SIGINT] {
            signal_hook::flag::register_usize(signal, Arc::clone(&flag.0), signal as usize)?;
        }
        Ok(flag)
    }

    /// Asks the run to stop, as if `signal` had arrived.
    pub fn raise(&self, signal: i32) {
        let _ = self.0.compare_exchange(0, signal.max(1) as usize, Ordering::SeqCst, Ordering::SeqCst);
    }

    /// The signal received, if any.
    pub fn signal(&self) -> Option<i32> {
        match self.0.load(Ordering::SeqCst) {
            0 => None,
            s => Some(s as i32),
        }
    }
}

/// A run stopped by a signal after recording what it finished.
#[derive(Debug)]
pub struct Stopped {
    pub signal: i32,
    /// What the run says about where it stopped and how to go on.
    pub detail: String,
}

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match self.signal {
            signal_hook::consts::SIGTERM => "SIGTERM",
            signal_hook::consts::SIGINT => "SIGINT",
            _ => "a signal",
        };
        write!(f, "stopped by {name}: {}", self.detail)
    }
}

impl std::error::Error for Stopped {}

impl Stopped {
    /// The exit status a shell gives a process ended by this signal.
    pub fn exit_code(&self) -> i32 {
        128 + self.signal
    }
}
