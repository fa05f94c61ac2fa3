use super::dispatch::Kernel;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// Compute pipelines created once per process and kernel: on lavapipe each creation costs
/// 0.5–3 s of LLVM compilation.
#[derive(Default)]
pub struct PipelineCache {
    modules: Mutex<HashMap<&'static str, Arc<wgpu::ShaderModule>>>,
    pipelines: Mutex<HashMap<PipelineKey, Arc<wgpu::ComputePipeline>>>,
}

/// Shader, entry point and the values of its `override` constants.
type PipelineKey = (&'static str, &'static str, Vec<(&'static str, u32)>);

impl PipelineCache {
    /// The pipeline of `kernel` with its `override` constants set to `overrides`.
    pub fn get(
        &self,
        device: &wgpu::Device,
        kernel: Kernel,
        overrides: &[(&'static str, u32)],
    ) -> Arc<wgpu::ComputePipeline> {
        let key = (kernel.shader.name, kernel.entry, overrides.to_vec());
        if let Some(p) = self.pipelines.lock().unwrap().get(&key) {
            return p.clone();
        }
        let module = self
            .modules
            .lock()
            .unwrap()
            .entry(kernel.shader.name)
            .or_insert_with(|| {
                Arc::new(device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(kernel.shader.name),
                    source: wgpu::ShaderSource::Wgsl(kernel.shader.source.into()),
                }))
            })
            .clone();
        let constants: Vec<(&str, f64)> = overrides.iter().map(|&(k, v)| (k, v as f64)).collect();
        let pipeline = Arc::new(device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(kernel.entry),
            layout: None,
            module: &module,
            entry_point: Some(kernel.entry),
            compilation_options: wgpu::PipelineCompilationOptions { constants: &constants, ..Default::default() },
            cache: None,
        }));
        self.pipelines.lock().unwrap().entry(key).or_insert(pipeline).clone()
    }
}
