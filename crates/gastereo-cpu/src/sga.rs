//! Semi-global guided aggregation with the official semantics, as `gastereo-ref/src/sga.rs` (which
//! states the recurrence). One task per (sample, channel) slab runs the four directions in order.
//! A scan walks its paths a whole line of pixels at a time, vectorized over that line: rows for
//! the vertical directions; the horizontal ones run on the transposed slab, so they are vertical too.

use crate::im2col::Epilogue;
use gastereo_core::shapes::same_shape;
use gastereo_core::{Result, Tensor, SGA_DIRECTIONS, SGA_WEIGHTS};
use multiversion::multiversion;
use rayon::prelude::*;

/// The winning direction (0..4) of every output element, kept for the backward.
pub type SgaMask = Vec<u8>;

/// (N, C, D, H, W).
type Dims = [usize; 5];

/// `src` (planes × rows × cols) transposed to planes × cols × rows.
#[inline(always)]
fn transpose(src: &[f32], planes: usize, rows: usize, cols: usize) -> Vec<f32> {
    transposed(src, planes, rows, cols, 0.0)
}

#[inline(always)]
fn transpose_u8(src: &[u8], planes: usize, rows: usize, cols: usize) -> Vec<u8> {
    transposed(src, planes, rows, cols, 0)
}

/// Side of the tiles [`transposed`] moves whole.
const T: usize = 8;

/// [`transpose`] for any element: T × T tiles through a fixed-size array (rows read and written
/// T elements at a time, no bounds checks inside a tile, which the compiler turns into vector
/// moves and shuffles), element by element at the ragged edges.
fn transposed<E: Copy>(src: &[E], planes: usize, rows: usize, cols: usize, zero: E) -> Vec<E> {
    debug_assert_eq!(src.len(), planes * rows * cols);
    let mut out = vec![zero; src.len()];
    if src.is_empty() {
        return out;
    }
    for (s, o) in src.chunks_exact(rows * cols).zip(out.chunks_exact_mut(rows * cols)) {
        let (r_full, c_full) = (rows / T * T, cols / T * T);
        for r0 in (0..r_full).step_by(T) {
            for c0 in (0..c_full).step_by(T) {
                let mut tile = [[zero; T]; T];
                for (r, t) in tile.iter_mut().enumerate() {
                    t.copy_from_slice(&s[(r0 + r) * cols + c0..][..T]);
                }
                for c in 0..T {
                    let dst: &mut [E; T] = (&mut o[(c0 + c) * rows + r0..][..T]).try_into().expect("T values");
                    for r in 0..T {
                        dst[r] = tile[r][c];
                    }
                }
            }
        }
        // The ragged edges: the last columns of every row, the last rows of the tiled columns.
        for r in 0..rows {
            let from = if r < r_full { c_full } else { 0 };
            for c in from..cols {
                o[c * rows + r] = s[r * cols + c];
            }
        }
    }
    out
}

/// One direction of one slab, oriented so that its paths run down the rows of `lines × width`
/// planes: `cost` is D planes, `w` the five weight planes.
struct Oriented<'a> {
    cost: &'a [f32],
    w: [Vec<f32>; SGA_WEIGHTS],
    d: usize,
    lines: usize,
    width: usize,
    reverse: bool,
}

impl<'a> Oriented<'a> {
    /// `cost_t` is the slab's cost transposed (D × W × H), for the horizontal directions.
    fn new(dims: Dims, cost: &'a [f32], cost_t: &'a [f32], guidance: &Tensor, nc: usize, dir: usize) -> Self {
        let [_, c, d, h, w] = dims;
        let (n, ch) = (nc / c, nc % c);
        let plane = |k: usize| {
            let chan = n * SGA_DIRECTIONS * SGA_WEIGHTS * c + (dir * c + ch) * SGA_WEIGHTS + k;
            &guidance.data()[chan * h * w..][..h * w]
        };
        let vertical = dir < 2;
        let weights = std::array::from_fn(|k| if vertical { plane(k).to_vec() } else { transpose(plane(k), 1, h, w) });
        let (lines, width) = if vertical { (h, w) } else { (w, h) };
        let cost = if vertical { cost } else { cost_t };
        Oriented { cost, w: weights, d, lines, width, reverse: dir % 2 == 1 }
    }

    /// The line index of step `s` of the paths.
    fn line(&self, s: usize) -> usize {
        if self.reverse {
            self.lines - 1 - s
        } else {
            s
        }
    }

    fn cost_row(&self, dd: usize, line: usize) -> &[f32] {
        &self.cost[(dd * self.lines + line) * self.width..][..self.width]
    }

    fn w_row(&self, k: usize, line: usize) -> &[f32] {
        &self.w[k][line * self.width..][..self.width]
    }

    /// Runs the recurrence and hands every line to `emit(line, A of that line (D × width), k*)`;
    /// k* (for the backward) only `with_argmax`, else zeros.
    #[inline(always)]
    fn scan(&self, with_argmax: bool, mut emit: impl FnMut(usize, &[f32], &[u32])) {
        let (dn, m) = (self.d, self.width);
        let (mut prev, mut cur) = (vec![0.0f32; dn * m], vec![0.0f32; dn * m]);
        let mut kcur = vec![0u32; m];
        let mut amax = vec![0.0f32; m];
        for s in 0..self.lines {
            let line = self.line(s);
            // Slices of known length m, so that the loops below carry no bounds checks and vectorize.
            let [w0, w1, w2, w3, w4]: [&[f32]; SGA_WEIGHTS] = std::array::from_fn(|k| &self.w_row(k, line)[..m]);
            if s == 0 {
                for dd in 0..dn {
                    let (c, out) = (&self.cost_row(dd, line)[..m], &mut cur[dd * m..][..m]);
                    for x in 0..m {
                        out[x] = c[x] * ((((w0[x] + w1[x]) + w2[x]) + w3[x]) + w4[x]);
                    }
                }
            } else {
                // `amax` holds the maximum of the previous line, A(q, k*(q)).
                let amax = &amax[..m];
                for dd in 0..dn {
                    let c = &self.cost_row(dd, line)[..m];
                    let same = &prev[dd * m..][..m];
                    // At the disparity edges the raw cost stands in for A(q, d ∓ 1).
                    let lower = if dd >= 1 { &prev[(dd - 1) * m..][..m] } else { c };
                    let upper = if dd + 1 < dn { &prev[(dd + 1) * m..][..m] } else { c };
                    let out = &mut cur[dd * m..][..m];
                    for x in 0..m {
                        out[x] = w0[x] * c[x] + w1[x] * same[x] + w2[x] * lower[x] + w3[x] * upper[x] + w4[x] * amax[x];
                    }
                }
            }
            let best = &mut amax[..m];
            best.copy_from_slice(&cur[..m]);
            if with_argmax {
                // k* = first index of the maximum (it moves on a strict <).
                let k = &mut kcur[..m];
                k.fill(0);
                for dd in 1..dn {
                    let row = &cur[dd * m..][..m];
                    for x in 0..m {
                        if best[x] < row[x] {
                            best[x] = row[x];
                            k[x] = dd as u32;
                        }
                    }
                }
            } else {
                for dd in 1..dn {
                    best.iter_mut().zip(&cur[dd * m..][..m]).for_each(|(b, &v)| *b = if *b < v { v } else { *b });
                }
            }
            emit(line, &cur, &kcur);
            std::mem::swap(&mut prev, &mut cur);
        }
    }
}

fn dims(cost: &Tensor, guidance: &Tensor) -> Result<Dims> {
    gastereo_core::shapes::sga(cost.shape(), guidance.shape())
}

/// Merges line `a` of direction `dir` into `out` (and `mask`): the first direction sets, a later
/// one wins only where strictly greater.
#[inline(always)]
fn merge(out: &mut [f32], mask: Option<&mut [u8]>, a: &[f32], dir: u8, first: bool) {
    match (first, mask) {
        (true, m) => {
            out.copy_from_slice(a);
            if let Some(m) = m {
                m.fill(dir);
            }
        }
        (false, Some(m)) => {
            for ((o, m), &v) in out.iter_mut().zip(m.iter_mut()).zip(a) {
                if *o < v {
                    *o = v;
                    *m = dir;
                }
            }
        }
        (false, None) => out.iter_mut().zip(a).for_each(|(o, &v)| *o = if *o < v { v } else { *o }),
    }
}

/// Forward of one slab into `out` (and `mask`). The vertical directions merge into `out` line by
/// line; the horizontal ones into a transposed buffer, merged at the end: "a later direction wins
/// only where strictly greater" gives the same result grouped as (down, up), (right, left).
/// Baseline x86-64 only: it is bound by memory, and an AVX2 build of it measured 10–20 % slower.
fn forward_slab(dims: Dims, cost: &[f32], guidance: &Tensor, nc: usize, out: &mut [f32], mut mask: Option<&mut [u8]>) {
    let [_, _, dn, h, w] = dims;
    let cost_t = transpose(cost, dn, h, w);
    let mut out_t = vec![0.0f32; out.len()];
    let mut mask_t = mask.as_ref().map(|m| vec![0u8; m.len()]);
    for dir in 0..SGA_DIRECTIONS {
        let o = Oriented::new(dims, cost, &cost_t, guidance, nc, dir);
        let (dst, mut dst_mask) =
            if dir < 2 { (&mut *out, mask.as_deref_mut()) } else { (&mut out_t[..], mask_t.as_deref_mut()) };
        o.scan(false, |line, a, _| {
            for dd in 0..dn {
                let at = (dd * o.lines + line) * o.width;
                let m = dst_mask.as_deref_mut().map(|m| &mut m[at..at + o.width]);
                merge(&mut dst[at..at + o.width], m, &a[dd * o.width..][..o.width], dir as u8, dir % 2 == 0);
            }
        });
    }
    // out_t is (D, W, H): element (d, x, y) is out's (d, y, x).
    let back = transpose(&out_t, dn, w, h);
    match (mask, mask_t) {
        (Some(m), Some(mt)) => merge_pairs(out, m, &back, &transpose_u8(&mt, dn, w, h)),
        _ => out.iter_mut().zip(&back).for_each(|(o, &v)| *o = if *o < v { v } else { *o }),
    }
}

/// `out = later` where `later` is strictly greater, with its winning directions.
#[inline(always)]
fn merge_pairs(out: &mut [f32], mask: &mut [u8], later: &[f32], later_mask: &[u8]) {
    for (((o, m), &v), &lm) in out.iter_mut().zip(mask.iter_mut()).zip(later).zip(later_mask) {
        if *o < v {
            *o = v;
            *m = lm;
        }
    }
}

/// Forward: the aggregated cost and the winning direction of every element.
pub fn sga(cost: &Tensor, guidance: &Tensor) -> Result<(Tensor, SgaMask)> {
    let d = dims(cost, guidance)?;
    let slab = d[2] * d[3] * d[4];
    let mut out = Tensor::zeros(cost.shape());
    let mut mask = vec![0u8; cost.numel()];
    out.data_mut().par_chunks_mut(slab).zip(mask.par_chunks_mut(slab)).enumerate().for_each(|(nc, (o, m))| {
        forward_slab(d, &cost.data()[nc * slab..][..slab], guidance, nc, o, Some(m));
    });
    Ok((out, mask))
}

/// [`sga`] without the mask, for inference; `epilogue` (a batch norm, ReLU) is applied to each
/// (sample, channel) slab once it is aggregated.
pub fn sga_inference(cost: &Tensor, guidance: &Tensor, epilogue: Option<&Epilogue>) -> Result<Tensor> {
    let d = dims(cost, guidance)?;
    let slab = d[2] * d[3] * d[4];
    let mut out = Tensor::zeros(cost.shape());
    out.data_mut().par_chunks_mut(slab).enumerate().for_each(|(nc, o)| {
        forward_slab(d, &cost.data()[nc * slab..][..slab], guidance, nc, o, None);
        if let Some(e) = epilogue {
            e.apply(nc % d[1], o);
        }
    });
    Ok(out)
}

/// The gradients of one direction of one slab, in its orientation: (cost gradient, the five weight
/// gradients).
#[inline(always)]
fn backward_direction(o: &Oriented, g: &[f32]) -> (Vec<f32>, [Vec<f32>; SGA_WEIGHTS]) {
    let (dn, m, l) = (o.d, o.width, o.lines);
    let mut a = vec![0.0f32; dn * l * m];
    let mut kstar = vec![0u32; l * m];
    o.scan(true, |line, row, k| {
        for dd in 0..dn {
            a[(dd * l + line) * m..][..m].copy_from_slice(&row[dd * m..][..m]);
        }
        kstar[line * m..][..m].copy_from_slice(k);
    });
    let at = |dd: usize, line: usize| (dd * l + line) * m;
    let mut gc = vec![0.0f32; dn * l * m];
    let mut gw: [Vec<f32>; SGA_WEIGHTS] = std::array::from_fn(|_| vec![0.0f32; l * m]);
    let (mut t_succ, mut t_cur) = (vec![0.0f32; dn * m], vec![0.0f32; dn * m]);
    let mut to_max = vec![0.0f32; m];
    let (zeros, mut amax) = (vec![0.0f32; m], vec![0.0f32; m]);
    for s in (0..l).rev() {
        let line = o.line(s);
        // T = G + what the successor's recurrence draws from A of this line.
        for dd in 0..dn {
            t_cur[dd * m..][..m].copy_from_slice(&g[at(dd, line)..][..m]);
        }
        if s + 1 < l {
            let succ = o.line(s + 1);
            let ws: [&[f32]; SGA_WEIGHTS] = std::array::from_fn(|k| o.w_row(k, succ));
            to_max.fill(0.0);
            for dd in 0..dn {
                to_max.iter_mut().zip(&t_succ[dd * m..][..m]).for_each(|(t, v)| *t += v);
            }
            to_max.iter_mut().zip(ws[4]).for_each(|(t, w)| *t *= w);
            let k = &kstar[line * m..][..m];
            for dd in 0..dn {
                let ts = |e: usize| &t_succ[e * m..][..m];
                // Past the disparity edges nothing is drawn.
                let same = ts(dd);
                let above = if dd + 1 < dn { ts(dd + 1) } else { &zeros };
                let below = if dd >= 1 { ts(dd - 1) } else { &zeros };
                let out = &mut t_cur[dd * m..][..m];
                for x in 0..m {
                    let mut v = ws[1][x] * same[x];
                    v += ws[2][x] * above[x];
                    v += ws[3][x] * below[x];
                    if k[x] as usize == dd {
                        v += to_max[x];
                    }
                    out[x] += v;
                }
            }
        }
        let w: [&[f32]; SGA_WEIGHTS] = std::array::from_fn(|k| o.w_row(k, line));
        let mut sums: [Vec<f32>; SGA_WEIGHTS] = std::array::from_fn(|_| vec![0.0f32; m]);
        if s == 0 {
            for dd in 0..dn {
                let (t, c) = (&t_cur[dd * m..][..m], o.cost_row(dd, line));
                let gcr = &mut gc[at(dd, line)..][..m];
                for x in 0..m {
                    let sum_w = (((w[0][x] + w[1][x]) + w[2][x]) + w[3][x]) + w[4][x];
                    gcr[x] += t[x] * sum_w;
                    sums[0][x] += t[x] * c[x];
                }
            }
            for k in 1..SGA_WEIGHTS {
                sums[k] = sums[0].clone();
            }
        } else {
            let q = o.line(s - 1);
            // A(q, k*(q)) is the maximum of line q.
            amax.copy_from_slice(&a[at(0, q)..][..m]);
            for dd in 1..dn {
                amax.iter_mut().zip(&a[at(dd, q)..][..m]).for_each(|(x, &v)| *x = x.max(v));
            }
            for dd in 0..dn {
                let (t, c) = (&t_cur[dd * m..][..m], o.cost_row(dd, line));
                let aq = |e: usize| &a[at(e, q)..][..m];
                // At the disparity edges the raw cost stands in for A(q, d ∓ 1).
                let (same, lower, upper) =
                    (aq(dd), if dd >= 1 { aq(dd - 1) } else { c }, if dd + 1 < dn { aq(dd + 1) } else { c });
                let (edge2, edge3) = (dd == 0, dd + 1 == dn);
                let gcr = &mut gc[at(dd, line)..][..m];
                for x in 0..m {
                    let mut dc = w[0][x];
                    if edge2 {
                        dc += w[2][x];
                    }
                    if edge3 {
                        dc += w[3][x];
                    }
                    gcr[x] += t[x] * dc;
                    sums[0][x] += t[x] * c[x];
                    sums[1][x] += t[x] * same[x];
                    sums[2][x] += t[x] * lower[x];
                    sums[3][x] += t[x] * upper[x];
                    sums[4][x] += t[x] * amax[x];
                }
            }
        }
        for k in 0..SGA_WEIGHTS {
            gw[k][line * m..][..m].copy_from_slice(&sums[k]);
        }
        std::mem::swap(&mut t_succ, &mut t_cur);
    }
    (gc, gw)
}

/// Exact gradients of [`sga`] for the cost and the (normalized) guidance; each output gradient goes
/// to the direction that won that element.
pub fn sga_backward(cost: &Tensor, guidance: &Tensor, mask: &SgaMask, gy: &Tensor) -> Result<(Tensor, Tensor)> {
    let d = dims(cost, guidance)?;
    same_shape("sga_backward", "output gradient", gy.shape(), cost.shape())?;
    let [_, c, dn, h, w] = d;
    let (slab, hw) = (dn * h * w, h * w);
    let slabs: Vec<(Vec<f32>, Vec<Vec<f32>>)> = (0..d[0] * c)
        .into_par_iter()
        .map(|nc| {
            backward_slab(
                d,
                &cost.data()[nc * slab..][..slab],
                guidance,
                nc,
                &mask[nc * slab..][..slab],
                &gy.data()[nc * slab..][..slab],
            )
        })
        .collect();
    let mut gcost = Tensor::zeros(cost.shape());
    let mut gguid = Tensor::zeros(guidance.shape());
    for (nc, (gc, gw)) in slabs.into_iter().enumerate() {
        gcost.data_mut()[nc * slab..][..slab].copy_from_slice(&gc);
        let (n, ch) = (nc / c, nc % c);
        for (i, plane) in gw.iter().enumerate() {
            let (dir, k) = (i / SGA_WEIGHTS, i % SGA_WEIGHTS);
            let chan = n * SGA_DIRECTIONS * SGA_WEIGHTS * c + (dir * c + ch) * SGA_WEIGHTS + k;
            gguid.data_mut()[chan * hw..][..hw].copy_from_slice(plane);
        }
    }
    Ok((gcost, gguid))
}

/// The cost gradient and the 20 weight-gradient planes of one (sample, channel) slab. Compiled
/// for AVX2 too and picked at run time: the same operations in the same order on wider vectors,
/// so the results are identical.
#[multiversion(targets("x86_64+avx2+fma"))]
fn backward_slab(
    d: Dims,
    cs: &[f32],
    guidance: &Tensor,
    nc: usize,
    mask: &[u8],
    gy: &[f32],
) -> (Vec<f32>, Vec<Vec<f32>>) {
    let [_, _, dn, h, w] = d;
    let slab = cs.len();
    let cost_t = transpose(cs, dn, h, w);
    let mut gc = vec![0.0f32; slab];
    let mut gw = Vec::new();
    for dir in 0..SGA_DIRECTIONS {
        let o = Oriented::new(d, cs, &cost_t, guidance, nc, dir);
        let g: Vec<f32> = (0..slab).map(|i| if mask[i] as usize == dir { gy[i] } else { 0.0 }).collect();
        let g = if dir < 2 { g } else { transpose(&g, dn, h, w) };
        let (gco, gwo) = backward_direction(&o, &g);
        let gco = if dir < 2 { gco } else { transpose(&gco, dn, w, h) };
        gc.iter_mut().zip(&gco).for_each(|(a, b)| *a += b);
        for plane in gwo {
            gw.push(if dir < 2 { plane } else { transpose(&plane, 1, w, h) });
        }
    }
    (gc, gw)
}
