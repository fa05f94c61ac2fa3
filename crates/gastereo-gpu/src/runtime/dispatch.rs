use super::device::Gpu;

/// A WGSL file of `shaders/`, embedded at build time.
#[derive(Debug)]
pub struct Shader {
    pub name: &'static str,
    pub source: &'static str,
}

/// One entry point of a shader.
#[derive(Clone, Copy, Debug)]
pub struct Kernel {
    pub shader: &'static Shader,
    pub entry: &'static str,
}

/// A byte range of a buffer bound as one storage binding.
#[derive(Clone, Copy)]
pub struct Window<'a> {
    pub(crate) buffer: &'a wgpu::Buffer,
    pub(crate) offset: u64,
    pub(crate) size: u64,
}

/// Uniform words every dispatch provides at least.
const PARAM_WORDS: usize = 32;

/// Workgroups per grid dimension that every adapter accepts.
const MAX_GROUPS: u32 = 65535;

/// Spreads `groups` workgroups over a 2D grid; kernels rebuild the linear index from
/// `num_workgroups` and skip the surplus.
pub fn grid(groups: usize) -> [u32; 3] {
    let groups = groups.max(1) as u32;
    if groups <= MAX_GROUPS {
        [groups, 1, 1]
    } else {
        let y = groups.div_ceil(MAX_GROUPS);
        [groups.div_ceil(y), y, 1]
    }
}

impl Gpu {
    /// Runs `f` on the open command encoder; everything recorded is submitted together by
    /// [`Gpu::flush`] (which [`Gpu::download`] calls).
    pub(crate) fn with_encoder<R>(&self, f: impl FnOnce(&mut wgpu::CommandEncoder) -> R) -> R {
        let mut slot = self.encoder.lock().unwrap();
        let encoder = slot.get_or_insert_with(|| self.device.create_command_encoder(&Default::default()));
        f(encoder)
    }

    /// Submits the recorded work.
    pub fn flush(&self) {
        self.submit();
    }

    /// Submits the recorded work and returns its index, if there was any.
    pub(crate) fn submit(&self) -> Option<wgpu::SubmissionIndex> {
        // Held until submitted: another thread's work recorded after this must run after it.
        let mut slot = self.encoder.lock().unwrap();
        let encoder = slot.take()?;
        Some(self.queue.submit([encoder.finish()]))
    }

    /// Calls `f` once everything submitted so far has run (from a later poll).
    pub(crate) fn when_done(&self, f: impl FnOnce() + Send + 'static) {
        self.queue.on_submitted_work_done(f);
    }

    /// Fires the callbacks of the work finished so far, without waiting.
    pub(crate) fn poll_now(&self) -> gastereo_core::Result<()> {
        self.device.poll(wgpu::PollType::Poll).map(|_| ()).map_err(|e| gastereo_core::Error::Gpu(format!("poll: {e}")))
    }

    /// Blocks until submission `index` has run.
    pub(crate) fn wait_for(&self, index: wgpu::SubmissionIndex) -> gastereo_core::Result<()> {
        self.device
            .poll(wgpu::PollType::Wait { submission_index: Some(index), timeout: None })
            .map(|_| ())
            .map_err(|e| gastereo_core::Error::Gpu(format!("poll: {e}")))
    }

    /// Records one dispatch of `kernel` with its parameters (binding 0, a uniform of u32 words;
    /// floats go in as bits) and its storage windows (bindings 1…, in the shader's order).
    pub fn dispatch(&self, kernel: Kernel, params: &[u32], windows: &[Window<'_>], groups: [u32; 3]) {
        self.dispatch_with(kernel, &[], params, windows, groups);
    }

    /// [`Gpu::dispatch`] of a variant of `kernel`, its `override` constants set to `overrides`
    /// (one pipeline per variant, made on first use).
    pub fn dispatch_with(
        &self,
        kernel: Kernel,
        overrides: &[(&'static str, u32)],
        params: &[u32],
        windows: &[Window<'_>],
        groups: [u32; 3],
    ) {
        let pipeline = self.pipelines.get(&self.device, kernel, overrides);
        // Kernels may declare more words than an entry point fills (unused bases): pad with zeros.
        let mut words = params.to_vec();
        words.resize(params.len().max(PARAM_WORDS).div_ceil(4) * 4, 0);
        let uniform = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("params"),
            size: (words.len() * 4) as u64,
            usage: wgpu::BufferUsages::UNIFORM,
            mapped_at_creation: true,
        });
        uniform
            .slice(..)
            .get_mapped_range_mut()
            .expect("mapped at creation")
            .copy_from_slice(bytemuck::cast_slice(&words));
        uniform.unmap();
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }];
        for (i, w) in windows.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: i as u32 + 1,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: w.buffer,
                    offset: w.offset,
                    size: wgpu::BufferSize::new(w.size),
                }),
            });
        }
        let bind_group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(kernel.entry),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &entries,
        });
        self.with_encoder(|encoder| {
            let mut timing = self.timing.lock().unwrap();
            let timestamp_writes = timing.as_mut().map(|t| {
                let variant: String = overrides.iter().map(|(k, v)| format!("[{k}={v}]")).collect();
                t.next_pass(&self.device, format!("{}::{}{variant}", kernel.shader.name, kernel.entry))
            });
            let mut pass = encoder
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(kernel.entry), timestamp_writes });
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
        });
    }
}

/// Declares the `SHADER` of an op module from `shaders/<name>.wgsl` (or another static's name,
/// for a module that holds the kernels of two shaders).
#[macro_export]
macro_rules! shader {
    ($name:literal) => {
        $crate::shader!(SHADER, $name);
    };
    ($static:ident, $name:literal) => {
        static $static: $crate::runtime::Shader = $crate::runtime::Shader {
            name: $name,
            source: include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders/", $name, ".wgsl")),
        };
    };
}
