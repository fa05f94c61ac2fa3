//! Transposed convolutions without bias (see `gastereo_ref::conv_transpose`), computed as stride-1
//! phase convolutions: every output element gathers the taps of its phase, nothing is scattered.
//! The kernels are the ones a convolution's backward uses, kept with the others in `crate::conv`.

use crate::conv::{to_big, to_small, weight_grad, Taps};
use crate::runtime::{Gpu, GpuTensor};
use gastereo_core::{ConvGeometry, ConvParams, Result};

fn transpose_taps(x: &[usize], w: &GpuTensor, p: ConvParams) -> Result<Taps> {
    let g = ConvGeometry::conv_transpose(x, w.shape(), p)?;
    Ok(Taps {
        batch: g.batch,
        a: g.in_channels,
        b: g.out_channels,
        small: g.in_dims,
        big: g.out_dims,
        kernel: g.kernel,
        stride: g.stride,
        padding: g.padding,
        rank: x.len(),
    })
}

/// `ConvTranspose2d` / `ConvTranspose3d` without bias; weight (Ci, Co, k…).
pub fn conv_transpose(gpu: &Gpu, x: &GpuTensor, w: &GpuTensor, p: ConvParams) -> Result<GpuTensor> {
    let t = transpose_taps(x.shape(), w, p)?;
    to_big(gpu, &t, x, w)
}

/// Gradients of [`conv_transpose`] for its input and its weight.
pub fn conv_transpose_backward(
    gpu: &Gpu,
    x: &GpuTensor,
    w: &GpuTensor,
    gy: &GpuTensor,
    p: ConvParams,
) -> Result<(GpuTensor, GpuTensor)> {
    Ok((conv_transpose_backward_input(gpu, x.shape(), w, gy, p)?, conv_transpose_backward_weight(gpu, x, w, gy, p)?))
}

fn backward_taps(x: &[usize], w: &GpuTensor, gy: &GpuTensor, p: ConvParams) -> Result<Taps> {
    let t = transpose_taps(x, w, p)?;
    t.check("conv_transpose_backward", "output gradient", gy, &t.big_shape())?;
    Ok(t)
}

/// The gradient of [`conv_transpose`] for its input (of shape `x_shape`).
pub fn conv_transpose_backward_input(
    gpu: &Gpu,
    x_shape: &[usize],
    w: &GpuTensor,
    gy: &GpuTensor,
    p: ConvParams,
) -> Result<GpuTensor> {
    to_small(gpu, &backward_taps(x_shape, w, gy, p)?, gy, w)
}

/// The gradient of [`conv_transpose`] for its weight.
pub fn conv_transpose_backward_weight(
    gpu: &Gpu,
    x: &GpuTensor,
    w: &GpuTensor,
    gy: &GpuTensor,
    p: ConvParams,
) -> Result<GpuTensor> {
    weight_grad(gpu, &backward_taps(x.shape(), w, gy, p)?, x, gy)
}
