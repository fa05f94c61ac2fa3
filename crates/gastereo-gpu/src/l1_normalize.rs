//! `F.normalize(p=1)` along one axis (see `gastereo_ref::l1_normalize`).

use crate::axis::{around, run, Arg};
use crate::runtime::{Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{Error, Result};

shader!("l1_normalize");

pub fn l1_normalize(gpu: &Gpu, x: &GpuTensor, axis: usize) -> Result<GpuTensor> {
    let dims = around("l1_normalize", x.shape(), axis)?;
    let y = gpu.empty(x.shape());
    let args = [
        Arg {
            tensor: x,
            len: dims.1,
            output: false,
        },
        Arg {
            tensor: &y,
            len: dims.1,
            output: true,
        },
    ];
    run(
        gpu,
        Kernel {
            shader: &SHADER,
            entry: "l1_normalize",
        },
        dims,
        &args,
    )?;
    Ok(y)
}

pub fn l1_normalize_backward(
    gpu: &Gpu,
    x: &GpuTensor,
    gy: &GpuTensor,
    axis: usize,
) -> Result<GpuTensor> {
    let dims = around("l1_normalize_backward", x.shape(), axis)?;
    if gy.shape() != x.shape() {
        return Err(Error::shape(
            "l1_normalize_backward",
            format!("gradient {:?} vs input {:?}", gy.shape(), x.shape()),
        ));
    }
    let gx = gpu.empty(x.shape());
    let args = [
        Arg {
            tensor: x,
            len: dims.1,
            output: false,
        },
        Arg {
            tensor: gy,
            len: dims.1,
            output: false,
        },
        Arg {
            tensor: &gx,
            len: dims.1,
            output: true,
        },
    ];
    run(
        gpu,
        Kernel {
            shader: &SHADER,
            entry: "l1_normalize_backward",
        },
        dims,
        &args,
    )?;
    Ok(gx)
}
