//! `DisparityRegression`: Σ_d d·p_d over (N, D, H, W) → (N, H, W), or over a window around the most
//! probable plane (see `gastereo_ref::disparity_regression`).

use crate::axis::{run, run_with, Arg};
use crate::runtime::{Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{shapes, Error, Result};

shader!("disparity_regression");

pub fn disparity_regression(gpu: &Gpu, p: &GpuTensor) -> Result<GpuTensor> {
    let [n, d, h, w] = shapes::disparity_regression(p.shape())?;
    let disp = gpu.empty(&[n, h, w])?;
    let args = [Arg { tensor: p, len: d, output: false }, Arg { tensor: &disp, len: 1, output: true }];
    run(gpu, Kernel { shader: &SHADER, entry: "disparity_regression" }, (n, d, h * w), &args)?;
    Ok(disp)
}

/// Over the planes within `k` of each pixel's most probable one, renormalized.
pub fn disparity_regression_window(gpu: &Gpu, p: &GpuTensor, k: usize) -> Result<GpuTensor> {
    let [n, d, h, w] = shapes::disparity_regression(p.shape())?;
    let disp = gpu.empty(&[n, h, w])?;
    let args = [Arg { tensor: p, len: d, output: false }, Arg { tensor: &disp, len: 1, output: true }];
    let kernel = Kernel { shader: &SHADER, entry: "disparity_regression_window" };
    run_with(gpu, kernel, (n, d, h * w), &args, &[k.min(d) as u32])?;
    Ok(disp)
}

pub fn disparity_regression_backward(gpu: &Gpu, p_shape: &[usize], gy: &GpuTensor) -> Result<GpuTensor> {
    let [n, d, h, w] = shapes::disparity_regression(p_shape)?;
    if gy.shape() != [n, h, w] {
        return Err(Error::shape(
            "disparity_regression_backward",
            format!("gradient {:?} for {p_shape:?}", gy.shape()),
        ));
    }
    let gp = gpu.empty(p_shape)?;
    let args = [Arg { tensor: gy, len: 1, output: false }, Arg { tensor: &gp, len: d, output: true }];
    run(gpu, Kernel { shader: &SHADER, entry: "disparity_regression_backward" }, (n, d, h * w), &args)?;
    Ok(gp)
}
