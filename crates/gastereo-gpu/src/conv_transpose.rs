//! Transposed convolutions without bias (see `gastereo_ref::conv_transpose`), computed as stride-1
//! phase convolutions: every output element gathers the taps of its phase, nothing is scattered.

use crate::conv::{block_override, out_windows, to_small, weight_grad, whole_blocks, Taps, OUT_WINDOWS};
use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{ConvGeometry, ConvParams, Result};

shader!("conv_transpose");

const WG: usize = 64;
const WB: usize = 8;

/// `big[n,b,Q] = Σ_a Σ_{k in Q's phase} small[n,a,(Q+p−k)/s] · w[a,b,k]`.
pub(crate) fn to_big(gpu: &Gpu, t: &Taps, small: &GpuTensor, w: &GpuTensor) -> Result<GpuTensor> {
    let out = gpu.empty(&t.big_shape())?;
    let (a_per, b_win) = t.chunk_plan(gpu, "conv_transpose")?;
    // Output channels per dispatch: up to OUT_WINDOWS windows of b_win.
    let b_per = whole_blocks(b_win * OUT_WINDOWS);
    let (ss, bs, kv): (usize, usize, usize) = (t.small.iter().product(), t.big.iter().product(), t.kvol());
    for n in 0..t.batch {
        for (j, a) in pieces(t.a, a_per).enumerate() {
            let (wx, base_x) = small.window(gpu, (n * t.a + a.0) * ss, a.1 * ss)?;
            let (ww, base_w) = w.window(gpu, a.0 * t.b * kv, a.1 * t.b * kv)?;
            for b in pieces(t.b, b_per) {
                let wy = out_windows(gpu, &out, n * t.b + b.0, b.1, b_win, bs)?;
                let per_phase = t.big[2].div_ceil(t.stride[2]).div_ceil(WB) * t.stride[2];
                let (ob, overrides) = block_override(b.1);
                let invocations = b.1.div_ceil(ob) * t.big[0] * t.big[1] * per_phase;
                let mut p = t.words(a, b);
                p.extend([base_x, base_w, wy[0].1, (j > 0) as u32, invocations as u32]);
                p.extend([b_win as u32, wy[1].1, wy[2].1]);
                let windows = [wx, ww, wy[0].0, wy[1].0, wy[2].0];
                gpu.dispatch_with(
                    Kernel { shader: &SHADER, entry: "conv_transpose_forward" },
                    &overrides,
                    &p,
                    &windows,
                    grid(invocations.div_ceil(WG)),
                );
            }
        }
    }
    Ok(out)
}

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
