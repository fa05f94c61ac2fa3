//! `nn.Softmin(dim=1)` (see `gastereo_ref::softmin`).

use crate::axis::{around, run, Arg};
use crate::runtime::{Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{Error, Result};

shader!("softmin");

pub fn softmin(gpu: &Gpu, x: &GpuTensor) -> Result<GpuTensor> {
    let dims = around("softmin", x.shape(), 1)?;
    let p = gpu.empty(x.shape());
    let args = [
        Arg {
            tensor: x,
            len: dims.1,
            output: false,
        },
        Arg {
            tensor: &p,
            len: dims.1,
            output: true,
        },
    ];
    run(
        gpu,
        Kernel {
            shader: &SHADER,
            entry: "softmin",
        },
        dims,
        &args,
    )?;
    Ok(p)
}

/// From the output `p` of [`softmin`].
pub fn softmin_backward(gpu: &Gpu, p: &GpuTensor, gy: &GpuTensor) -> Result<GpuTensor> {
    let dims = around("softmin_backward", p.shape(), 1)?;
    if gy.shape() != p.shape() {
        return Err(Error::shape(
            "softmin_backward",
            format!("gradient {:?} vs output {:?}", gy.shape(), p.shape()),
        ));
    }
    let gx = gpu.empty(p.shape());
    let args = [
        Arg {
            tensor: p,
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
            entry: "softmin_backward",
        },
        dims,
        &args,
    )?;
    Ok(gx)
}
