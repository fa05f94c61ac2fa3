use super::device::Gpu;
use super::dispatch::Window;
use super::pool::BufferPool;
use gastereo_core::{Error, Result, Tensor};
use std::sync::{Arc, Mutex};

/// An f32 tensor in one device buffer, which may exceed one storage binding: kernels bind it in
/// windows (see [`GpuTensor::window`]). The buffer returns to the pool on drop.
pub struct GpuTensor {
    buffer: Option<wgpu::Buffer>,
    shape: Vec<usize>,
    pool: Arc<Mutex<BufferPool>>,
}

impl Drop for GpuTensor {
    fn drop(&mut self) {
        if let Some(b) = self.buffer.take() {
            self.pool.lock().unwrap().give_back(b);
        }
    }
}

impl GpuTensor {
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    pub fn dim(&self, axis: usize) -> usize {
        self.shape[axis]
    }

    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    pub(crate) fn buffer(&self) -> &wgpu::Buffer {
        self.buffer.as_ref().expect("live tensor")
    }

    /// The same buffer under another shape with as many elements.
    pub fn reshape(mut self, shape: &[usize]) -> GpuTensor {
        assert_eq!(shape.iter().product::<usize>(), self.numel(), "reshape {:?} to {shape:?}", self.shape);
        self.shape = shape.to_vec();
        self
    }

    /// A binding over the whole tensor (small tensors: weights, per-channel state).
    pub fn whole(&self, gpu: &Gpu) -> Result<Window<'_>> {
        Ok(self.window(gpu, 0, self.numel().max(1))?.0)
    }

    /// A binding over elements `start .. start + len`. Binding offsets must be aligned, so the window
    /// may begin a little earlier: the kernel adds the returned element offset to its indices.
    pub fn window(&self, gpu: &Gpu, start: usize, len: usize) -> Result<(Window<'_>, u32)> {
        assert!(start + len <= self.numel() && len > 0, "window {start}+{len} of {:?}", self.shape);
        let begin = (start as u64 * 4) / gpu.offset_alignment * gpu.offset_alignment;
        let size = (start + len) as u64 * 4 - begin;
        if size > gpu.max_binding_bytes() {
            return Err(Error::Gpu(format!(
                "a window of {size} bytes of tensor {:?} exceeds the {}-byte binding limit",
                self.shape,
                gpu.max_binding_bytes()
            )));
        }
        Ok((Window { buffer: self.buffer(), offset: begin, size }, (start - begin as usize / 4) as u32))
    }
}

impl Gpu {
    /// A tensor whose contents the next kernel overwrites entirely.
    pub fn empty(&self, shape: &[usize]) -> Result<GpuTensor> {
        let bytes = (shape.iter().product::<usize>().max(1) * 4) as u64;
        let too_big = |why: &str| {
            Error::Gpu(format!(
                "a tensor of shape {shape:?} ({:.1} MiB) {why} on {}",
                bytes as f64 / (1 << 20) as f64,
                self.name()
            ))
        };
        if bytes > self.max_buffer_bytes() {
            return Err(too_big(&format!("exceeds the largest buffer, {} MiB,", self.max_buffer_bytes() >> 20)));
        }
        let buffer =
            self.pool.lock().unwrap().take(&self.device, bytes).ok_or_else(|| too_big("does not fit in memory"))?;
        Ok(GpuTensor { buffer: Some(buffer), shape: shape.to_vec(), pool: self.pool.clone() })
    }

    pub fn zeros(&self, shape: &[usize]) -> Result<GpuTensor> {
        let t = self.empty(shape)?;
        self.with_encoder(|e| e.clear_buffer(t.buffer(), 0, None));
        Ok(t)
    }

    /// Copies a host tensor to the device, in order with the recorded kernels.
    pub fn upload(&self, host: &Tensor<f32>) -> Result<GpuTensor> {
        let t = self.empty(host.shape())?;
        let bytes: &[u8] = bytemuck::cast_slice(host.data());
        if !bytes.is_empty() {
            let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("upload"),
                size: bytes.len() as u64,
                usage: wgpu::BufferUsages::MAP_WRITE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: true,
            });
            staging.slice(..).get_mapped_range_mut().expect("mapped at creation").copy_from_slice(bytes);
            staging.unmap();
            self.with_encoder(|e| e.copy_buffer_to_buffer(&staging, 0, t.buffer(), 0, bytes.len() as u64));
        }
        Ok(t)
    }

    /// Runs everything recorded so far and copies the tensor back.
    pub fn download(&self, t: &GpuTensor) -> Result<Tensor<f32>> {
        pollster::block_on(self.download_async(t))
    }

    /// [`Gpu::download`] as a future, for a browser, where the copy arrives through its event
    /// loop (elsewhere the future is ready when first polled).
    pub async fn download_async(&self, t: &GpuTensor) -> Result<Tensor<f32>> {
        let bytes = (t.numel() * 4) as u64;
        if bytes == 0 {
            return Ok(Tensor::zeros(t.shape()));
        }
        let raw = self.read_back_async(t.buffer(), bytes).await?;
        Ok(Tensor::from_vec(t.shape(), bytemuck::pod_collect_to_vec(&raw)))
    }

    /// Copies the first `bytes` of `src` to the host after everything recorded so far.
    pub(crate) fn read_back(&self, src: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>> {
        pollster::block_on(self.read_back_async(src, bytes))
    }

    async fn read_back_async(&self, src: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>> {
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.with_encoder(|e| e.copy_buffer_to_buffer(src, 0, &readback, 0, bytes));
        self.flush();
        let (tx, rx) = futures_channel::oneshot::channel();
        readback.slice(..).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        // Natively the mapping completes in a poll; a browser completes it on its own.
        #[cfg(not(target_arch = "wasm32"))]
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu(format!("poll: {e}")))?;
        rx.await
            .map_err(|_| Error::Gpu("readback callback dropped".into()))?
            .map_err(|e| Error::Gpu(format!("readback: {e}")))?;
        let view = readback.slice(..).get_mapped_range().map_err(|e| Error::Gpu(format!("map: {e}")))?;
        Ok(view.to_vec())
    }
}

impl Gpu {
    /// Records a copy of `len` elements, in order with the kernels.
    pub fn copy(&self, src: &GpuTensor, src_start: usize, dst: &GpuTensor, dst_start: usize, len: usize) {
        assert!(src_start + len <= src.numel() && dst_start + len <= dst.numel(), "copy out of range");
        if len > 0 {
            self.with_encoder(|e| {
                e.copy_buffer_to_buffer(
                    src.buffer(),
                    src_start as u64 * 4,
                    dst.buffer(),
                    dst_start as u64 * 4,
                    len as u64 * 4,
                )
            });
        }
    }
}

/// `count` blocks of `len` elements, block j starting at `start + j·stride`: one sample's rows
/// `y0..y1` of every plane, for example.
#[derive(Clone, Copy, Debug)]
pub struct Blocks {
    pub start: usize,
    pub stride: usize,
    pub count: usize,
    pub len: usize,
}

impl Blocks {
    /// The blocks packed one after another.
    pub fn packed(count: usize, len: usize) -> Blocks {
        Blocks { start: 0, stride: len, count, len }
    }
}

impl Gpu {
    /// Copies block j of `from` in `src` to block j of `to` in `dst` (one copy command each). This is
    /// how ops that need a strip of every plane of a tensor too big for one binding gather it.
    pub fn copy_blocks(&self, src: &GpuTensor, from: Blocks, dst: &GpuTensor, to: Blocks) {
        assert!(from.count == to.count && from.len == to.len, "copy_blocks {from:?} to {to:?}");
        for j in 0..from.count {
            self.copy(src, from.start + j * from.stride, dst, to.start + j * to.stride, from.len);
        }
    }
}

impl Gpu {
    /// Submits the recorded work and waits for the device to finish it.
    pub fn finish(&self) -> Result<()> {
        self.flush();
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu(format!("poll: {e}")))?;
        Ok(())
    }
}
