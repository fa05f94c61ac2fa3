use super::device::Gpu;
use gastereo_core::{Error, Result};

/// Timestamp queries around every compute pass recorded while timing is on, in as many query sets
/// as the passes need.
pub struct Timing {
    sets: Vec<wgpu::QuerySet>,
    used: u32,
    /// `shader::entry` of every timed pass, in recording order.
    kernels: Vec<String>,
}

/// GPU time of the passes recorded while timing was on.
#[derive(Debug, Clone)]
pub struct KernelTimes {
    /// Summed over all passes, in seconds.
    pub seconds: f64,
    pub passes: u32,
    /// Seconds and passes per kernel (`shader::entry`), the slowest first.
    pub by_kernel: Vec<(String, f64, u32)>,
}

/// Queries per set: wgpu's `QUERY_SET_MAX_QUERIES`, two per pass.
const QUERIES: u32 = 4096;

impl Timing {
    /// The timestamp writes of the next pass, opening a new query set when the last one is full.
    pub(crate) fn next_pass(&mut self, device: &wgpu::Device, kernel: String) -> wgpu::ComputePassTimestampWrites<'_> {
        self.kernels.push(kernel);
        if self.used == QUERIES || self.sets.is_empty() {
            self.sets.push(device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("kernel timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: QUERIES,
            }));
            self.used = 0;
        }
        self.used += 2;
        wgpu::ComputePassTimestampWrites {
            query_set: self.sets.last().expect("just made"),
            beginning_of_pass_write_index: Some(self.used - 2),
            end_of_pass_write_index: Some(self.used - 1),
        }
    }
}

impl Gpu {
    /// Starts timing the kernels recorded from now on with GPU timestamps. Returns false where the
    /// adapter has no timestamp queries.
    pub fn start_timing(&self) -> bool {
        if !self.has_timestamps() {
            return false;
        }
        self.flush();
        *self.timing.lock().unwrap() = Some(Timing { sets: Vec::new(), used: 0, kernels: Vec::new() });
        true
    }

    /// Stops timing and returns the GPU time of the passes recorded since [`Gpu::start_timing`].
    pub fn stop_timing(&self) -> Result<KernelTimes> {
        let Some(t) = self.timing.lock().unwrap().take() else {
            return Err(Error::Gpu("timing was not started".into()));
        };
        let period = self.queue.get_timestamp_period() as f64 * 1e-9;
        let mut per_pass = Vec::with_capacity(t.kernels.len());
        for (i, set) in t.sets.iter().enumerate() {
            let used = if i + 1 == t.sets.len() { t.used } else { QUERIES };
            let resolve = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps"),
                size: used as u64 * 8,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            self.with_encoder(|e| e.resolve_query_set(set, 0..used, &resolve, 0));
            let stamps: Vec<u64> = bytemuck::pod_collect_to_vec(&self.read_back(&resolve, used as u64 * 8)?);
            per_pass.extend(stamps.chunks(2).map(|p| p[1].wrapping_sub(p[0]) as f64 * period));
        }
        let mut by_kernel: Vec<(String, f64, u32)> = Vec::new();
        for (kernel, seconds) in t.kernels.into_iter().zip(&per_pass) {
            match by_kernel.iter_mut().find(|k| k.0 == kernel) {
                Some(k) => (k.1, k.2) = (k.1 + seconds, k.2 + 1),
                None => by_kernel.push((kernel, *seconds, 1)),
            }
        }
        by_kernel.sort_by(|a, b| b.1.total_cmp(&a.1));
        Ok(KernelTimes { seconds: per_pass.iter().sum(), passes: per_pass.len() as u32, by_kernel })
    }
}
