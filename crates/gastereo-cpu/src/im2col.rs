//! The GEMM engine behind every (transposed) convolution and its gradients.
//!
//! A convolution relates a *big* side (`b = s·s' − p + k` along each axis) and a *small* side `s'`.
//! Three products cover the forward and backward of both ops:
//! - [`down`] (conv forward, transposed-conv input gradient): per small-side row,
//!   `Y[out, row] = Σ_kw W_kw[out, in·kd·kh] · P_kw[in·kd·kh, row]`, where the panel holds each big
//!   row once per phase of the W stride and `P_kw` reads it shifted (`down_row`); never an
//!   im2col of the whole volume;
//! - [`up`] (transposed-conv forward, conv input gradient): per big-side row and parity class,
//!   a gather of the small side with the taps of that class only (no zero insertion, no scatter);
//! - [`weight_grad`]: `dW[a, b·k³] = Σ_tiles A[a, tile] · P[b·k³, tile]ᵀ`, over a fixed partition of
//!   the tiles, so that the sum does not depend on the number of threads.
//!
//! Each GEMM runs single-threaded inside one rayon task (`Parallelism::None`): one level of
//! parallelism, over tiles. Every output element is written by one task, in a fixed order.

use crate::parallel::{reduction_ranges, Shared};
use gastereo_core::{Error, Result, Tensor};
use multiversion::multiversion;
use rayon::prelude::*;

/// The side of an op that is gathered: a tensor, or a value the graph never builds whole.
pub enum Source<'a> {
    /// (N, C, H, W) or (N, C, D, H, W).
    Dense(&'a Tensor),
    /// Channel concatenation of its parts, read in place.
    Concat(Vec<&'a Tensor>),
    /// The concatenation cost volume of left and right features (N, C, H, W), `planes` deep: built
    /// row by row as it is read.
    CostVolume { left: &'a Tensor, right: &'a Tensor, planes: usize },
}

impl Source<'_> {
    /// (N, C, [D, H, W]).
    pub fn dims(&self) -> (usize, usize, [usize; 3]) {
        let spatial = |t: &Tensor| gastereo_core::spatial3(t.shape()).expect("4D or 5D");
        match self {
            Source::Dense(t) => spatial(t),
            Source::Concat(parts) => {
                let (n, _, dims) = spatial(parts[0]);
                (n, parts.iter().map(|p| p.dim(1)).sum(), dims)
            }
            Source::CostVolume { left, planes, .. } => {
                let [n, c, h, w] = *left.shape() else { unreachable!("checked by the graph") };
                (n, 2 * c, [*planes, h, w])
            }
        }
    }

    /// The shape of the value, as the graph has it.
    pub fn shape(&self) -> Vec<usize> {
        match self {
            Source::Dense(t) => t.shape().to_vec(),
            Source::Concat(parts) => {
                let mut s = parts[0].shape().to_vec();
                s[1] = parts.iter().map(|p| p.dim(1)).sum();
                s
            }
            Source::CostVolume { .. } => {
                let (n, c, [d, h, w]) = self.dims();
                vec![n, c, d, h, w]
            }
        }
    }

    /// Row (n, c, d, h) of W values: borrowed where it exists, else built in `scratch`.
    fn row<'s>(&'s self, n: usize, c: usize, d: usize, h: usize, scratch: &'s mut Vec<f32>) -> &'s [f32] {
        let dense_row = |t: &'s Tensor, c: usize| {
            let (_, cs, [dd, hh, ww]) = gastereo_core::spatial3(t.shape()).expect("4D or 5D");
            &t.data()[(((n * cs + c) * dd + d) * hh + h) * ww..][..ww]
        };
        match self {
            Source::Dense(t) => dense_row(t, c),
            Source::Concat(parts) => {
                let mut c = c;
                for p in parts {
                    if c < p.dim(1) {
                        return dense_row(p, c);
                    }
                    c -= p.dim(1);
                }
                unreachable!("channel within the concatenation")
            }
            Source::CostVolume { left, right, .. } => {
                let [_, fc, fh, fw] = *left.shape() else { unreachable!("checked by the graph") };
                let (t, ch) = if c < fc { (left, c) } else { (right, c - fc) };
                let src = &t.data()[((n * fc + ch) * fh + h) * fw..][..fw];
                scratch.clear();
                scratch.resize(fw, 0.0);
                if d < fw {
                    if c < fc {
                        scratch[d..].copy_from_slice(&src[d..]);
                    } else {
                        scratch[d..].copy_from_slice(&src[..fw - d]);
                    }
                }
                scratch
            }
        }
    }
}

impl Source<'_> {
    /// `dst[j]` = row (n, c, d, h) at W index `j·stride + offset`, 0 outside the row: the gather
    /// of [`down_row`], straight from the features for a cost volume.
    fn gather_row(&self, (n, c, d, h): (usize, usize, usize, usize), dst: &mut [f32], stride: usize, offset: isize) {
        match self {
            Source::CostVolume { left, right, .. } => {
                let [_, fc, fh, fw] = *left.shape() else { unreachable!("checked by the graph") };
                let (t, ch) = if c < fc { (left, c) } else { (right, c - fc) };
                let src = &t.data()[((n * fc + ch) * fh + h) * fw..][..fw];
                // Plane d holds left[x] and right[x − d] where x ≥ d, zeros before.
                let shifted = offset - d as isize;
                match (d < fw, c < fc) {
                    (false, _) => dst.fill(0.0),
                    (true, true) => gather_strided(dst, &src[d..], stride, shifted),
                    (true, false) => gather_strided(dst, &src[..fw - d], stride, shifted),
                }
            }
            _ => gather_strided(dst, self.row(n, c, d, h, &mut Vec::new()), stride, offset),
        }
    }
}

/// What a convolution applies to its output as each tile is written, while it is in cache: a
/// per-channel affine map (an inference batch norm) and optionally a ReLU.
pub struct Epilogue {
    pub scale: Vec<f32>,
    pub shift: Vec<f32>,
    pub relu: bool,
}

impl Epilogue {
    /// Applies the map of channel `o` to `values`.
    pub(crate) fn apply(&self, o: usize, values: &mut [f32]) {
        let (a, b) = (self.scale[o], self.shift[o]);
        if self.relu {
            values.iter_mut().for_each(|v| *v = (*v * a + b).max(0.0));
        } else {
            values.iter_mut().for_each(|v| *v = *v * a + b);
        }
    }
}

/// The index relation of a (transposed) convolution in big/small terms.
#[derive(Clone, Copy, Debug)]
pub struct Relation {
    pub batch: usize,
    pub small: [usize; 3],
    pub big: [usize; 3],
    pub kernel: [usize; 3],
    pub stride: [usize; 3],
    pub padding: [usize; 3],
}

impl Relation {
    pub fn of_conv(g: &gastereo_core::ConvGeometry) -> Self {
        let (small, big) = (g.out_dims, g.in_dims);
        Relation { batch: g.batch, small, big, kernel: g.kernel, stride: g.stride, padding: g.padding }
    }

    pub fn of_conv_transpose(g: &gastereo_core::ConvGeometry) -> Self {
        let (small, big) = (g.in_dims, g.out_dims);
        Relation { batch: g.batch, small, big, kernel: g.kernel, stride: g.stride, padding: g.padding }
    }

    fn taps(&self) -> usize {
        self.kernel.iter().product()
    }

    fn small_plane(&self) -> usize {
        self.small.iter().product()
    }

    fn big_plane(&self) -> usize {
        self.big.iter().product()
    }

    /// Small-side rows per tile of [`down`] (a task) and [`weight_grad`] (one GEMM): about 256
    /// columns.
    fn tile_rows(&self) -> usize {
        256usize.div_ceil(self.small[2]).clamp(1, self.small[1])
    }

    /// The tiles (n, small d, first small h, rows) of [`down`], in a fixed order.
    fn tiles(&self) -> Vec<(usize, usize, usize, usize)> {
        let r = self.tile_rows();
        let mut tiles = Vec::new();
        for n in 0..self.batch {
            for d in 0..self.small[0] {
                for h0 in (0..self.small[1]).step_by(r) {
                    tiles.push((n, d, h0, r.min(self.small[1] - h0)));
                }
            }
        }
        tiles
    }
}

/// `Y = alpha·Y + A·B` (`accumulate` picks alpha 1 or 0) for row-major operands with the given
/// row strides, and a column stride `dst_cs` for the destination.
///
/// # Safety
/// The pointers cover the `m × k`, `k × n` and `m × n` ranges their strides describe.
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn gemm_rm(
    m: usize,
    n: usize,
    k: usize,
    dst: *mut f32,
    dst_rs: usize,
    dst_cs: usize,
    lhs: *const f32,
    lhs_rs: usize,
    lhs_cs: usize,
    rhs: *const f32,
    rhs_rs: usize,
    rhs_cs: usize,
    accumulate: bool,
) {
    gemm::gemm(
        m,
        n,
        k,
        dst,
        dst_cs as isize,
        dst_rs as isize,
        accumulate,
        lhs,
        lhs_cs as isize,
        lhs_rs as isize,
        rhs,
        rhs_cs as isize,
        rhs_rs as isize,
        if accumulate { 1.0 } else { 0.0 },
        1.0,
        false,
        false,
        false,
        gemm::Parallelism::None,
    )
}

/// Copies `dst[j] = row[j·stride + offset]` where that index is inside `row`, 0 elsewhere.
fn gather_strided(dst: &mut [f32], row: &[f32], stride: usize, offset: isize) {
    let len = row.len() as isize;
    let s = stride as isize;
    // First and end j with 0 ≤ j·s + offset < len.
    let lo = if offset >= 0 { 0 } else { ((-offset) + s - 1) / s };
    let hi = if offset >= len { 0 } else { ((len - offset + s - 1) / s).min(dst.len() as isize) };
    let (lo, hi) = (lo.min(dst.len() as isize) as usize, hi.max(lo) as usize);
    dst[..lo].fill(0.0);
    dst[hi..].fill(0.0);
    if hi == lo {
        return;
    }
    let start = (lo as isize * s + offset) as usize;
    match stride {
        1 => dst[lo..hi].copy_from_slice(&row[start..start + hi - lo]),
        2 => deinterleave(&mut dst[lo..hi], &row[start..]),
        _ => dst[lo..hi].iter_mut().zip(row[start..].iter().step_by(stride)).for_each(|(v, &x)| *v = x),
    }
}

/// `dst[j] = src[2j]`: the even elements, in pairs that the compiler turns into shuffles (AVX2 too,
/// picked at run time); `src` holds at least `2·dst.len() − 1` values.
#[multiversion(targets("x86_64+avx2+fma"))]
fn deinterleave(dst: &mut [f32], src: &[f32]) {
    let n = dst.len() - 1;
    dst[..n].iter_mut().zip(src[..2 * n].chunks_exact(2)).for_each(|(v, pair)| *v = pair[0]);
    dst[n] = src[2 * n];
}

/// The full im2col panel of one tile of [`weight_grad`]: rows (c, kd, kh, kw), columns (small h,
/// small w).
fn gather_down(
    src: &Source,
    rel: &Relation,
    (n, sd, h0, rows): (usize, usize, usize, usize),
    panel: &mut Vec<f32>,
    row_scratch: &mut Vec<f32>,
) {
    let (_, channels, _) = src.dims();
    let [kd_n, kh_n, kw_n] = rel.kernel;
    let sw = rel.small[2];
    let cols = rows * sw;
    panel.resize(channels * rel.taps() * cols, 0.0);
    for c in 0..channels {
        for kd in 0..kd_n {
            let bd = (sd * rel.stride[0] + kd) as isize - rel.padding[0] as isize;
            for kh in 0..kh_n {
                let base = ((c * kd_n + kd) * kh_n + kh) * kw_n;
                for r in 0..rows {
                    let bh = ((h0 + r) * rel.stride[1] + kh) as isize - rel.padding[1] as isize;
                    let inside = (0..rel.big[0] as isize).contains(&bd) && (0..rel.big[1] as isize).contains(&bh);
                    let row = if inside { Some(src.row(n, c, bd as usize, bh as usize, row_scratch)) } else { None };
                    for kw in 0..kw_n {
                        let dst = &mut panel[(base + kw) * cols + r * sw..][..sw];
                        match row {
                            Some(row) => gather_strided(dst, row, rel.stride[2], kw as isize - rel.padding[2] as isize),
                            None => dst.fill(0.0),
                        }
                    }
                }
            }
        }
    }
}

/// How [`accumulate_taps`] finds tap `kw` of panel row group `j`: at row `j·phases + kw mod
/// stride`, shifted by `kw div stride`, rows of `len`.
#[derive(Clone, Copy)]
struct Taps {
    kw_n: usize,
    phases: usize,
    stride: usize,
    len: usize,
}

/// `y += Σ_j Σ_kw w[j·kw_n + kw] · (tap kw of panel rows j)`, compiled for AVX2 too and picked at
/// run time (the same operations in the same order, so the same result).
#[multiversion(targets("x86_64+avx2+fma"))]
fn accumulate_taps(y: &mut [f32], w: &[f32], panel: &[f32], t: Taps) {
    let cols = y.len();
    for (j, wj) in w.chunks_exact(t.kw_n).enumerate() {
        for (kw, &a) in wj.iter().enumerate() {
            let x = &panel[(j * t.phases + kw % t.stride) * t.len + kw / t.stride..][..cols];
            y.iter_mut().zip(x).for_each(|(y, &x)| *y += a * x);
        }
    }
}

/// `y[x] += a · row[x + offset]` where `x + offset` is inside the row.
#[inline(always)]
fn axpy_shifted(y: &mut [f32], a: f32, row: &[f32], offset: isize) {
    let lo = ((-offset).max(0) as usize).min(y.len());
    let hi = ((row.len() as isize - offset).max(0) as usize).min(y.len()).max(lo);
    if lo < hi {
        let src = &row[(lo as isize + offset) as usize..][..hi - lo];
        y[lo..hi].iter_mut().zip(src).for_each(|(y, &x)| *y += a * x);
    }
}

/// `y[x] += Σ_kw a[kw] · row[x + offset + kw]`, the taps added in order (the same sums as one
/// [`axpy_shifted`] per tap), where every tap is inside the row in one pass that loads and stores
/// `y` once for all taps; tap by tap at the ends.
#[inline(always)]
fn axpy_taps_shifted(y: &mut [f32], a: &[f32], row: &[f32], offset: isize) {
    let span = a.len() as isize - 1;
    let lo = ((-offset).max(0) as usize).min(y.len());
    let hi = ((row.len() as isize - offset - span).max(0) as usize).min(y.len()).max(lo);
    if a.len() != 3 || hi - lo < 8 {
        for (kw, &t) in a.iter().enumerate() {
            axpy_shifted(y, t, row, offset + kw as isize);
        }
        return;
    }
    for (kw, &t) in a.iter().enumerate() {
        axpy_shifted(&mut y[..lo], t, row, offset + kw as isize);
    }
    let start = (lo as isize + offset) as usize;
    let (a0, a1, a2) = (a[0], a[1], a[2]);
    let (r0, r1, r2) = (&row[start..][..hi - lo], &row[start + 1..][..hi - lo], &row[start + 2..][..hi - lo]);
    for (((y, &x0), &x1), &x2) in y[lo..hi].iter_mut().zip(r0).zip(r1).zip(r2) {
        *y = ((*y + a0 * x0) + a1 * x1) + a2 * x2;
    }
    let tail = &mut y[hi..];
    for (kw, &t) in a.iter().enumerate() {
        axpy_shifted(tail, t, row, offset + kw as isize + hi as isize);
    }
}

/// Output row (n, sd, sh) of every output channel `ys[o]` of a unit-stride (along W) convolution,
/// each tap a shifted input row: the panel's order of sums without the panel. Compiled for AVX2
/// too, as [`accumulate_taps`].
#[multiversion(targets("x86_64+avx2+fma"))]
fn accumulate_rows(src: &Source, w: &[f32], rel: &Relation, (n, sd, sh): (usize, usize, usize), ys: &mut [&mut [f32]]) {
    let (_, channels, _) = src.dims();
    let [kd_n, kh_n, kw_n] = rel.kernel;
    let k = channels * rel.taps();
    let mut scratch = Vec::new();
    for y in ys.iter_mut() {
        y.fill(0.0);
    }
    for c in 0..channels {
        for kd in 0..kd_n {
            let bd = (sd * rel.stride[0] + kd) as isize - rel.padding[0] as isize;
            for kh in 0..kh_n {
                let bh = (sh * rel.stride[1] + kh) as isize - rel.padding[1] as isize;
                if !(0..rel.big[0] as isize).contains(&bd) || !(0..rel.big[1] as isize).contains(&bh) {
                    continue;
                }
                let row = src.row(n, c, bd as usize, bh as usize, &mut scratch);
                for (o, y) in ys.iter_mut().enumerate() {
                    let taps = &w[o * k + ((c * kd_n + kd) * kh_n + kh) * kw_n..][..kw_n];
                    axpy_taps_shifted(y, taps, row, -(rel.padding[2] as isize));
                }
            }
        }
    }
}

/// Up to this many output channels, [`down_row`] accumulates rows itself instead of calling gemm.
const FEW_OUTPUTS: usize = 2;

/// The size a panel of [`down_row`] is kept under. Every tap's GEMM reads it again, so it must stay
/// in L2 beside the weights and the output row: on a 512 KiB L2, conv3d 32→32 at GA-Net-deep's
/// KITTI shapes ran at 67 % of the GEMM ceiling with 512 KiB panels and at 77 % with these.
const PANEL_BYTES: usize = 160 << 10;

/// One output row of [`down`]. Along W, tap `kw` reads big position `s·x + kw − p`, which is
/// phase `kw mod s` of the row shifted by `kw div s`: the panel holds every (c, kd, kh) big row
/// once per phase, and the GEMM of tap `kw` reads its phase's rows shifted, with the weights of
/// that tap (every KW-th column of `w`). For 3-wide stride-1 kernels that is a third of a full
/// im2col's gathering.
///
/// # Safety
/// `dst` points at the row's first element of output channel 0; channels are `plane` apart.
#[allow(clippy::too_many_arguments)]
#[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
unsafe fn down_row(
    src: &Source,
    w: &[f32],
    out_channels: usize,
    rel: &Relation,
    (n, sd, sh): (usize, usize, usize),
    dst: *mut f32,
    plane: usize,
    (panel, tile, packed_panel): (&mut Vec<f32>, &mut Vec<f32>, &mut Vec<Vec<u32>>),
    arith: &Arith,
) {
    let (_, channels, _) = src.dims();
    let [kd_n, kh_n, kw_n] = rel.kernel;
    let s = rel.stride[2];
    let phases = s.min(kw_n);
    let sw = rel.small[2];
    if out_channels <= FEW_OUTPUTS && s == 1 && !matches!(src, Source::CostVolume { .. }) {
        // One or two output channels along unit strides: shifted rows of the input straight into
        // the output row, without a panel.
        let mut ys: Vec<&mut [f32]> =
            (0..out_channels).map(|o| std::slice::from_raw_parts_mut(dst.add(o * plane), sw)).collect();
        accumulate_rows(src, w, rel, (n, sd, sh), &mut ys);
        return;
    }
    // gemm copies (packs) a panel whose row is not a whole number of SIMD vectors: such rows are
    // computed 16-aligned into `tile` and copied out.
    let cols = sw.next_multiple_of(16);
    let (out, out_rs) = if cols == sw {
        (dst, plane)
    } else {
        tile.resize(out_channels * cols, 0.0);
        (tile.as_mut_ptr(), cols)
    };
    let len = cols + (kw_n - 1) / s;
    let per_channel = kd_n * kh_n * phases;
    // Input channels in equal chunks whose panel stays under PANEL_BYTES, accumulated into the row.
    let chunk = channels.div_ceil((4 * channels * per_channel * len).div_ceil(PANEL_BYTES));
    let bd0 = (sd * rel.stride[0]) as isize - rel.padding[0] as isize;
    let bh0 = (sh * rel.stride[1]) as isize - rel.padding[1] as isize;
    let k = channels * rel.taps();
    for c0 in (0..channels).step_by(chunk) {
        let cs = chunk.min(channels - c0);
        panel.resize(cs * per_channel * len, 0.0);
        for (r, dst_row) in panel.chunks_exact_mut(len).enumerate() {
            let (c, kd, kh, phase) = (r / per_channel, (r / (kh_n * phases)) % kd_n, (r / phases) % kh_n, r % phases);
            let (bd, bh) = (bd0 + kd as isize, bh0 + kh as isize);
            if (0..rel.big[0] as isize).contains(&bd) && (0..rel.big[1] as isize).contains(&bh) {
                let offset = phase as isize - rel.padding[2] as isize;
                src.gather_row((n, c0 + c, bd as usize, bh as usize), dst_row, s, offset);
            } else {
                dst_row.fill(0.0);
            }
        }
        if out_channels <= FEW_OUTPUTS {
            // One or two output channels: gemm would run a GEMV per row; axpy over the rows.
            for o in 0..out_channels {
                let y = std::slice::from_raw_parts_mut(out.add(o * out_rs), cols);
                if c0 == 0 {
                    y.fill(0.0);
                }
                let taps = Taps { kw_n, phases, stride: s, len };
                accumulate_taps(y, &w[o * k + c0 * rel.taps()..][..cs * kd_n * kh_n * kw_n], panel, taps);
            }
            continue;
        }
        #[cfg(target_arch = "x86_64")]
        if let Arith::Bf16Packed(packed) = arith {
            // The panel rounded and packed once per phase of the stride; each kernel column reads
            // it at its own column offset.
            let rows = cs * kd_n * kh_n;
            packed_panel.resize_with(phases, Vec::new);
            for (phase, packed) in packed_panel.iter_mut().enumerate() {
                let at = |r: usize| panel.as_ptr().add((r * phases + phase) * len);
                crate::bf16::pack_panel(packed, rows, len, at);
            }
            for kw in 0..kw_n {
                let weights = (w.as_ptr().add(c0 * rel.taps() + kw), k, kw_n);
                let lhs = packed[(c0 / chunk) * kw_n + kw]
                    .get_or_init(|| crate::bf16::PackedLhs::new((out_channels, rows), weights));
                let rhs = (&packed_panel[kw % s][..], len, kw / s);
                crate::bf16::gemm_on_panel(lhs, cols, (out, out_rs, 1), rhs, c0 > 0 || kw > 0);
            }
            continue;
        }
        for kw in 0..kw_n {
            let weights = (w.as_ptr().add(c0 * rel.taps() + kw), k, kw_n);
            let rhs = (panel.as_ptr().add((kw % s) * len + kw / s), phases * len, 1);
            let accumulate = c0 > 0 || kw > 0;
            let mnk = (out_channels, cols, cs * kd_n * kh_n);
            arith.gemm((c0 / chunk) * kw_n + kw, mnk, (out, out_rs, 1), weights, rhs, accumulate);
        }
    }
    if cols != sw {
        for o in 0..out_channels {
            std::ptr::copy_nonoverlapping(tile.as_ptr().add(o * cols), dst.add(o * plane), sw);
        }
    }
}

/// How [`down`] and [`up`] multiply their panels by the weights, as the precision of the thread
/// that calls them says (the weight gradient, whose operands are both activations, stays f32).
enum Arith {
    F32,
    /// AVX-512 BF16, each slot's weights (a chunk of input channels and kernel column, a parity
    /// class) rounded and packed by the first row that needs them, not once per row.
    #[cfg(target_arch = "x86_64")]
    Bf16Packed(Vec<std::sync::OnceLock<crate::bf16::PackedLhs>>),
    /// The operands rounded at every GEMM, multiplied in f32.
    Bf16Portable,
}

impl Arith {
    #[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
    fn of_this_thread(slots: usize) -> Arith {
        if crate::bf16::current() == crate::Precision::F32 {
            return Arith::F32;
        }
        #[cfg(target_arch = "x86_64")]
        if crate::bf16::native() {
            return Arith::Bf16Packed((0..slots).map(|_| std::sync::OnceLock::new()).collect());
        }
        Arith::Bf16Portable
    }

    /// `dst = [dst +] lhs · rhs` ([`gemm_rm`]'s operands as (pointer, row stride, column stride)),
    /// `lhs` being the weights of `slot`.
    ///
    /// # Safety
    /// As [`gemm_rm`]'s.
    #[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
    unsafe fn gemm(
        &self,
        slot: usize,
        (m, n, k): (usize, usize, usize),
        (dst, dst_rs, dst_cs): (*mut f32, usize, usize),
        lhs: (*const f32, usize, usize),
        rhs: (*const f32, usize, usize),
        accumulate: bool,
    ) {
        match self {
            Arith::F32 => {
                let ((lhs, lhs_rs, lhs_cs), (rhs, rhs_rs, rhs_cs)) = (lhs, rhs);
                gemm_rm(m, n, k, dst, dst_rs, dst_cs, lhs, lhs_rs, lhs_cs, rhs, rhs_rs, rhs_cs, accumulate);
            }
            #[cfg(target_arch = "x86_64")]
            Arith::Bf16Packed(packed) => {
                let packed = packed[slot].get_or_init(|| crate::bf16::PackedLhs::new((m, k), lhs));
                crate::bf16::gemm_packed(packed, n, (dst, dst_rs, dst_cs), rhs, accumulate);
            }
            Arith::Bf16Portable => crate::bf16::gemm((m, n, k), (dst, dst_rs, dst_cs), lhs, rhs, accumulate),
        }
    }
}

/// `out[n, o, small] = Σ_{c,k} w[o, c, k] · src[n, c, small·s − p + k]`; `w` is (out, c·k³) row-major.
/// `epilogue` post-processes each tile as it is written.
pub fn down(
    src: &Source,
    w: &[f32],
    out_channels: usize,
    rel: &Relation,
    out_shape: &[usize],
    epilogue: Option<&Epilogue>,
) -> Result<Tensor> {
    let (_, channels, _) = src.dims();
    let k = channels * rel.taps();
    if w.len() != out_channels * k {
        return Err(Error::shape("conv", format!("weight of {} values for {out_channels}×{k}", w.len())));
    }
    let mut out = Tensor::zeros(out_shape);
    let plane = rel.small_plane();
    let dst = Shared::new(out.data_mut());
    let arith = Arith::of_this_thread(channels * rel.kernel[2]);
    rel.tiles().into_par_iter().for_each_init(
        || (Vec::new(), Vec::new(), Vec::new()),
        |(panel, scratch, packed_panel), tile| {
            let (n, sd, h0, rows) = tile;
            let cols = rows * rel.small[2];
            let offset = n * out_channels * plane + (sd * rel.small[1] + h0) * rel.small[2];
            for r in 0..rows {
                let at = offset + r * rel.small[2];
                let (row, buffers) = ((n, sd, h0 + r), (&mut *panel, &mut *scratch, &mut *packed_panel));
                // SAFETY: the row's columns of every output channel belong to this task alone.
                unsafe { down_row(src, w, out_channels, rel, row, dst.ptr().add(at), plane, buffers, &arith) };
            }
            if let Some(e) = epilogue {
                for o in 0..out_channels {
                    // SAFETY: as above.
                    e.apply(o, unsafe { dst.slice(offset + o * plane, cols) });
                }
            }
        },
    );
    Ok(out)
}

/// Per axis and parity class `r`, the kernel taps `k ≡ r (mod s)`: the taps by which big-side
/// positions with `(b + p) mod s = r` read the small side.
fn class_taps(kernel: usize, stride: usize, r: usize) -> Vec<usize> {
    (r..kernel).step_by(stride).collect()
}

/// Weights of one parity class of [`up`]: rows `o`, columns (c, td, th, tw) over the class's taps.
struct ClassWeights {
    taps: [Vec<usize>; 3],
    w: Vec<f32>,
}

/// `out[n, o, big] = Σ_{c, k: big = small·s − p + k} w[c, o, k] · src[n, c, small]`; `w` is
/// (c, out, k³) as PyTorch's `ConvTranspose` weight.
/// `epilogue` post-processes each output row once all its classes are written.
pub fn up(
    src: &Tensor,
    w: &[f32],
    out_channels: usize,
    rel: &Relation,
    out_shape: &[usize],
    epilogue: Option<&Epilogue>,
) -> Result<Tensor> {
    let (_, channels, _) = gastereo_core::spatial3(src.shape()).expect("4D or 5D");
    let kn = rel.taps();
    if w.len() != channels * out_channels * kn {
        return Err(Error::shape("conv_transpose", format!("weight of {} values", w.len())));
    }
    let [sd_, sh_, sw_] = rel.stride;
    let mut classes = Vec::new();
    for rd in 0..sd_ {
        for rh in 0..sh_ {
            for rw in 0..sw_ {
                let taps = [
                    class_taps(rel.kernel[0], sd_, rd),
                    class_taps(rel.kernel[1], sh_, rh),
                    class_taps(rel.kernel[2], sw_, rw),
                ];
                let mut cw = Vec::new();
                for o in 0..out_channels {
                    for c in 0..channels {
                        for &kd in &taps[0] {
                            for &kh in &taps[1] {
                                for &kw in &taps[2] {
                                    let k = (kd * rel.kernel[1] + kh) * rel.kernel[2] + kw;
                                    cw.push(w[(c * out_channels + o) * kn + k]);
                                }
                            }
                        }
                    }
                }
                classes.push(ClassWeights { taps, w: cw });
            }
        }
    }
    let mut out = Tensor::zeros(out_shape);
    let plane = rel.big_plane();
    let dst = Shared::new(out.data_mut());
    let arith = Arith::of_this_thread(classes.len());
    let rows: Vec<(usize, usize, usize)> = (0..rel.batch)
        .flat_map(|n| (0..rel.big[0]).flat_map(move |d| (0..rel.big[1]).map(move |h| (n, d, h))))
        .collect();
    let [pd, ph, pw] = rel.padding.map(|p| p as isize);
    let small = rel.small;
    let src_row = |n: usize, c: usize, d: usize, h: usize| {
        &src.data()[(((n * channels + c) * small[0] + d) * small[1] + h) * small[2]..][..small[2]]
    };
    rows.into_par_iter().for_each_init(Vec::new, |panel, (n, bd, bh)| {
        let (rd, rh) = (((bd as isize + pd) % sd_ as isize) as usize, ((bh as isize + ph) % sh_ as isize) as usize);
        for rw in 0..sw_ {
            let slot = (rd * sh_ + rh) * sw_ + rw;
            let class = &classes[slot];
            // The big-side columns of this class: bw ≡ rw − p (mod s), from the first one ≥ 0.
            let bw0 = (rw as isize - pw).rem_euclid(sw_ as isize) as usize;
            if bw0 >= rel.big[2] {
                continue;
            }
            let cols = (rel.big[2] - bw0).div_ceil(sw_);
            let k = channels * class.taps.iter().map(Vec::len).product::<usize>();
            if k == 0 {
                continue;
            }
            panel.resize(k * cols, 0.0);
            let mut row_index = 0;
            for c in 0..channels {
                for &kd in &class.taps[0] {
                    let sd = (bd as isize + pd - kd as isize) / sd_ as isize;
                    let d_in = bd as isize + pd >= kd as isize && (sd as usize) < small[0];
                    for &kh in &class.taps[1] {
                        let sh = (bh as isize + ph - kh as isize) / sh_ as isize;
                        let inside = d_in && bh as isize + ph >= kh as isize && (sh as usize) < small[1];
                        for &kw in &class.taps[2] {
                            let dst_row = &mut panel[row_index * cols..][..cols];
                            row_index += 1;
                            if !inside {
                                dst_row.fill(0.0);
                                continue;
                            }
                            // small w of column j: (bw0 + j·s + p − kw) / s = j + (bw0 + p − kw) / s.
                            let offset = (bw0 as isize + pw - kw as isize).div_euclid(sw_ as isize);
                            gather_strided(dst_row, src_row(n, c, sd as usize, sh as usize), 1, offset);
                        }
                    }
                }
            }
            let offset = n * out_channels * plane + (bd * rel.big[1] + bh) * rel.big[2] + bw0;
            // SAFETY: row (n, bd, bh) of every output channel belongs to this task alone, and
            // the classes write disjoint columns of it.
            unsafe {
                let out = (dst.ptr().add(offset), plane, sw_);
                arith.gemm(
                    slot,
                    (out_channels, cols, k),
                    out,
                    (class.w.as_ptr(), k, 1),
                    (panel.as_ptr(), cols, 1),
                    false,
                )
            };
        }
        if let Some(e) = epilogue {
            let row = n * out_channels * plane + (bd * rel.big[1] + bh) * rel.big[2];
            for o in 0..out_channels {
                // SAFETY: row (n, bd, bh) of every output channel belongs to this task alone.
                e.apply(o, unsafe { dst.slice(row + o * plane, rel.big[2]) });
            }
        }
    });
    Ok(out)
}

/// `dW[a, (c, k)] = Σ_{n, small} small_side[n, a, small] · src[n, c, small·s − p + k]`: the weight
/// gradient of a convolution (small side = output gradient, source = input) and of a transposed
/// one (small side = input, source = output gradient). (a, c·k³) row-major.
pub fn weight_grad(small_side: &Tensor, src: &Source, rel: &Relation) -> Vec<f32> {
    let (_, channels, _) = src.dims();
    let (_, a, _) = gastereo_core::spatial3(small_side.shape()).expect("4D or 5D");
    let k = channels * rel.taps();
    let tiles = rel.tiles();
    let plane = rel.small_plane();
    let partials: Vec<Vec<f32>> = reduction_ranges(tiles.len())
        .into_par_iter()
        .map(|range| {
            let mut acc = vec![0.0f32; a * k];
            let (mut panel, mut row) = (Vec::new(), Vec::new());
            for &tile in &tiles[range] {
                gather_down(src, rel, tile, &mut panel, &mut row);
                let (n, sd, h0, rows) = tile;
                let cols = rows * rel.small[2];
                let offset = n * a * plane + (sd * rel.small[1] + h0) * rel.small[2];
                // SAFETY: `acc` is a × k; the small side's tile is `a` rows of `cols` values.
                unsafe {
                    gemm_rm(
                        a,
                        k,
                        cols,
                        acc.as_mut_ptr(),
                        k,
                        1,
                        small_side.data().as_ptr().add(offset),
                        plane,
                        1,
                        panel.as_ptr(),
                        1,
                        cols,
                        true,
                    )
                };
            }
            acc
        })
        .collect();
    let mut total = vec![0.0f32; a * k];
    for p in partials {
        for (t, v) in total.iter_mut().zip(p) {
            *t += v;
        }
    }
    total
}
