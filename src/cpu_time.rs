//! CPU time, not wall time, for `bench`: what a stage costs on the thread that runs it, and
//! what the whole process spent on all its threads (a software rasterizer's and the driver's
//! included). Wall time on low-priority encoder threads counts their waits; this does not.

use rustix::time::{clock_gettime, ClockId};

/// Milliseconds of CPU the calling thread has used.
pub(crate) fn thread_ms() -> f64 {
    ms(clock_gettime(ClockId::ThreadCPUTime))
}

/// Milliseconds of CPU every thread of the process has used.
pub(crate) fn process_ms() -> f64 {
    ms(clock_gettime(ClockId::ProcessCPUTime))
}

fn ms(t: rustix::time::Timespec) -> f64 {
    t.tv_sec as f64 * 1e3 + t.tv_nsec as f64 * 1e-6
}

/// Thread CPU of the stages of a frame, milliseconds (summed over frames in
/// [`crate::commands`]'s stage times).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct CpuStages {
    /// Background decode (the decoder thread).
    pub decode: f64,
    /// The frame's spec, its CPU geometry and the passes recorded and submitted (the
    /// rendering thread); and waiting for it and copying the targets out.
    pub submit: f64,
    pub collect: f64,
    /// RGB (shade, composite, camera effects), labels and targets (an encoder thread).
    pub produce: f64,
    /// Each file's encoding: RGB (JPEG or PNG), mask PNG, NOCS EXR, depth EXR; then the
    /// targets' NPY, the labels' JSON and every file's hash for the journal.
    pub encode_rgb: f64,
    pub encode_mask: f64,
    pub encode_nocs: f64,
    pub encode_depth: f64,
    pub encode_other: f64,
    pub write: f64,
}

impl CpuStages {
    pub(crate) fn add(&mut self, o: &CpuStages) {
        let (a, b) = (self.fields_mut(), o.fields());
        for (x, y) in a.into_iter().zip(b) {
            *x += y;
        }
    }

    /// (name, milliseconds) in pipeline order.
    pub(crate) fn named(&self) -> [(&'static str, f64); 10] {
        let f = self.fields();
        let names = ["decode bg", "submit", "collect", "composite+labels", "rgb", "mask", "nocs", "depth", "npy+json+hashes", "write"];
        std::array::from_fn(|i| (names[i], f[i]))
    }

    fn fields(&self) -> [f64; 10] {
        [
            self.decode,
            self.submit,
            self.collect,
            self.produce,
            self.encode_rgb,
            self.encode_mask,
            self.encode_nocs,
            self.encode_depth,
            self.encode_other,
            self.write,
        ]
    }

    fn fields_mut(&mut self) -> [&mut f64; 10] {
        [
            &mut self.decode,
            &mut self.submit,
            &mut self.collect,
            &mut self.produce,
            &mut self.encode_rgb,
            &mut self.encode_mask,
            &mut self.encode_nocs,
            &mut self.encode_depth,
            &mut self.encode_other,
            &mut self.write,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thread_time_counts_work_and_not_sleep() {
        let t0 = thread_ms();
        std::thread::sleep(std::time::Duration::from_millis(60));
        let slept = thread_ms() - t0;
        let t1 = thread_ms();
        let mut x = 1u64;
        let started = std::time::Instant::now();
        while started.elapsed().as_millis() < 60 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(std::hint::black_box(1));
        }
        std::hint::black_box(x);
        let busy = thread_ms() - t1;
        assert!(slept < 20.0 && busy > 30.0, "slept {slept} ms of CPU, busy {busy}");
        assert!(process_ms() >= busy);
    }
}
