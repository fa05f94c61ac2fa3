//! Where models can run: the GPU adapters wgpu finds, then the two CPU backends.

use crate::engine::Device;

/// One place a model can run, as `gastereo devices` and the Python package list it.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    /// The [`Device`] that runs there.
    pub device: Device,
    /// "NVIDIA H100 …", "llvmpipe (…)", "native CPU backend", "CPU reference".
    pub name: String,
    /// "DiscreteGpu", "Cpu" (an adapter that emulates a GPU), …; "cpu" for the CPU backends.
    pub kind: String,
    /// "Vulkan", "Metal", "Dx12"; "native" for the CPU backends.
    pub backend: String,
    /// The driver and its version; empty for the CPU backends.
    pub driver: String,
    /// The threads it computes on, for the CPU backends.
    pub threads: Option<usize>,
}

/// The GPU adapters (best first, as `auto` prefers them), the native CPU backend, the reference.
pub fn devices() -> Vec<DeviceInfo> {
    let mut found: Vec<DeviceInfo> = gastereo_gpu::adapters()
        .into_iter()
        .map(|a| DeviceInfo {
            device: Device::Gpu,
            name: a.name,
            kind: format!("{:?}", a.device_type),
            backend: format!("{:?}", a.backend),
            driver: format!("{} {}", a.driver, a.driver_info).trim().to_string(),
            threads: None,
        })
        .collect();
    let cpu = |device, name: &str, threads| DeviceInfo {
        device,
        name: name.to_string(),
        kind: "cpu".into(),
        backend: "native".into(),
        driver: String::new(),
        threads: Some(threads),
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    found.push(cpu(Device::Cpu, "native CPU backend", cores));
    found.push(cpu(Device::Ref, "CPU reference", 1));
    found
}
