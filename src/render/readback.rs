//! Readback: one copy of every target a frame needs into one staging buffer, one map.
//! Two staging buffers, so one frame can render while the previous one is read back.

use super::targets::{Target, Targets};
use crate::conventions::MAX_OBJECTS_PER_FRAME;
use anyhow::{bail, Context, Result};

/// Where one target's rows land in a staging buffer.
#[derive(Clone, Copy, Debug)]
struct Region {
    offset: u64,
    /// Bytes per row, padded to wgpu's copy alignment.
    row: u32,
    bytes_per_pixel: u32,
}

/// The staging buffer's layout, target by target.
#[derive(Clone, Copy, Debug)]
struct Layout {
    color: Region,
    ids: Region,
    nocs: Region,
    depth: Region,
    coverage: Region,
    shade: Region,
    /// The composited RGB8, packed (`passes::composite`).
    rgb: u64,
    /// The solo pixel counts (u32 per layer) after the images.
    counts: u64,
    /// Then the pass timestamps (u64 each), when the renderer times its passes.
    stamps: u64,
    size: u64,
}

impl Layout {
    fn new(width: u32, height: u32) -> Layout {
        let mut offset = 0u64;
        let mut region = |bytes_per_pixel: u32| {
            let row = super::targets::padded_row(width, bytes_per_pixel);
            let r = Region { offset, row, bytes_per_pixel };
            offset += row as u64 * height as u64;
            r
        };
        let (color, ids, nocs, depth, coverage, shade) = (region(4), region(2), region(8), region(4), region(1), region(1));
        let rgb = offset;
        let counts = rgb + super::passes::composite::packed_len(width, height) as u64;
        let stamps = counts + 4 * MAX_OBJECTS_PER_FRAME as u64;
        let size = stamps + 8 * u64::from(super::timing::STAMPS);
        Layout { color, ids, nocs, depth, coverage, shade, rgb, counts, stamps, size }
    }
}

/// Which optional targets a frame copies.
#[derive(Clone, Copy, Debug)]
pub(super) struct Copies {
    /// The MSAA coverage resolve (without MSAA the colour's alpha is the coverage).
    pub coverage: bool,
    /// The pass timestamps.
    pub stamps: bool,
    /// The shadow catcher's target, when its pass ran.
    pub shade: bool,
    /// The composited RGB (`passes::composite`), instead of the colour, coverage and shade.
    pub rgb: bool,
}

/// A frame's targets, copied out of the mapped staging buffer.
pub(super) struct Readout {
    pub color: Vec<u8>,
    pub ids: Vec<u16>,
    pub nocs: Vec<half::f16>,
    /// f32 bits from the R32Uint target: the same bytes.
    pub depth: Vec<f32>,
    pub coverage: Option<Vec<u8>>,
    pub shade: Option<Vec<u8>>,
    pub rgb: Option<Vec<u8>>,
    pub counts: Vec<u32>,
    /// The frame's pass timestamps (raw ticks), when timed.
    pub stamps: Option<Vec<u64>>,
}

/// A staging buffer waiting for its frame's GPU work.
pub(super) struct InFlight {
    slot: usize,
    submission: wgpu::SubmissionIndex,
    mapped: std::sync::mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
    copies: Copies,
}

pub(super) struct Readback {
    buffers: [wgpu::Buffer; 2],
    next: usize,
    outstanding: [bool; 2],
    layout: Layout,
    width: u32,
    height: u32,
}

impl Readback {
    pub(super) fn new(device: &wgpu::Device, width: u32, height: u32) -> Readback {
        let layout = Layout::new(width, height);
        let staging = || {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size: layout.size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        Readback { buffers: [staging(), staging()], next: 0, outstanding: [false; 2], layout, width, height }
    }

    /// Takes the next staging buffer and records the copies of the frame's targets and the
    /// solo counts into it; an error when two frames already wait to be collected.
    pub(super) fn record(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &Targets,
        counts: &wgpu::Buffer,
        rgb: Option<&wgpu::Buffer>,
        copies: Copies,
    ) -> Result<usize> {
        let slot = self.next;
        if self.outstanding[slot] {
            bail!("two frames are already waiting to be collected");
        }
        self.outstanding[slot] = true;
        self.next = 1 - slot;
        let l = self.layout;
        let all = [
            (&targets.color, l.color, !copies.rgb),
            (&targets.id, l.ids, true),
            (&targets.nocs, l.nocs, true),
            (&targets.depth_out, l.depth, true),
            (&targets.shade, l.shade, copies.shade && !copies.rgb),
        ];
        for (target, region, _) in all.into_iter().filter(|(_, _, copy)| *copy) {
            self.copy(encoder, slot, target, region);
        }
        if let Some(rgb) = rgb.filter(|_| copies.rgb) {
            let bytes = super::passes::composite::packed_len(self.width, self.height) as u64;
            encoder.copy_buffer_to_buffer(rgb, 0, &self.buffers[slot], l.rgb, bytes);
        }
        // The coverage is in one of two places, whichever its resolve wrote (`passes::coverage`).
        let coverage = copies.coverage && !copies.rgb;
        if let Some(resolved) = targets.coverage_resolved.as_ref().filter(|_| coverage) {
            self.copy(encoder, slot, resolved, l.coverage);
        } else if let Some(coverage) = targets.coverage.as_ref().filter(|_| coverage) {
            // Resolved in the readback's own row layout: one copy.
            encoder.copy_buffer_to_buffer(coverage, 0, &self.buffers[slot], l.coverage.offset, coverage.size());
        }
        encoder.copy_buffer_to_buffer(counts, 0, &self.buffers[slot], l.counts, 4 * MAX_OBJECTS_PER_FRAME as u64);
        Ok(slot)
    }

    /// Records the copy of the frame's resolved pass timestamps (at `offset` in `resolved`)
    /// into its staging buffer `slot`, after [`Readback::record`].
    pub(super) fn record_stamps(&self, encoder: &mut wgpu::CommandEncoder, slot: usize, resolved: &wgpu::Buffer, offset: u64) {
        let bytes = 8 * u64::from(super::timing::STAMPS);
        encoder.copy_buffer_to_buffer(resolved, offset, &self.buffers[slot], self.layout.stamps, bytes);
    }

    fn copy(&self, encoder: &mut wgpu::CommandEncoder, slot: usize, target: &Target, region: Region) {
        encoder.copy_texture_to_buffer(
            target.texture.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffers[slot],
                layout: wgpu::TexelCopyBufferLayout {
                    offset: region.offset,
                    bytes_per_row: Some(region.row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d { width: self.width, height: self.height, depth_or_array_layers: 1 },
        );
    }

    /// Asks for the staging buffer to be mapped once `submission` is done.
    pub(super) fn map(&self, slot: usize, submission: wgpu::SubmissionIndex, copies: Copies) -> InFlight {
        let (tx, rx) = std::sync::mpsc::channel();
        self.buffers[slot].slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        InFlight { slot, submission, mapped: rx, copies }
    }

    /// Waits for the frame's GPU work (that frame only: a later one may still be rendering).
    pub(super) fn wait(&self, device: &wgpu::Device, frame: &InFlight) -> Result<()> {
        device
            .poll(wgpu::PollType::Wait { submission_index: Some(frame.submission.clone()), timeout: None })
            .context("waiting for the GPU")?;
        frame.mapped.recv().context("readback callback dropped")?.context("mapping the readback buffer")
    }

    /// Copies the mapped targets out (after [`Readback::wait`]) and frees the buffer.
    pub(super) fn read(&mut self, frame: InFlight) -> Result<Readout> {
        let slot = frame.slot;
        let out = {
            let data = self.buffers[slot].slice(..).get_mapped_range().context("reading the mapped readback buffer")?;
            let l = self.layout;
            let c = l.counts as usize;
            let rgb_len = self.width as usize * self.height as usize * 3;
            let rgb = frame.copies.rgb.then(|| data[l.rgb as usize..l.rgb as usize + rgb_len].to_vec());
            let targets = !frame.copies.rgb;
            Readout {
                color: if targets { self.rows(&data, l.color) } else { Vec::new() },
                ids: self.rows(&data, l.ids),
                nocs: self.rows(&data, l.nocs),
                depth: self.rows(&data, l.depth),
                coverage: (frame.copies.coverage && targets).then(|| self.rows(&data, l.coverage)),
                shade: (frame.copies.shade && targets).then(|| self.rows(&data, l.shade)),
                rgb,
                counts: bytemuck::cast_slice::<u8, u32>(&data[c..c + 4 * MAX_OBJECTS_PER_FRAME]).to_vec(),
                stamps: frame.copies.stamps.then(|| {
                    let s = l.stamps as usize;
                    data[s..s + 8 * super::timing::STAMPS as usize]
                        .chunks_exact(8)
                        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
                        .collect()
                }),
            }
        };
        self.buffers[slot].unmap();
        self.outstanding[slot] = false;
        Ok(out)
    }

    /// One target's rows, straight from the mapped buffer into a typed vector: one copy.
    fn rows<T: bytemuck::Pod + bytemuck::Zeroable>(&self, data: &[u8], r: Region) -> Vec<T> {
        let (w, h) = (self.width as usize, self.height as usize);
        let per_pixel = r.bytes_per_pixel as usize / std::mem::size_of::<T>();
        let mut out: Vec<T> = vec![T::zeroed(); w * h * per_pixel];
        let dst: &mut [u8] = bytemuck::cast_slice_mut(&mut out);
        let line = w * r.bytes_per_pixel as usize;
        for y in 0..h {
            let start = r.offset as usize + y * r.row as usize;
            dst[y * line..(y + 1) * line].copy_from_slice(&data[start..start + line]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regions_are_aligned_and_disjoint() {
        let l = Layout::new(641, 3);
        let regions = [l.color, l.ids, l.nocs, l.depth, l.coverage, l.shade];
        for (r, bpp) in regions.iter().zip([4, 2, 8, 4, 1, 1]) {
            assert_eq!(r.bytes_per_pixel, bpp);
            assert_eq!(r.row % wgpu::COPY_BYTES_PER_ROW_ALIGNMENT, 0);
            assert!(r.row >= 641 * bpp);
            assert_eq!(r.offset % 4, 0);
        }
        for pair in regions.windows(2) {
            assert_eq!(pair[1].offset, pair[0].offset + pair[0].row as u64 * 3);
        }
        assert_eq!(l.rgb, l.shade.offset + l.shade.row as u64 * 3);
        assert_eq!(l.counts, l.rgb + (641 * 3 * 3u64).div_ceil(4) * 4);
        assert_eq!(l.stamps, l.counts + 4 * MAX_OBJECTS_PER_FRAME as u64);
        assert_eq!(l.size, l.stamps + 8 * u64::from(crate::render::timing::STAMPS));
    }
}
