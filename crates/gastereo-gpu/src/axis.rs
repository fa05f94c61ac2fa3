//! Splitting of ops that work along one axis of an (outer, len, inner) layout, per (outer, inner)
//! position: L1 normalization, softmin, disparity regression.
//!
//! Whole `outer` slices go into one window while they fit. Where one slice (len × inner) is too big
//! for a binding, strips of `inner` are gathered into a packed scratch tensor by copies, processed,
//! and copied back: exact, since every output depends only on its own (outer, inner) position.

use crate::runtime::{grid, pieces, Blocks, Gpu, GpuTensor, Kernel};
use gastereo_core::shapes::{around_axis, same_shape};
use gastereo_core::Result;

/// One piece of work: outers `o0..o0+o_len` of inner positions `i0..i0+i_len`.
#[derive(Clone, Copy, Debug)]
pub struct Piece {
    pub o0: usize,
    pub o_len: usize,
    pub i0: usize,
    pub i_len: usize,
    /// Whole slices in place (windows), or one packed strip (copies).
    pub in_place: bool,
}

pub fn plan(gpu: &Gpu, outer: usize, len: usize, inner: usize) -> Vec<Piece> {
    let max = gpu.max_window_elems();
    if len * inner <= max {
        pieces(outer, max / (len * inner).max(1))
            .map(|(o0, o_len)| Piece { o0, o_len, i0: 0, i_len: inner, in_place: true })
            .collect()
    } else {
        let per = (max / len.max(1)).max(1);
        (0..outer)
            .flat_map(|o| {
                pieces(inner, per).map(move |(i0, i_len)| Piece { o0: o, o_len: 1, i0, i_len, in_place: false })
            })
            .collect()
    }
}

/// The blocks of piece `p` in a tensor laid out (outer, `len`, inner): `len` rows of the strip.
pub fn blocks(p: &Piece, len: usize, inner: usize) -> Blocks {
    Blocks { start: p.o0 * len * inner + p.i0, stride: inner, count: len, len: p.i_len }
}

/// A view of tensor `t` (laid out (outer, `len`, inner)) for piece `p`: its window, or a packed
/// copy of the strip. Returns the tensor to bind and the element range within it.
pub fn input<'a>(gpu: &Gpu, t: &'a GpuTensor, p: &Piece, len: usize, inner: usize) -> Result<Bound<'a>> {
    Ok(if p.in_place {
        Bound::InPlace(t, p.o0 * len * inner, p.o_len * len * inner)
    } else {
        let strip = gpu.empty(&[len, p.i_len])?;
        gpu.copy_blocks(t, blocks(p, len, inner), &strip, Blocks::packed(len, p.i_len));
        Bound::Packed(strip)
    })
}

/// An output for piece `p`: a window of `t`, or a packed scratch tensor to [`Bound::finish`] into `t`.
pub fn output<'a>(gpu: &Gpu, t: &'a GpuTensor, p: &Piece, len: usize, inner: usize) -> Result<Bound<'a>> {
    Ok(if p.in_place {
        Bound::InPlace(t, p.o0 * len * inner, p.o_len * len * inner)
    } else {
        Bound::Packed(gpu.empty(&[len, p.i_len])?)
    })
}

pub enum Bound<'a> {
    InPlace(&'a GpuTensor, usize, usize),
    Packed(GpuTensor),
}

impl Bound<'_> {
    pub fn window(&self, gpu: &Gpu) -> Result<(crate::runtime::Window<'_>, u32)> {
        match self {
            Bound::InPlace(t, start, len) => t.window(gpu, *start, *len),
            Bound::Packed(t) => t.window(gpu, 0, t.numel()),
        }
    }

    /// Copies a packed output strip back into `t`.
    pub fn finish(self, gpu: &Gpu, t: &GpuTensor, p: &Piece, len: usize, inner: usize) {
        if let Bound::Packed(strip) = self {
            gpu.copy_blocks(&strip, Blocks::packed(len, p.i_len), t, blocks(p, len, inner));
        }
    }
}

/// One tensor of an axis op: its extent along the axis (`len`, or 1 for a reduced output) and
/// whether the kernel writes it.
pub struct Arg<'a> {
    pub tensor: &'a GpuTensor,
    pub len: usize,
    pub output: bool,
}

/// Runs `kernel` (uniform: outer, len, inner, then one base per binding) over every piece.
pub fn run(gpu: &Gpu, kernel: Kernel, dims: (usize, usize, usize), args: &[Arg]) -> Result<()> {
    run_with(gpu, kernel, dims, args, &[])
}

/// [`run`] for a kernel with parameters of its own: `extra`, after three bases.
pub fn run_with(
    gpu: &Gpu,
    kernel: Kernel,
    (outer, len, inner): (usize, usize, usize),
    args: &[Arg],
    extra: &[u32],
) -> Result<()> {
    assert!(args.len() <= BASES, "axis kernels bind at most {BASES} tensors");
    for p in plan(gpu, outer, len, inner) {
        let bound: Vec<Bound> = args
            .iter()
            .map(|a| {
                if a.output {
                    output(gpu, a.tensor, &p, a.len, inner)
                } else {
                    input(gpu, a.tensor, &p, a.len, inner)
                }
            })
            .collect::<Result<_>>()?;
        {
            let mut params = vec![p.o_len as u32, len as u32, p.i_len as u32];
            let mut windows = Vec::new();
            for b in &bound {
                let (w, base) = b.window(gpu)?;
                windows.push(w);
                params.push(base);
            }
            params.resize(3 + BASES, 0);
            params.extend_from_slice(extra);
            gpu.dispatch(kernel, &params, &windows, grid((p.o_len * p.i_len).div_ceil(WG)));
        }
        for (b, a) in bound.into_iter().zip(args) {
            if a.output {
                b.finish(gpu, a.tensor, &p, a.len, inner);
            }
        }
    }
    Ok(())
}

const WG: usize = 64;
/// The base slots of an axis kernel's uniform.
const BASES: usize = 3;

/// `y = f(x)` along `axis`, one kernel over (x → y).
pub fn unary(gpu: &Gpu, kernel: Kernel, op: &'static str, x: &GpuTensor, axis: usize) -> Result<GpuTensor> {
    let dims = around_axis(op, x.shape(), axis)?;
    let y = gpu.empty(x.shape())?;
    let args = [Arg { tensor: x, len: dims.1, output: false }, Arg { tensor: &y, len: dims.1, output: true }];
    run(gpu, kernel, dims, &args)?;
    Ok(y)
}

/// The gradient of a [`unary`] op from its input or output `t` and the output gradient `gy`.
pub fn unary_backward(
    gpu: &Gpu,
    kernel: Kernel,
    op: &'static str,
    t: &GpuTensor,
    gy: &GpuTensor,
    axis: usize,
) -> Result<GpuTensor> {
    let dims = around_axis(op, t.shape(), axis)?;
    same_shape(op, "output gradient", gy.shape(), t.shape())?;
    let gx = gpu.empty(t.shape())?;
    let args = [
        Arg { tensor: t, len: dims.1, output: false },
        Arg { tensor: gy, len: dims.1, output: false },
        Arg { tensor: &gx, len: dims.1, output: true },
    ];
    run(gpu, kernel, dims, &args)?;
    Ok(gx)
}
