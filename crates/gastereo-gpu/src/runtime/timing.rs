use super::device::Gpu;
use gastereo_core::{Error, Result};

/// Timestamp queries around every compute pass recorded while timing is on.
pub struct Timing {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    capacity: u32,
    used: u32,
}

const MAX_PASSES: u32 = 2048;

impl Timing {
    pub(crate) fn next_pass(&mut self) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        if self.used + 2 > self.capacity {
            return None;
        }
        self.used += 2;
        Some(wgpu::ComputePassTimestampWrites {
            query_set: &self.queries,
            beginning_of_pass_write_index: Some(self.used - 2),
            end_of_pass_write_index: Some(self.used - 1),
        })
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
        let capacity = MAX_PASSES * 2;
        let queries = self.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("kernel timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: capacity,
        });
        let resolve = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps"),
            size: capacity as u64 * 8,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        *self.timing.lock().unwrap() = Some(Timing { queries, resolve, capacity, used: 0 });
        true
    }

    /// Stops timing and returns the summed GPU time of the passes recorded since
    /// [`Gpu::start_timing`], in seconds, and how many passes it covers.
    pub fn stop_timing(&self) -> Result<(f64, u32)> {
        let Some(t) = self.timing.lock().unwrap().take() else {
            return Err(Error::Gpu("timing was not started".into()));
        };
        if t.used == 0 {
            return Ok((0.0, 0));
        }
        let bytes = t.used as u64 * 8;
        self.with_encoder(|e| e.resolve_query_set(&t.queries, 0..t.used, &t.resolve, 0));
        let raw = self.read_back(&t.resolve, bytes)?;
        let stamps: Vec<u64> = bytemuck::pod_collect_to_vec(&raw);
        let period = self.queue.get_timestamp_period() as f64 * 1e-9;
        let total: u64 = stamps.chunks(2).map(|p| p[1].wrapping_sub(p[0])).sum();
        Ok((total as f64 * period, t.used / 2))
    }
}
