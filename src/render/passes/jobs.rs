//! The uniform buffer of a compute pass's jobs (a rectangle to resolve, a layer to count):
//! written once a frame, bound either whole (an array the shader indexes) or one job at a
//! time at dynamic offsets.

use crate::render::pipelines::UNIFORM_STRIDE;
use bytemuck::Pod;
use std::marker::PhantomData;

pub(crate) struct JobBuffer<T> {
    pub buffer: wgpu::Buffer,
    /// Bytes from one job to the next.
    stride: u64,
    /// Bound one job at a time (else the whole array).
    dynamic: bool,
    capacity: usize,
    job: PhantomData<T>,
}

impl<T: Pod> JobBuffer<T> {
    /// Jobs packed as an array, bound whole.
    pub(crate) fn packed(device: &wgpu::Device, label: &str, capacity: usize) -> JobBuffer<T> {
        JobBuffer::with_stride(device, label, capacity, std::mem::size_of::<T>() as u64, false)
    }

    /// One job per binding, at dynamic offsets (WebGPU's guaranteed alignment apart).
    pub(crate) fn dynamic(device: &wgpu::Device, label: &str, capacity: usize) -> JobBuffer<T> {
        JobBuffer::with_stride(device, label, capacity, UNIFORM_STRIDE, true)
    }

    fn with_stride(device: &wgpu::Device, label: &str, capacity: usize, stride: u64, dynamic: bool) -> JobBuffer<T> {
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: stride * capacity as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        JobBuffer { buffer, stride, dynamic, capacity, job: PhantomData }
    }

    /// Writes `jobs` (at most the capacity; the rest are left out); how many were written.
    pub(crate) fn write(&self, queue: &wgpu::Queue, jobs: &[T]) -> usize {
        let jobs = &jobs[..jobs.len().min(self.capacity)];
        if jobs.is_empty() {
            return 0;
        }
        let size = std::mem::size_of::<T>();
        let mut bytes = vec![0u8; self.stride as usize * jobs.len()];
        for (slot, job) in bytes.chunks_exact_mut(self.stride as usize).zip(jobs) {
            slot[..size].copy_from_slice(bytemuck::bytes_of(job));
        }
        queue.write_buffer(&self.buffer, 0, &bytes);
        jobs.len()
    }

    /// The binding of one job (dynamic) or of them all (packed).
    pub(crate) fn binding(&self) -> wgpu::BindingResource<'_> {
        let size = if self.dynamic { std::mem::size_of::<T>() as u64 } else { self.stride * self.capacity as u64 };
        wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer: &self.buffer, offset: 0, size: wgpu::BufferSize::new(size) })
    }

    /// The dynamic offset of job `i`.
    pub(crate) fn offset(&self, i: usize) -> u32 {
        (i as u64 * self.stride) as u32
    }
}
