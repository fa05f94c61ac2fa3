//! Convolutions without bias (see `gastereo_ref::conv`), and the kernels a transposed convolution
//! shares with them.
//!
//! A convolution and a transposed one relate a "small" side (conv output, transposed input) to a
//! "big" side through the same taps `big = small·s − p + k`, with a weight laid out (a, b, K…): a
//! channels on the small side, b on the big side. Three kernels cover both ops, forward and backward:
//! gather to the small side (`conv_forward`, or `conv_forward_tiled` on GPUs), phase-gather to the
//! big side (`conv_transpose_forward`) and the weight gradient (`conv_weight_grad`, or
//! `conv_weight_grad_blocked` on CPU adapters).

use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel, Window};
use crate::shader;
use gastereo_core::{ConvGeometry, ConvParams, Error, Result};

shader!("conv");
// The phase gather to the big side, a transposed convolution's forward and a convolution's input
// gradient.
shader!(TRANSPOSE_SHADER, "conv_transpose");

const WG: usize = 64;
/// Output channels per invocation at most (the shaders' `OB` override, see [`block_override`]).
const OB: usize = 8;
const WB: usize = 8;
/// Output channels and positions per workgroup of `conv_forward_tiled`.
const TM: usize = 32;
const TN: usize = 64;

/// Channels per chunk rounded down to whole register blocks where a chunk holds more than one.
fn whole_blocks(per_chunk: usize) -> usize {
    if per_chunk > OB {
        per_chunk / OB * OB
    } else {
        per_chunk
    }
}

/// The register block of a chunk of `channels`: `OB`, or fewer where the chunk is smaller.
fn block_override(channels: usize) -> (usize, [(&'static str, u32); 1]) {
    let ob = channels.min(OB);
    (ob, [("OB", ob as u32)])
}

/// The tap relation of a (transposed) convolution in small/big terms.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Taps {
    pub batch: usize,
    pub a: usize,
    pub b: usize,
    pub small: [usize; 3],
    pub big: [usize; 3],
    pub kernel: [usize; 3],
    pub stride: [usize; 3],
    pub padding: [usize; 3],
    /// Rank of the tensors (4 or 5), for their shapes.
    pub rank: usize,
}

impl Taps {
    pub fn small_shape(&self) -> Vec<usize> {
        self.shape(self.a, self.small)
    }

    pub fn big_shape(&self) -> Vec<usize> {
        self.shape(self.b, self.big)
    }

    pub fn weight_shape(&self) -> Vec<usize> {
        let mut s = vec![self.a, self.b];
        s.extend_from_slice(&self.kernel[3 - (self.rank - 2)..]);
        s
    }

    fn shape(&self, c: usize, dims: [usize; 3]) -> Vec<usize> {
        let mut s = vec![self.batch, c];
        s.extend_from_slice(&dims[3 - (self.rank - 2)..]);
        s
    }

    pub fn kvol(&self) -> usize {
        self.kernel.iter().product()
    }

    fn small_slab(&self) -> usize {
        self.small.iter().product()
    }

    fn big_slab(&self) -> usize {
        self.big.iter().product()
    }

    /// Chunk sizes over a (bounded by the small side and the weight rows) and over b.
    pub(crate) fn chunk_plan(&self, gpu: &Gpu, op: &str) -> Result<(usize, usize)> {
        let a = gpu
            .units_per_window(self.small_slab(), op)?
            .min(gpu.units_per_window(self.b * self.kvol(), &format!("{op} weight"))?);
        Ok((a, gpu.units_per_window(self.big_slab(), op)?))
    }

    /// The uniform words shared by both shaders' `Geometry` up to the bases.
    pub fn words(&self, (a0, a_len): (usize, usize), (b0, b_len): (usize, usize)) -> Vec<u32> {
        let mut v = vec![self.a, self.b, a0, a_len, b0, b_len];
        v.extend(self.small);
        v.extend(self.big);
        v.extend(self.kernel);
        v.extend(self.stride);
        v.extend(self.padding);
        v.into_iter().map(|x| x as u32).collect()
    }

    pub(crate) fn check(&self, op: &'static str, what: &str, t: &GpuTensor, want: &[usize]) -> Result<()> {
        if t.shape() != want {
            return Err(Error::shape(op, format!("{what} is {:?}, expected {want:?}", t.shape())));
        }
        Ok(())
    }
}

/// Where the big side of [`to_small`] comes from: a tensor; tensors concatenated along channels
/// (read in place, each chunk within one part); or a function making channels `b0..b0 + len` of
/// sample `n` on demand, as (len, …). The last two serve inputs too big to exist whole.
pub(crate) enum Big<'a> {
    Tensor(&'a GpuTensor),
    Parts(&'a [&'a GpuTensor]),
    Produced(&'a dyn Fn(usize, (usize, usize)) -> Result<GpuTensor>),
}

/// How the gather to the small side (a convolution's forward) is spread over the device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ForwardVariant {
    /// An invocation per (8 output channels, 8 output columns) accumulating in registers, no
    /// workgroup memory or barriers: for adapters that emulate a GPU on the CPU, where barriers
    /// cost more than the loads they save.
    Blocked,
    /// A workgroup-tiled implicit GEMM (`conv_forward_tiled`: 32 channels × 64 positions per
    /// workgroup, inputs and weights staged in workgroup memory): for discrete and integrated GPUs.
    Tiled,
}

impl ForwardVariant {
    /// The variant for `gpu`'s kind of adapter.
    pub fn for_adapter(gpu: &Gpu) -> ForwardVariant {
        if gpu.emulated() {
            ForwardVariant::Blocked
        } else {
            ForwardVariant::Tiled
        }
    }
}

/// `big[n,b,Q] = Σ_a Σ_{k in Q's phase} small[n,a,(Q+p−k)/s] · w[a,b,k]`.
pub(crate) fn to_big(gpu: &Gpu, t: &Taps, small: &GpuTensor, w: &GpuTensor) -> Result<GpuTensor> {
    let out = gpu.empty(&t.big_shape())?;
    let (a_per, b_win) = t.chunk_plan(gpu, "conv_transpose")?;
    // Output channels per dispatch: up to OUT_WINDOWS windows of b_win.
    let b_per = whole_blocks(b_win * out_window_count(gpu));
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
                    Kernel { shader: &TRANSPOSE_SHADER, entry: "conv_transpose_forward" },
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

/// `small[n,a] = Σ_b Σ_k w[a,b,k] · big[n,b]` (the `conv_forward` kernels).
pub(crate) fn to_small(gpu: &Gpu, t: &Taps, big: &GpuTensor, w: &GpuTensor) -> Result<GpuTensor> {
    to_small_from(gpu, t, Big::Tensor(big), w, ForwardVariant::for_adapter(gpu))
}

/// Output windows one `conv_forward` or `conv_transpose_forward` dispatch writes through.
const OUT_WINDOWS: usize = 3;

/// The output windows a dispatch may use on `gpu`: one where writable bindings must not overlap.
fn out_window_count(gpu: &Gpu) -> usize {
    if gpu.separate_writes() {
        1
    } else {
        OUT_WINDOWS
    }
}

/// The windows of channels `first..first + len` of `out` (slabs of `slab` elements), `per_window`
/// channels each, with their element bases; those past the chunk are spare buffers (never
/// written).
fn out_windows<'a>(
    gpu: &'a Gpu,
    out: &'a GpuTensor,
    first: usize,
    len: usize,
    per_window: usize,
    slab: usize,
) -> Result<Vec<(Window<'a>, u32)>> {
    let mut windows = Vec::with_capacity(OUT_WINDOWS);
    for (c0, n) in pieces(len, per_window) {
        windows.push(out.window(gpu, (first + c0) * slab, n * slab)?);
    }
    while windows.len() < OUT_WINDOWS {
        windows.push((gpu.spare(windows.len() - 1), 0));
    }
    Ok(windows)
}

pub(crate) fn to_small_from(
    gpu: &Gpu,
    t: &Taps,
    big: Big,
    w: &GpuTensor,
    variant: ForwardVariant,
) -> Result<GpuTensor> {
    let out = gpu.empty(&t.small_shape())?;
    let (ss, bs, kv) = (t.small_slab(), t.big_slab(), t.kvol());
    // Output channels per window, and per dispatch (up to OUT_WINDOWS windows, one weight window).
    let a_win = gpu.units_per_window(ss, "conv")?;
    let a_per = whole_blocks((a_win * out_window_count(gpu)).min(gpu.units_per_window(t.b * kv, "conv weight")?));
    let b_per = gpu.units_per_window(bs, "conv")?;
    // (part, channel offset of the part, its channels): chunks of b never straddle two parts.
    let parts: Vec<(Option<&GpuTensor>, usize, usize)> = match &big {
        Big::Tensor(x) => vec![(Some(*x), 0, t.b)],
        Big::Parts(list) => {
            list.iter().scan(0, |o, p| Some((Some(*p), std::mem::replace(o, *o + p.dim(1)), p.dim(1)))).collect()
        }
        Big::Produced(_) => vec![(None, 0, t.b)],
    };
    for n in 0..t.batch {
        for a in pieces(t.a, a_per) {
            let wy = out_windows(gpu, &out, n * t.a + a.0, a.1, a_win, ss)?;
            let (ww, base_w) = w.window(gpu, a.0 * t.b * kv, a.1 * t.b * kv)?;
            let chunks =
                parts.iter().flat_map(|&(part, offset, c)| pieces(c, b_per).map(move |b| (part, offset, c, b)));
            for (j, (part, offset, c, (b0, len))) in chunks.enumerate() {
                let produced = match (&big, part) {
                    (Big::Produced(make), _) => Some(make(n, (b0, len))?),
                    _ => None,
                };
                let (wx, base_x) = match (part, &produced) {
                    (Some(x), _) => x.window(gpu, (n * c + b0) * bs, len * bs)?,
                    (None, Some(chunk)) => chunk.window(gpu, 0, len * bs)?,
                    (None, None) => unreachable!("produced above"),
                };
                let (ob, overrides) = block_override(a.1);
                let (entry, invocations) = match variant {
                    ForwardVariant::Blocked => {
                        ("conv_forward", a.1.div_ceil(ob) * t.small[0] * t.small[1] * t.small[2].div_ceil(WB))
                    }
                    ForwardVariant::Tiled => ("conv_forward_tiled", a.1.div_ceil(TM) * ss.div_ceil(TN) * WG),
                };
                let mut p = t.words(a, (offset + b0, len));
                p.extend([base_x, base_w, wy[0].1, (j > 0) as u32, invocations as u32]);
                p.extend([a_win as u32, wy[1].1, wy[2].1]);
                let windows = [wx, ww, wy[0].0, wy[1].0, wy[2].0];
                let kernel = Kernel { shader: &SHADER, entry };
                gpu.dispatch_with(kernel, &overrides, &p, &windows, grid(invocations.div_ceil(WG)));
            }
        }
    }
    Ok(out)
}

/// `conv(concat(parts), w)` without the concatenation: each chunk of input channels is read from
/// its part in place. GA-Net's `Conv2x` concatenates 64 channels at 1/3 resolution, 2.6 GiB at
/// 1296×1152.
pub fn conv_of_concat(gpu: &Gpu, parts: &[&GpuTensor], w: &GpuTensor, p: ConvParams) -> Result<GpuTensor> {
    let first = parts.first().ok_or_else(|| Error::shape("conv", "no parts to concatenate"))?;
    let mut shape = first.shape().to_vec();
    shape[1] = parts.iter().map(|p| p.dim(1)).sum();
    for part in parts {
        if part.shape()[0] != shape[0] || part.shape()[2..] != shape[2..] {
            return Err(Error::shape("concat", format!("{:?} vs {:?} outside dim 1", part.shape(), first.shape())));
        }
    }
    let t = conv_taps(&shape, w, p)?;
    to_small_from(gpu, &t, Big::Parts(parts), w, ForwardVariant::for_adapter(gpu))
}

/// Output positions one weight-gradient dispatch sums over.
const ROW_SUM: usize = 4096;

/// Channels a × b of one invocation of `conv_weight_grad_blocked` (AB, BB).
const GRAD_BLOCK: (usize, usize) = (8, 4);

/// How a weight gradient is spread over the device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightGradVariant {
    /// An invocation per (a, b, kd, kh), each summing its row of taps: the most invocations, for
    /// a discrete GPU.
    PerTap,
    /// An invocation per (8 channels a, 4 channels b, kd, kh), four output columns at a time:
    /// 4.8 FMAs per load at kernel width 3 and a 32nd of the invocations, for adapters that
    /// emulate a GPU on the CPU (kernel widths up to 4; wider ones run
    /// [`WeightGradVariant::PerTap`]).
    Blocked,
}

impl WeightGradVariant {
    /// The variant for `gpu`'s kind of adapter.
    pub fn for_adapter(gpu: &Gpu) -> WeightGradVariant {
        if gpu.emulated() {
            WeightGradVariant::Blocked
        } else {
            WeightGradVariant::PerTap
        }
    }
}

/// `gw[a,b,k] = Σ_n Σ_P small[n,a,P] · big[n,b,P·s − p + k]`, by the adapter's variant.
pub(crate) fn weight_grad(gpu: &Gpu, t: &Taps, small: &GpuTensor, big: &GpuTensor) -> Result<GpuTensor> {
    weight_grad_with(gpu, t, small, big, WeightGradVariant::for_adapter(gpu))
}

fn weight_grad_with(
    gpu: &Gpu,
    t: &Taps,
    small: &GpuTensor,
    big: &GpuTensor,
    variant: WeightGradVariant,
) -> Result<GpuTensor> {
    if t.kernel[2] > 8 {
        return Err(Error::shape("conv_backward", format!("kernel width {} > 8", t.kernel[2])));
    }
    let (entry, (a_block, b_block)) = match variant {
        WeightGradVariant::Blocked if t.kernel[2] <= 4 => ("conv_weight_grad_blocked", GRAD_BLOCK),
        _ => ("conv_weight_grad", (1, 1)),
    };
    let gw = gpu.empty(&t.weight_shape())?;
    let (a_per, b_per) = t.chunk_plan(gpu, "conv weight gradient")?;
    let (ss, bs, kv) = (t.small_slab(), t.big_slab(), t.kvol());
    for a in pieces(t.a, a_per) {
        let (wg, base_w) = gw.window(gpu, a.0 * t.b * kv, a.1 * t.b * kv)?;
        for b in pieces(t.b, b_per) {
            for n in 0..t.batch {
                let (ws, base_s) = small.window(gpu, (n * t.a + a.0) * ss, a.1 * ss)?;
                let (wb, base_b) = big.window(gpu, (n * t.b + b.0) * bs, b.1 * bs)?;
                let invocations = a.1.div_ceil(a_block) * b.1.div_ceil(b_block) * t.kernel[0] * t.kernel[1];
                // Each dispatch sums over at most ROW_SUM output positions: one long sum over
                // 16384 or more (a 128 × 128 map) left its results unwritten on lavapipe.
                let rows = t.small[0] * t.small[1];
                let per = (ROW_SUM / t.small[2].max(1)).max(1);
                for (k, chunk) in pieces(rows, per).enumerate() {
                    let mut p = t.words(a, b);
                    p.extend([base_b, base_w, base_s, (n > 0 || k > 0) as u32, invocations as u32]);
                    p.extend([0, 0, 0, chunk.0 as u32, chunk.1 as u32]);
                    let windows = [ws, wb, wg];
                    gpu.dispatch(Kernel { shader: &SHADER, entry }, &p, &windows, grid(invocations.div_ceil(WG)));
                }
            }
        }
    }
    Ok(gw)
}

pub(crate) fn conv_taps(x: &[usize], w: &GpuTensor, p: ConvParams) -> Result<Taps> {
    let g = ConvGeometry::conv(x, w.shape(), p)?;
    Ok(Taps {
        batch: g.batch,
        a: g.out_channels,
        b: g.in_channels,
        small: g.out_dims,
        big: g.in_dims,
        kernel: g.kernel,
        stride: g.stride,
        padding: g.padding,
        rank: x.len(),
    })
}

/// `Conv2d` / `Conv3d` without bias; weight (Co, Ci, k…).
pub fn conv(gpu: &Gpu, x: &GpuTensor, w: &GpuTensor, p: ConvParams) -> Result<GpuTensor> {
    conv_with(gpu, x, w, p, ForwardVariant::for_adapter(gpu))
}

/// [`conv`] by a given variant (the tests force each).
pub fn conv_with(gpu: &Gpu, x: &GpuTensor, w: &GpuTensor, p: ConvParams, variant: ForwardVariant) -> Result<GpuTensor> {
    let t = conv_taps(x.shape(), w, p)?;
    to_small_from(gpu, &t, Big::Tensor(x), w, variant)
}

/// Gradients of [`conv`] for its input and its weight.
pub fn conv_backward(
    gpu: &Gpu,
    x: &GpuTensor,
    w: &GpuTensor,
    gy: &GpuTensor,
    p: ConvParams,
) -> Result<(GpuTensor, GpuTensor)> {
    Ok((conv_backward_input(gpu, x.shape(), w, gy, p)?, conv_backward_weight(gpu, x, w, gy, p)?))
}

fn backward_taps(x: &[usize], w: &GpuTensor, gy: &GpuTensor, p: ConvParams) -> Result<Taps> {
    let t = conv_taps(x, w, p)?;
    t.check("conv_backward", "output gradient", gy, &t.small_shape())?;
    Ok(t)
}

/// The gradient of [`conv`] for its input (of shape `x_shape`).
pub fn conv_backward_input(
    gpu: &Gpu,
    x_shape: &[usize],
    w: &GpuTensor,
    gy: &GpuTensor,
    p: ConvParams,
) -> Result<GpuTensor> {
    to_big(gpu, &backward_taps(x_shape, w, gy, p)?, gy, w)
}

/// The gradient of [`conv`] for its weight.
pub fn conv_backward_weight(
    gpu: &Gpu,
    x: &GpuTensor,
    w: &GpuTensor,
    gy: &GpuTensor,
    p: ConvParams,
) -> Result<GpuTensor> {
    conv_backward_weight_with(gpu, x, w, gy, p, WeightGradVariant::for_adapter(gpu))
}

/// [`conv_backward_weight`] by a given variant (the tests force each).
pub fn conv_backward_weight_with(
    gpu: &Gpu,
    x: &GpuTensor,
    w: &GpuTensor,
    gy: &GpuTensor,
    p: ConvParams,
    variant: WeightGradVariant,
) -> Result<GpuTensor> {
    weight_grad_with(gpu, &backward_taps(x.shape(), w, gy, p)?, gy, x, variant)
}
