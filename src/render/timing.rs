//! GPU time per pass, where the adapter can write timestamps between passes
//! (`TIMESTAMP_QUERY` and `TIMESTAMP_QUERY_INSIDE_ENCODERS`: lavapipe and GL through llvmpipe
//! can). A frame writes `STAMPS` timestamps, one before its first pass and one after each
//! [`Pass`], into its own half of the query set (two frames may be in flight); they are
//! resolved and copied out with the frame's targets, so timing adds no wait.

use super::passes::Pass;

/// Timestamps per frame.
pub(crate) const STAMPS: u32 = Pass::ALL.len() as u32 + 1;

pub(crate) struct PassTimer {
    set: wgpu::QuerySet,
    /// Where the queries resolve to, one 256-byte aligned half per frame in flight.
    pub resolved: wgpu::Buffer,
    /// Nanoseconds per timestamp tick.
    period_ns: f64,
    next: u32,
}

/// The features a timer needs.
pub(crate) fn features() -> wgpu::Features {
    wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::TIMESTAMP_QUERY_INSIDE_ENCODERS
}

impl PassTimer {
    /// `None` when the device was opened without [`features`].
    pub(crate) fn new(device: &wgpu::Device, queue: &wgpu::Queue) -> Option<PassTimer> {
        if !device.features().contains(features()) {
            return None;
        }
        let set = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("pass times"),
            ty: wgpu::QueryType::Timestamp,
            count: 2 * STAMPS,
        });
        let resolved = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("pass times"),
            size: 2 * wgpu::QUERY_RESOLVE_BUFFER_ALIGNMENT,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        Some(PassTimer { set, resolved, period_ns: f64::from(queue.get_timestamp_period()), next: 0 })
    }

    /// The half of the query set the next frame writes.
    pub(crate) fn begin(&mut self) -> u32 {
        let half = self.next;
        self.next = 1 - half;
        half
    }

    /// The frame's first timestamp (`after` = `None`), or the one after `after`, of the
    /// frame writing `half`.
    pub(crate) fn mark(&self, encoder: &mut wgpu::CommandEncoder, half: u32, after: Option<Pass>) {
        let k = after.map_or(0, |p| Pass::ALL.iter().position(|&q| q == p).expect("a pass of the list") as u32 + 1);
        encoder.write_timestamp(&self.set, half * STAMPS + k);
    }

    /// Resolves the frame's timestamps into `resolved`; the offset they are at.
    pub(crate) fn resolve(&self, encoder: &mut wgpu::CommandEncoder, half: u32) -> u64 {
        let offset = u64::from(half) * wgpu::QUERY_RESOLVE_BUFFER_ALIGNMENT;
        encoder.resolve_query_set(&self.set, half * STAMPS..(half + 1) * STAMPS, &self.resolved, offset);
        offset
    }

    /// Milliseconds of each pass ([`Pass::ALL`] order) from a frame's raw timestamps.
    pub(crate) fn pass_ms(&self, stamps: &[u64]) -> Vec<f64> {
        stamps.windows(2).map(|w| w[1].saturating_sub(w[0]) as f64 * self.period_ns * 1e-6).collect()
    }
}
