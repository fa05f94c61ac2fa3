use super::dispatch::Window;
use super::pipelines::PipelineCache;
use super::pool::BufferPool;
use super::timing::Timing;
use gastereo_core::{Error, Result};
use std::sync::{Arc, Mutex};

/// How to pick and configure the device.
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// Case-insensitive part of the adapter's name (e.g. "llvmpipe", "nvidia"); `GASTEREO_ADAPTER`
    /// gives it too. Without one, a discrete GPU is preferred, then integrated, virtual, CPU.
    pub adapter: Option<String>,
    /// Use at most this many bytes per storage binding, below the device's own limit. Tests set a
    /// few KiB to run every op on tensors far larger than one binding.
    pub max_binding_bytes: Option<u64>,
    /// Of the adapters of the most preferred kind, the one at this index (modulo their number):
    /// a data-parallel run gives each rank on a node its own GPU by its rank there.
    pub index: Option<usize>,
}

/// A wgpu device with everything the kernels need.
pub struct Gpu {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    max_binding: u64,
    max_buffer: u64,
    pub(crate) offset_alignment: u64,
    pub(crate) pipelines: PipelineCache,
    pub(crate) pool: Arc<Mutex<BufferPool>>,
    pub(crate) encoder: Mutex<Option<wgpu::CommandEncoder>>,
    pub(crate) timing: Mutex<Option<Timing>>,
    timestamps: bool,
    subgroups: bool,
    /// Tiny buffers for a kernel's unused output bindings: WebGPU rejects a dispatch whose
    /// writable bindings overlap, so they cannot repeat a used one.
    spares: [wgpu::Buffer; 2],
}

/// Validation as the build asks for it (debug builds, `WGPU_VALIDATION`), without the shaders'
/// debug information: it embeds the WGSL as SPIR-V source language 10, which validation layers
/// before 1.3.250 (Debian 12's is 1.3.239) reject on every shader ("Invalid source language
/// operand: 10"). `WGPU_DEBUG=1` still turns it on.
fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: BACKENDS,
        flags: wgpu::InstanceFlags::from_build_config().difference(wgpu::InstanceFlags::DEBUG).with_env(),
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    })
}

/// Vulkan, Metal and DX12 natively; in a browser, its WebGPU.
#[cfg(not(target_arch = "wasm32"))]
const BACKENDS: wgpu::Backends = wgpu::Backends::PRIMARY;
#[cfg(target_arch = "wasm32")]
const BACKENDS: wgpu::Backends = wgpu::Backends::BROWSER_WEBGPU;

/// Every adapter wgpu finds, as (name, device type, backend).
pub fn adapters() -> Vec<wgpu::AdapterInfo> {
    pollster::block_on(instance().enumerate_adapters(BACKENDS)).iter().map(|a| a.get_info()).collect()
}

/// The adapters to choose from. A browser offers one through `requestAdapter` and lists none.
async fn candidates(instance: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    if cfg!(target_arch = "wasm32") {
        let options = wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        };
        instance.request_adapter(&options).await.into_iter().collect()
    } else {
        instance.enumerate_adapters(BACKENDS).await
    }
}

fn preference(t: wgpu::DeviceType) -> u8 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Other => 3,
        wgpu::DeviceType::Cpu => 4,
    }
}

impl Gpu {
    pub fn new(options: &GpuOptions) -> Result<Gpu> {
        pollster::block_on(Gpu::new_async(options))
    }

    /// [`Gpu::new`] as a future, for a browser, which opens its adapter and device through its
    /// event loop.
    pub async fn new_async(options: &GpuOptions) -> Result<Gpu> {
        let wanted = options.adapter.clone().or_else(|| std::env::var("GASTEREO_ADAPTER").ok());
        let mut found = candidates(&instance()).await;
        let names: Vec<String> = found.iter().map(|a| a.get_info().name).collect();
        if let Some(w) = &wanted {
            found.retain(|a| a.get_info().name.to_lowercase().contains(&w.to_lowercase()));
        }
        found.sort_by_key(|a| preference(a.get_info().device_type));
        if let (Some(i), Some(best)) = (options.index, found.first().map(|a| a.get_info().device_type)) {
            found.retain(|a| a.get_info().device_type == best);
            let first = i % found.len();
            found.rotate_left(first);
        }
        let adapter = found.into_iter().next().ok_or_else(|| {
            Error::Gpu(match &wanted {
                Some(w) => format!("no adapter matches {w:?}; found {names:?}"),
                None => {
                    "no GPU adapter found (on Linux without a GPU, install mesa-vulkan-drivers for lavapipe)".into()
                }
            })
        })?;
        let supported = adapter.features();
        let timestamps = supported.contains(wgpu::Features::TIMESTAMP_QUERY);
        let subgroups = supported.contains(wgpu::Features::SUBGROUP);
        let mut features = wgpu::Features::empty();
        features.set(wgpu::Features::TIMESTAMP_QUERY, timestamps);
        features.set(wgpu::Features::SUBGROUP, subgroups);
        let limits = adapter.limits();
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("gastereo"),
                required_features: features,
                required_limits: limits.clone(),
                ..Default::default()
            })
            .await
            .map_err(|e| Error::Gpu(format!("cannot open {}: {e}", adapter.get_info().name)))?;
        let spare = |_| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("spare output"),
                size: 256,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            })
        };
        let spares = [0, 1].map(spare);
        let device_max = (limits.max_storage_buffer_binding_size as u64).min(limits.max_buffer_size);
        let max_binding = options.max_binding_bytes.map_or(device_max, |m| m.min(device_max));
        Ok(Gpu {
            device,
            queue,
            info: adapter.get_info(),
            max_binding,
            max_buffer: limits.max_buffer_size,
            offset_alignment: limits.min_storage_buffer_offset_alignment as u64,
            pipelines: PipelineCache::default(),
            pool: Arc::new(Mutex::new(BufferPool::default())),
            encoder: Mutex::new(None),
            timing: Mutex::new(None),
            timestamps,
            subgroups,
            spares,
        })
    }

    /// The adapter's name, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub fn name(&self) -> &str {
        &self.info.name
    }

    /// Whether the adapter emulates a GPU on the CPU (lavapipe/llvmpipe, SwiftShader, WARP).
    pub fn emulated(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }

    pub fn info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// Bytes one storage binding may hold here.
    pub fn max_binding_bytes(&self) -> u64 {
        self.max_binding
    }

    /// Bytes one buffer (one tensor) may hold here.
    pub fn max_buffer_bytes(&self) -> u64 {
        self.max_buffer
    }

    pub fn has_timestamps(&self) -> bool {
        self.timestamps
    }

    /// The subgroup sizes the adapter may use, (min, max), where its shaders can have subgroup
    /// operations.
    pub fn subgroup_sizes(&self) -> Option<(u32, u32)> {
        self.subgroups.then_some((self.info.subgroup_min_size, self.info.subgroup_max_size))
    }

    /// The largest number of f32 elements a binding window can hold, whatever its start.
    pub fn max_window_elems(&self) -> usize {
        ((self.max_binding - self.offset_alignment) / 4) as usize
    }

    /// The `i`-th spare binding for an output a dispatch does not use (never written).
    pub(crate) fn spare(&self, i: usize) -> Window<'_> {
        Window { buffer: &self.spares[i], offset: 0, size: 256 }
    }

    /// Whether the writable bindings of one dispatch must not overlap at all, so that a kernel
    /// writes one window of a tensor per dispatch: WebGPU validates it (windows start at aligned
    /// offsets, so two windows of one tensor overlap); Vulkan, Metal and DX12 leave it to the
    /// kernel, which never writes an element twice.
    pub fn separate_writes(&self) -> bool {
        cfg!(target_arch = "wasm32")
    }

    /// Peak bytes the buffer pool has held at once.
    pub fn peak_bytes(&self) -> u64 {
        self.pool.lock().unwrap().peak_bytes()
    }
}
