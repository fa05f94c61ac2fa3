//! `DisparityConfidence`: the probability mass (N, D, H, W) on the planes within a radius of each
//! pixel's disparity (N, H, W) (see `gastereo_ref::disparity_confidence`).

use crate::axis::{run_with, Arg};
use crate::runtime::{Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{shapes, Result};

shader!("disparity_confidence");

pub fn disparity_confidence(gpu: &Gpu, p: &GpuTensor, disp: &GpuTensor, radius: usize) -> Result<GpuTensor> {
    let [n, d, h, w] = shapes::disparity_confidence(p.shape(), disp.shape())?;
    let conf = gpu.empty(&[n, h, w])?;
    let args = [
        Arg { tensor: p, len: d, output: false },
        Arg { tensor: disp, len: 1, output: false },
        Arg { tensor: &conf, len: 1, output: true },
    ];
    let kernel = Kernel { shader: &SHADER, entry: "disparity_confidence" };
    run_with(gpu, kernel, (n, d, h * w), &args, &[radius as u32])?;
    Ok(conf)
}
