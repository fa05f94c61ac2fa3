use std::collections::HashMap;

/// Reuses storage buffers by size class, so a forward pass does not allocate per op.
/// Sizes round up to a class of at most 1/8 more, which bounds the waste.
/// It also counts the bytes held, for the peak a forward pass needs.
#[derive(Default)]
pub struct BufferPool {
    free: HashMap<u64, Vec<wgpu::Buffer>>,
    live_bytes: u64,
    peak_bytes: u64,
}

/// The smallest class ≥ `bytes`: m·2^k with 8 ≤ m < 16, at least 256 bytes.
pub fn size_class(bytes: u64) -> u64 {
    let b = bytes.max(256);
    let shift = (64 - b.leading_zeros()).saturating_sub(4);
    b.div_ceil(1 << shift) << shift
}

impl BufferPool {
    /// A buffer of at least `bytes`, reused or new; `None` where the device is out of memory.
    pub fn take(&mut self, device: &wgpu::Device, bytes: u64) -> Option<wgpu::Buffer> {
        let class = size_class(bytes);
        let buffer = match self.free.get_mut(&class).and_then(Vec::pop) {
            Some(b) => b,
            None => {
                let descriptor = wgpu::BufferDescriptor {
                    label: Some("tensor"),
                    size: class,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                };
                // A browser answers the error scope only through its event loop, which a
                // synchronous allocation cannot wait for: there, running out of memory is reported
                // by the device's error handler instead.
                #[cfg(target_arch = "wasm32")]
                let b = device.create_buffer(&descriptor);
                #[cfg(not(target_arch = "wasm32"))]
                let b = {
                    let scope = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
                    let b = device.create_buffer(&descriptor);
                    if pollster::block_on(scope.pop()).is_some() {
                        return None;
                    }
                    b
                };
                b
            }
        };
        self.live_bytes += class;
        self.peak_bytes = self.peak_bytes.max(self.live_bytes);
        Some(buffer)
    }

    pub fn give_back(&mut self, buffer: wgpu::Buffer) {
        self.live_bytes -= buffer.size();
        self.free.entry(buffer.size()).or_default().push(buffer);
    }

    pub fn peak_bytes(&self) -> u64 {
        self.peak_bytes
    }
}

#[cfg(test)]
mod tests {
    use super::size_class;

    #[test]
    fn size_classes_waste_at_most_an_eighth() {
        for bytes in [1u64, 255, 256, 257, 1000, 4096, 4097, 123_456_789, 1 << 31] {
            let c = size_class(bytes);
            assert!(c >= bytes && c >= 256);
            assert!(c <= (bytes.max(256) as f64 * 1.125) as u64 + 1, "{bytes} -> {c}");
        }
    }
}
