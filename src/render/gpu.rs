//! The wgpu device: every backend requested, Vulkan preferred, a clear error when none exists.

use crate::config::BackendChoice;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

/// What the manifest and logs say about the adapter.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct AdapterReport {
    pub name: String,
    pub backend: String,
    pub device_type: String,
    pub driver: String,
    pub driver_info: String,
    /// Where frames were composited: "gpu", or "cpu" and why (`gpu_job::Renderers`).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub compositing: String,
}

impl std::fmt::Display for AdapterReport {
    /// "name (backend, device type)", as logs and summaries print it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({}, {})", self.name, self.backend, self.device_type)
    }
}

/// The wgpu backends to request for a config's choice.
fn backends(choice: BackendChoice) -> wgpu::Backends {
    match choice {
        BackendChoice::Auto => wgpu::Backends::all(),
        BackendChoice::Vulkan => wgpu::Backends::VULKAN,
        BackendChoice::Gl => wgpu::Backends::GL,
    }
}

/// Keeps Mesa's Vulkan device-select layer from probing the window systems: with no
/// display it prints "error: XDG_RUNTIME_DIR is invalid or not set in the environment." twice
/// (libwayland's, from the layer's `wl_display_connect`) and then works, which reads like a
/// failure in a headless tool. The layer only orders devices, and arsynth ranks adapters
/// itself, so it is turned off (`NODEVICE_SELECT=1`) unless the user set it or chose a device
/// with `MESA_VK_DEVICE_SELECT`. Setting the environment is only sound before other threads
/// run, so the CLI calls this first thing in `main`.
pub fn skip_window_system_probe() {
    if std::env::var_os("NODEVICE_SELECT").is_none() && std::env::var_os("MESA_VK_DEVICE_SELECT").is_none() {
        std::env::set_var("NODEVICE_SELECT", "1");
    }
}

pub(crate) struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: AdapterReport,
    pub backend: wgpu::Backend,
    /// A software rasterizer (lavapipe, llvmpipe): its "GPU" passes run on the CPU's cores.
    pub software: bool,
}

/// No adapter could be opened: the message says why and what to install (the Python package
/// raises `RuntimeError` for it).
#[derive(Debug)]
pub struct NoAdapter(String);

impl std::fmt::Display for NoAdapter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NoAdapter {}

const INSTALL_HINT: &str = "install a driver: `apt-get install mesa-vulkan-drivers` (Vulkan, lavapipe) \
or Mesa's EGL/GL (`apt-get install libegl1 libgl1-mesa-dri`, llvmpipe)";

/// The backends by name, e.g. "Vulkan or GL".
fn describe(backends: wgpu::Backends) -> String {
    let names =
        [(wgpu::Backends::VULKAN, "Vulkan"), (wgpu::Backends::GL, "GL"), (wgpu::Backends::METAL, "Metal"), (wgpu::Backends::DX12, "DX12")];
    let found: Vec<&str> = names.iter().filter(|(b, _)| backends.contains(*b)).map(|(_, n)| *n).collect();
    if found.is_empty() {
        format!("{backends:?}")
    } else {
        found.join(" or ")
    }
}

impl GpuContext {
    /// Opens the best adapter of the backends `choice` allows.
    pub(crate) fn new(choice: BackendChoice) -> Result<GpuContext> {
        let backends = backends(choice);
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::all()));
        if adapters.is_empty() {
            return Err(NoAdapter(format!("no GPU adapter found for {}; {INSTALL_HINT}", describe(backends))).into());
        }
        // Vulkan first, then GL; within a backend a real GPU before a software one.
        let rank = |a: &wgpu::Adapter| {
            let info = a.get_info();
            let backend = match info.backend {
                wgpu::Backend::Vulkan => 0,
                wgpu::Backend::Gl => 1,
                _ => 2,
            };
            let kind = match info.device_type {
                wgpu::DeviceType::DiscreteGpu => 0,
                wgpu::DeviceType::IntegratedGpu => 1,
                wgpu::DeviceType::VirtualGpu => 2,
                wgpu::DeviceType::Cpu => 3,
                wgpu::DeviceType::Other => 4,
            };
            (backend, kind)
        };
        adapters.sort_by_key(rank);
        let mut errors = Vec::new();
        for adapter in adapters {
            let info = adapter.get_info();
            let downlevel = adapter.get_downlevel_capabilities();
            if !downlevel.flags.contains(wgpu::DownlevelFlags::COMPUTE_SHADERS) {
                errors.push(format!("{} ({:?}): no compute shaders", info.name, info.backend));
                continue;
            }
            let limits = adapter.limits();
            let request = adapter.request_device(&wgpu::DeviceDescriptor {
                label: Some("arsynth"),
                // Timestamps between passes when offered (bench's per-pass times); rendering
                // does not depend on them.
                required_features: adapter.features() & super::timing::features(),
                required_limits: limits,
                experimental_features: wgpu::ExperimentalFeatures::disabled(),
                memory_hints: wgpu::MemoryHints::Performance,
                trace: wgpu::Trace::Off,
            });
            match pollster::block_on(request) {
                Ok((device, queue)) => {
                    let adapter = AdapterReport {
                        name: info.name.clone(),
                        backend: format!("{:?}", info.backend),
                        device_type: format!("{:?}", info.device_type),
                        driver: info.driver.clone(),
                        driver_info: info.driver_info.clone(),
                        compositing: String::new(),
                    };
                    log::info!("GPU adapter: {} ({}, {}, {})", adapter.name, adapter.backend, adapter.device_type, adapter.driver_info);
                    let software = info.device_type == wgpu::DeviceType::Cpu;
                    return Ok(GpuContext { device, queue, adapter, backend: info.backend, software });
                }
                Err(e) => errors.push(format!("{} ({:?}): {e}", info.name, info.backend)),
            }
        }
        Err(anyhow::Error::from(NoAdapter(format!("no usable GPU adapter: {}; {INSTALL_HINT}", errors.join("; ")))))
            .context("opening the GPU device")
    }
}
