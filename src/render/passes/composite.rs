//! Composite pass: the frame's RGB made where its targets already are. The background photo
//! is uploaded with the frame; compute passes darken it by the shadow catcher, composite the
//! objects over it with the camera effects (gain, motion blur, defocus, sensor noise) and
//! write packed RGB8 for the readback, so the CPU only encodes. The steps, their order and
//! their tables are the CPU path's (`products::rgb`), which stays for adapters that lack
//! what this pass needs and for `render.compositing = "cpu"`; `shaders/composite.wgsl` says
//! how each maps.

use super::{JobBuffer, PassContext};
use crate::conventions::MAX_OBJECTS_PER_FRAME;
use crate::render::extents::{Rect, MAX_SHADE_RECTS};
use crate::render::pipelines::{uniform_entry, COVERAGE_FORMAT, ID_FORMAT};
use crate::render::request::{CompositeRequest, FrameEffects};
use crate::render::targets::Targets;
use bytemuck::{Pod, Zeroable};

/// Storage buffers the pass binds in one stage.
const STORAGE_BUFFERS: u32 = 6;
/// Defocus taps the uniform holds (`camera.defocus_px` ≤ 8: at most 2·24 + 1).
const MAX_KERNEL: usize = 52;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Params {
    image: [u32; 4],
    rect: [u32; 4],
    extra: [u32; 4],
    gain: [f32; 4],
    motion: [f32; 4],
    kernel: [f32; MAX_KERNEL],
    to_linear: [f32; 256],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Job {
    rect: [u32; 4],
}

// `Params::image.w` flags, as the shader names them.
const SHADE: u32 = 1;
const HOLDOUTS: u32 = 2;
const EFFECTS: u32 = 4;
const IN_B: u32 = 8;

/// Where the coverage is (`Params::image.z`).
const COVERAGE_WORDS: u32 = 0;
const COVERAGE_TEXTURE: u32 = 1;
const COVERAGE_ALPHA: u32 = 2;

/// Why an adapter cannot composite frames of `sizes` on the GPU, if it cannot.
pub(crate) fn unsupported(device: &wgpu::Device, sizes: &[(u32, u32)]) -> Option<String> {
    let limits = device.limits();
    if limits.max_storage_buffers_per_shader_stage < STORAGE_BUFFERS {
        return Some(format!(
            "{} storage buffers per stage, the pass binds {STORAGE_BUFFERS}",
            limits.max_storage_buffers_per_shader_stage
        ));
    }
    for &(width, height) in sizes {
        let layer = u64::from(width) * u64::from(height) * 16;
        if limits.max_storage_buffer_binding_size < layer || limits.max_buffer_size < layer {
            return Some(format!("a {width}×{height} layer is {layer} bytes, past the adapter's storage buffer limit"));
        }
    }
    // Its pipelines must build (an adapter may refuse a shader for reasons no limit names).
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    Steps::new(device, &layouts(device));
    pollster::block_on(scope.pop()).map(|e| format!("its compute pipelines do not build: {e}"))
}

/// A frame's compositing: what [`CompositePass::record`] needs beyond the targets.
pub(crate) struct CompositeFrame<'a> {
    pub request: &'a CompositeRequest<'a>,
    /// The objects' screen rectangles, and the catcher's (empty when it did not run).
    pub objects: &'a [Rect],
    pub shade_rects: &'a [Rect],
    pub holdouts: bool,
}

pub(crate) struct CompositePass {
    steps: Steps,
    buffers: Buffers,
    jobs: JobBuffer<Job>,
    group: wgpu::BindGroup,
    job_group: wgpu::BindGroup,
    coverage: u32,
    width: u32,
    height: u32,
}

/// The pass's buffers, sized for its frames once.
struct Buffers {
    /// The frame's photo, packed RGB8.
    background: wgpu::Buffer,
    /// The objects' layer, premultiplied linear RGBA (f32), and the blurs' second copy.
    layer_a: wgpu::Buffer,
    layer_b: wgpu::Buffer,
    /// Packed RGB8, what the readback copies.
    rgb: wgpu::Buffer,
    params: wgpu::Buffer,
    /// `color::encode_fast`'s table.
    to_srgb: wgpu::Buffer,
    /// Bound where the frame's coverage is not a word buffer.
    no_words: wgpu::Buffer,
}

impl Buffers {
    fn new(device: &wgpu::Device, queue: &wgpu::Queue, width: u32, height: u32) -> Buffers {
        let buffer = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size: size.max(16), usage, mapped_at_creation: false })
        };
        let (s, copy_dst) = (wgpu::BufferUsages::STORAGE, wgpu::BufferUsages::COPY_DST);
        // Whole groups of 4 pixels (3 words): `finish` reads and writes the last one whole.
        let packed = (u64::from(width) * u64::from(height)).div_ceil(4) * 12;
        let layer = u64::from(width) * u64::from(height) * 16;
        let to_srgb = buffer("composite to sRGB", 4100, s | copy_dst);
        let mut table = crate::color::encode_fast_table().to_vec();
        table.resize(4100, 0);
        queue.write_buffer(&to_srgb, 0, &table);
        Buffers {
            background: buffer("composite background", packed, s | copy_dst | wgpu::BufferUsages::COPY_SRC),
            layer_a: buffer("composite layer a", layer, s | copy_dst),
            layer_b: buffer("composite layer b", layer, s | copy_dst),
            rgb: buffer("composite rgb", packed, s | copy_dst | wgpu::BufferUsages::COPY_SRC),
            params: buffer("composite params", std::mem::size_of::<Params>() as u64, wgpu::BufferUsages::UNIFORM | copy_dst),
            to_srgb,
            no_words: buffer("composite no words", 16, s),
        }
    }
}

/// The layouts of the pass's two bind groups: what every step reads and writes (group 0, as
/// `shaders/composite.wgsl` declares it) and the job's rectangle (group 1, dynamic).
fn layouts(device: &wgpu::Device) -> [wgpu::BindGroupLayout; 2] {
    let c = wgpu::ShaderStages::COMPUTE;
    let storage = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: c,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let texture = |binding: u32, sample_type| wgpu::BindGroupLayoutEntry {
        binding,
        visibility: c,
        ty: wgpu::BindingType::Texture { sample_type, view_dimension: wgpu::TextureViewDimension::D2, multisampled: false },
        count: None,
    };
    let float = wgpu::TextureSampleType::Float { filterable: false };
    let entries = [
        storage(0, true),
        texture(1, float),
        storage(2, true),
        texture(3, float),
        texture(4, float),
        texture(5, wgpu::TextureSampleType::Uint),
        storage(6, true),
        storage(7, false),
        storage(8, false),
        storage(9, false),
        uniform_entry(10, c, false),
    ];
    [
        device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("composite"), entries: &entries }),
        device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("composite jobs"),
            entries: &[uniform_entry(0, c, true)],
        }),
    ]
}

/// Group 0 over the targets and buffers, and where it finds the coverage (`COVERAGE_*`).
fn bind_group(device: &wgpu::Device, layout: &wgpu::BindGroupLayout, targets: &Targets, b: &Buffers) -> (wgpu::BindGroup, u32) {
    let (coverage, words, coverage_view) = match (&targets.coverage, &targets.coverage_resolved) {
        (Some(words), _) => (COVERAGE_WORDS, words, &targets.shade.view),
        (None, Some(resolved)) => (COVERAGE_TEXTURE, &b.no_words, &resolved.view),
        (None, None) => (COVERAGE_ALPHA, &b.no_words, &targets.shade.view),
    };
    debug_assert_eq!((COVERAGE_FORMAT, ID_FORMAT), (wgpu::TextureFormat::R8Unorm, wgpu::TextureFormat::R16Uint));
    let entry = |binding: u32, resource| wgpu::BindGroupEntry { binding, resource };
    let view = wgpu::BindingResource::TextureView;
    let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("composite"),
        layout,
        entries: &[
            entry(0, b.background.as_entire_binding()),
            entry(1, view(&targets.color.view)),
            entry(2, words.as_entire_binding()),
            entry(3, view(coverage_view)),
            entry(4, view(&targets.shade.view)),
            entry(5, view(&targets.id.view)),
            entry(6, b.to_srgb.as_entire_binding()),
            entry(7, b.layer_a.as_entire_binding()),
            entry(8, b.layer_b.as_entire_binding()),
            entry(9, b.rgb.as_entire_binding()),
            entry(10, b.params.as_entire_binding()),
        ],
    });
    (group, coverage)
}

/// The pass's steps, `shaders/composite.wgsl`'s entry points, in the order they run.
struct Steps {
    layer: wgpu::ComputePipeline,
    motion: wgpu::ComputePipeline,
    blur_h: wgpu::ComputePipeline,
    blur_v: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
}

impl Steps {
    fn new(device: &wgpu::Device, layouts: &[wgpu::BindGroupLayout; 2]) -> Steps {
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("composite"),
            bind_group_layouts: &[Some(&layouts[0]), Some(&layouts[1])],
            immediate_size: 0,
        });
        let module = crate::render::pipelines::shader(device, "composite.wgsl", &[include_str!("../../../shaders/composite.wgsl")]);
        let pipeline = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        Steps {
            layer: pipeline("layer"),
            motion: pipeline("motion"),
            blur_h: pipeline("blur_h"),
            blur_v: pipeline("blur_v"),
            finish: pipeline("finish"),
        }
    }
}

impl CompositePass {
    pub(crate) fn new(device: &wgpu::Device, queue: &wgpu::Queue, targets: &Targets, width: u32, height: u32) -> CompositePass {
        let layouts = layouts(device);
        let steps = Steps::new(device, &layouts);
        let buffers = Buffers::new(device, queue, width, height);
        let (group, coverage) = bind_group(device, &layouts[0], targets, &buffers);
        // Every object's rectangle, then every one the catcher shaded.
        let jobs = JobBuffer::dynamic(device, "composite jobs", MAX_OBJECTS_PER_FRAME + MAX_SHADE_RECTS);
        let job_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("composite jobs"),
            layout: &layouts[1],
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: jobs.binding() }],
        });
        CompositePass { steps, buffers, jobs, group, job_group, coverage, width, height }
    }

    /// The packed RGB8 the frame's passes write, for the readback to copy.
    pub(crate) fn rgb(&self) -> &wgpu::Buffer {
        &self.buffers.rgb
    }

    /// Uploads the frame's background and records the passes. The catcher's target is read
    /// only where `frame.shade_rects` says it ran.
    pub(crate) fn record(&self, cx: &mut PassContext, frame: &CompositeFrame) {
        let (w, h) = (self.width, self.height);
        upload(cx.queue, &self.buffers.background, frame.request.background);
        let effects = frame.request.effects;
        let fx = effects.unwrap_or(FrameEffects::NONE);
        let layer = layer_rect(frame.objects, &fx, w, h);
        let kernel = (fx.defocus_sigma >= 0.05).then(|| crate::filter::gaussian_kernel(fx.defocus_sigma as f64));
        let m = fx.motion_px;
        let motion = m[0].abs() + m[1].abs() >= 0.5;
        let mut flags = 0;
        flags |= if frame.shade_rects.is_empty() { 0 } else { SHADE };
        flags |= if frame.holdouts { HOLDOUTS } else { 0 };
        flags |= if effects.is_some() { EFFECTS } else { 0 };
        flags |= if motion { IN_B } else { 0 };
        let mut params = Params::zeroed();
        params.image = [w, h, self.coverage, flags];
        params.rect = [layer.x, layer.y, layer.right(), layer.bottom()];
        let taps = ((m[0] * m[0] + m[1] * m[1]).sqrt().ceil() as u32 + 1).max(2);
        let radius = kernel.as_ref().map_or(0, |k| k.len() / 2);
        params.extra = [cx.targets.coverage_row / 4, fx.noise_key, radius as u32, taps];
        params.gain = [fx.gain[0], fx.gain[1], fx.gain[2], fx.noise_sigma.max(0.0)];
        params.motion = [m[0], m[1], 0.0, 0.0];
        if let Some(k) = &kernel {
            // Taps −r..=r, as `filter::convolve_separable` indexes them; at most 49
            // (`camera.defocus_px` ≤ 8 is validated).
            params.kernel[..k.len()].copy_from_slice(k);
        }
        params.to_linear = *crate::color::lut_to_linear();
        cx.queue.write_buffer(&self.buffers.params, 0, bytemuck::bytes_of(&params));
        // Jobs: each object's rectangle grown by the reach (the layer's steps and `finish`),
        // then the catcher's (`finish` only).
        let grown: Vec<Rect> = frame.objects.iter().filter(|r| !r.is_empty()).map(|r| grow(*r, fx.reach(), w, h)).collect();
        let rects: Vec<Rect> = grown.iter().chain(frame.shade_rects.iter().filter(|r| !r.is_empty())).copied().collect();
        let jobs: Vec<Job> = rects.iter().map(|r| Job { rect: [r.x, r.y, r.right(), r.bottom()] }).collect();
        let written = self.jobs.write(cx.queue, &jobs);
        let layer_bytes = layer.area() * 16;
        if layer_bytes > 0 {
            cx.encoder.clear_buffer(&self.buffers.layer_a, 0, Some(layer_bytes));
            cx.encoder.clear_buffer(&self.buffers.layer_b, 0, Some(layer_bytes));
        }
        debug_assert_eq!(written, rects.len(), "the job buffer holds every rectangle a frame can have");
        let b = &self.buffers;
        cx.encoder.copy_buffer_to_buffer(&b.background, 0, &b.rgb, 0, b.rgb.size());
        let mut pass = cx.encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("composite"), timestamp_writes: None });
        pass.set_bind_group(0, &self.group, &[]);
        let st = &self.steps;
        let mut stages = vec![&st.layer];
        stages.extend(motion.then_some(&st.motion));
        stages.extend(kernel.as_ref().map(|_| [&st.blur_h, &st.blur_v]).into_iter().flatten());
        for stage in stages {
            pass.set_pipeline(stage);
            for (i, r) in grown.iter().enumerate().take(written) {
                pass.set_bind_group(1, &self.job_group, &[self.jobs.offset(i)]);
                pass.dispatch_workgroups(r.w.div_ceil(8), r.h.div_ceil(8), 1);
            }
        }
        pass.set_pipeline(&st.finish);
        for (i, r) in rects[..written].iter().enumerate() {
            pass.set_bind_group(1, &self.job_group, &[self.jobs.offset(i)]);
            // Groups of 4 pixels a row touches: its span, plus one where it starts mid-group.
            pass.dispatch_workgroups((r.w / 4 + 2).div_ceil(64), r.h, 1);
        }
    }
}

/// Bytes of a frame's packed RGB8, rounded up to whole words.
pub(crate) fn packed_len(width: u32, height: u32) -> usize {
    (width as usize * height as usize * 3).div_ceil(4) * 4
}

/// Writes RGB8 bytes into a word buffer (wgpu writes whole words: the tail goes padded).
fn upload(queue: &wgpu::Queue, buffer: &wgpu::Buffer, bytes: &[u8]) {
    let whole = bytes.len() / 4 * 4;
    if whole > 0 {
        queue.write_buffer(buffer, 0, &bytes[..whole]);
    }
    if whole < bytes.len() {
        let mut tail = [0u8; 4];
        tail[..bytes.len() - whole].copy_from_slice(&bytes[whole..]);
        queue.write_buffer(buffer, whole as u64, &tail);
    }
}

/// The objects' layer: their rectangles' bounds grown by the blurs' reach (as the CPU path
/// grows the covered pixels' bounds), within the image; empty without objects.
fn layer_rect(objects: &[Rect], fx: &FrameEffects, width: u32, height: u32) -> Rect {
    let Some(bounds) = objects.iter().filter(|r| !r.is_empty()).copied().reduce(|a, b| a.bounding(&b)) else {
        return Rect::new(0, 0, 0, 0);
    };
    grow(bounds, fx.reach(), width, height)
}

/// `r` grown by `reach` on every side, within the image.
fn grow(r: Rect, reach: u32, width: u32, height: u32) -> Rect {
    let (x0, y0) = (r.x.saturating_sub(reach), r.y.saturating_sub(reach));
    let (x1, y1) = ((r.right() + reach).min(width), (r.bottom() + reach).min(height));
    Rect::new(x0, y0, x1 - x0, y1 - y0)
}
