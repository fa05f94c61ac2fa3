//! `F.normalize(p=1)` along one axis (see `gastereo_ref::l1_normalize`).

use crate::axis::{unary, unary_backward};
use crate::runtime::{Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::Result;

shader!("l1_normalize");

pub fn l1_normalize(gpu: &Gpu, x: &GpuTensor, axis: usize) -> Result<GpuTensor> {
    unary(gpu, Kernel { shader: &SHADER, entry: "l1_normalize" }, "l1_normalize", x, axis)
}

pub fn l1_normalize_backward(gpu: &Gpu, x: &GpuTensor, gy: &GpuTensor, axis: usize) -> Result<GpuTensor> {
    let kernel = Kernel { shader: &SHADER, entry: "l1_normalize_backward" };
    unary_backward(gpu, kernel, "l1_normalize_backward", x, gy, axis)
}
