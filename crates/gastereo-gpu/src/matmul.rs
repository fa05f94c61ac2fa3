//! A plain matmul, `C = A·B` (see `gastereo_ref::matmul`): not an op of the models, the compute
//! ceiling `gastereo bench` holds the convolutions to.

use crate::runtime::{Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{shapes, Error, Result};

shader!("matmul");

/// A (M, K) times B (K, N), M and N multiples of 8; each operand within one storage binding.
pub fn matmul(gpu: &Gpu, a: &GpuTensor, b: &GpuTensor) -> Result<GpuTensor> {
    let [m, k, n] = shapes::matmul(a.shape(), b.shape())?;
    if !m.is_multiple_of(8) || !n.is_multiple_of(8) {
        return Err(Error::shape("matmul", format!("M and N must be multiples of 8; got {m}×{k}×{n}")));
    }
    let c = gpu.empty(&[m, n])?;
    let params = [m, n, k].map(|v| v as u32);
    let groups = [(n / 8).div_ceil(16) as u32, (m / 8).div_ceil(4) as u32, 1];
    gpu.dispatch(
        Kernel { shader: &SHADER, entry: "matmul" },
        &params,
        &[a.whole(gpu)?, b.whole(gpu)?, c.whole(gpu)?],
        groups,
    );
    Ok(c)
}
