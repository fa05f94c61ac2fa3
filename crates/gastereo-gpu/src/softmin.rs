//! `nn.Softmin(dim=1)` (see `gastereo_ref::softmin`).

use crate::axis::{unary, unary_backward};
use crate::runtime::{Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::Result;

shader!("softmin");

pub fn softmin(gpu: &Gpu, x: &GpuTensor) -> Result<GpuTensor> {
    unary(gpu, Kernel { shader: &SHADER, entry: "softmin" }, "softmin", x, 1)
}

/// From the output `p` of [`softmin`].
pub fn softmin_backward(gpu: &Gpu, p: &GpuTensor, gy: &GpuTensor) -> Result<GpuTensor> {
    unary_backward(gpu, Kernel { shader: &SHADER, entry: "softmin_backward" }, "softmin_backward", p, gy, 1)
}
