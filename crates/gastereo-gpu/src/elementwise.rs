//! ReLU, multiplication by a constant, elementwise addition and channel concatenation (see
//! `gastereo_ref::elementwise`).

use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{Error, Result};

shader!("elementwise");

const WG: usize = 256;

fn same_shape(op: &'static str, a: &GpuTensor, b: &GpuTensor) -> Result<()> {
    if a.shape() != b.shape() {
        return Err(Error::shape(op, format!("{:?} vs {:?}", a.shape(), b.shape())));
    }
    Ok(())
}

/// Runs a flat kernel over equal-shaped tensors, window by window; `extra` follows the windows'
/// offsets in the parameters.
fn flat(gpu: &Gpu, entry: &'static str, tensors: &[&GpuTensor], extra: &[u32]) -> Result<()> {
    let total = tensors[0].numel();
    for (start, len) in pieces(total, gpu.max_window_elems()) {
        let mut windows = Vec::new();
        let mut params = vec![len as u32];
        for t in tensors {
            let (w, base) = t.window(gpu, start, len)?;
            windows.push(w);
            params.push(base);
        }
        params.extend_from_slice(extra);
        gpu.dispatch(Kernel { shader: &SHADER, entry }, &params, &windows, grid(len.div_ceil(WG)));
    }
    Ok(())
}

pub fn relu(gpu: &Gpu, x: &GpuTensor) -> Result<GpuTensor> {
    let y = gpu.empty(x.shape())?;
    flat(gpu, "relu", &[x, &y], &[])?;
    Ok(y)
}

pub fn relu_backward(gpu: &Gpu, x: &GpuTensor, gy: &GpuTensor) -> Result<GpuTensor> {
    same_shape("relu_backward", x, gy)?;
    let gx = gpu.empty(x.shape())?;
    flat(gpu, "relu_backward", &[x, gy, &gx], &[])?;
    Ok(gx)
}

/// `factor · x` (the factor rounded to f32).
pub fn scale(gpu: &Gpu, x: &GpuTensor, factor: f64) -> Result<GpuTensor> {
    let y = gpu.empty(x.shape())?;
    flat(gpu, "scale", &[x, &y], &[(factor as f32).to_bits()])?;
    Ok(y)
}

pub fn add(gpu: &Gpu, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
    same_shape("add", a, b)?;
    let y = gpu.empty(a.shape())?;
    flat(gpu, "add", &[a, b, &y], &[])?;
    Ok(y)
}

/// A copy of `x` by a kernel, four floats at a time (`x` of a multiple of 4 elements): the
/// bandwidth ceiling of `gastereo bench`.
pub fn copy(gpu: &Gpu, x: &GpuTensor) -> Result<GpuTensor> {
    if !x.numel().is_multiple_of(4) {
        return Err(Error::shape("copy", format!("{:?}: not a multiple of 4 elements", x.shape())));
    }
    let y = gpu.empty(x.shape())?;
    // Windows of whole vec4s, aligned so that their element offsets are too.
    for (start, len) in pieces(x.numel() / 4, (gpu.max_window_elems() / 4).saturating_sub(64).max(1)) {
        let (wx, bx) = x.window(gpu, 4 * start, 4 * len)?;
        let (wy, by) = y.window(gpu, 4 * start, 4 * len)?;
        let params = [len as u32, bx / 4, by / 4];
        gpu.dispatch(Kernel { shader: &SHADER, entry: "copy" }, &params, &[wx, wy], grid(len.div_ceil(WG)));
    }
    Ok(y)
}

/// `torch.cat(parts, dim=1)`, as buffer copies: per sample, each part is one contiguous block.
pub fn concat(gpu: &Gpu, parts: &[&GpuTensor]) -> Result<GpuTensor> {
    let first = parts.first().ok_or_else(|| Error::shape("concat", "no inputs"))?;
    for p in parts {
        if p.shape().len() != first.shape().len() || p.dim(0) != first.dim(0) || p.shape()[2..] != first.shape()[2..] {
            return Err(Error::shape("concat", format!("{:?} vs {:?} outside dim 1", p.shape(), first.shape())));
        }
    }
    let mut shape = first.shape().to_vec();
    shape[1] = parts.iter().map(|p| p.dim(1)).sum();
    let y = gpu.empty(&shape)?;
    let n = first.dim(0);
    let (row, mut offset) = (y.numel() / n, 0);
    for p in parts {
        let len = p.numel() / n;
        for b in 0..n {
            gpu.copy(p, b * len, &y, b * row + offset, len);
        }
        offset += len;
    }
    Ok(y)
}

/// Splits the gradient of [`concat()`] into one tensor per part, given their channel counts.
pub fn concat_backward(gpu: &Gpu, gy: &GpuTensor, channels: &[usize]) -> Result<Vec<GpuTensor>> {
    if channels.iter().sum::<usize>() != gy.dim(1) {
        return Err(Error::shape("concat_backward", format!("channels {channels:?} do not sum to {:?}", gy.shape())));
    }
    let n = gy.dim(0);
    let inner: usize = gy.shape()[2..].iter().product();
    let row = gy.numel() / n;
    let mut offset = 0;
    let mut parts = Vec::new();
    for &c in channels {
        let mut shape = gy.shape().to_vec();
        shape[1] = c;
        let part = gpu.empty(&shape)?;
        for b in 0..n {
            gpu.copy(gy, b * row + offset, &part, b * c * inner, c * inner);
        }
        offset += c * inner;
        parts.push(part);
    }
    Ok(parts)
}
