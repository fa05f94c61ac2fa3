//! Semi-global guided aggregation with the official semantics (`libs/GANet/src/GANet_kernel.cu`).
//!
//! Inputs: the cost `C` (N, C, D, H, W) and the L1-normalized guidance (N, 20·C, H, W) whose channel
//! `dir·5C + c·5 + k` is weight `w_k` of direction `dir` (0 down, 1 up, 2 right, 3 left) and cost
//! channel `c`, shared by all disparities. Along each direction, with predecessor `q` of pixel `p`:
//!
//! ```text
//! first pixel of the path: A(p,d) = C(p,d)·(w0 + w1 + w2 + w3 + w4)
//! otherwise:               A(p,d) = w0·C(p,d) + w1·A(q,d)
//!                                 + w2·(d ≥ 1   ? A(q,d−1) : C(p,d))
//!                                 + w3·(d < D−1 ? A(q,d+1) : C(p,d))
//!                                 + w4·A(q, k*(q))          k*(q) = first argmax_d A(q,d)
//! ```
//!
//! The output is the elementwise max over directions in the order down, up, right, left, where a
//! later direction wins only when strictly greater.
//!
//! The backward here is the exact gradient. The official CUDA backward differs at the first pixel of
//! every path: it gives the input gradient `T·(w0 + [d=0]·w2 + [d=D−1]·w3)` instead of `T·Σw`, and
//! zero gradients for w1..w4 instead of `Σ_d T·C`.

use gastereo_core::shapes::same_shape;
use gastereo_core::{Real, Result, Tensor, SGA_DIRECTIONS, SGA_WEIGHTS};

/// The winning direction (0..4) of every output element, kept for the backward.
pub type SgaMask = Vec<u8>;

#[derive(Clone, Copy)]
struct Dims {
    n: usize,
    c: usize,
    d: usize,
    h: usize,
    w: usize,
}

impl Dims {
    fn hw(&self) -> usize {
        self.h * self.w
    }
}

fn dims(cost: &[usize], guidance: &[usize]) -> Result<Dims> {
    let [n, c, d, h, w] = gastereo_core::shapes::sga(cost, guidance)?;
    Ok(Dims { n, c, d, h, w })
}

/// The pixels (y·W + x) of every path of a direction, in traversal order.
pub fn paths(dir: usize, h: usize, w: usize) -> Vec<Vec<usize>> {
    match dir {
        0 => (0..w).map(|x| (0..h).map(|y| y * w + x).collect()).collect(),
        1 => (0..w).map(|x| (0..h).rev().map(|y| y * w + x).collect()).collect(),
        2 => (0..h).map(|y| (0..w).map(|x| y * w + x).collect()).collect(),
        3 => (0..h).map(|y| (0..w).rev().map(|x| y * w + x).collect()).collect(),
        _ => unreachable!("SGA has four directions"),
    }
}

/// First index of the maximum, as the official kernel tracks it (`kp` moves only on a strict `<`).
fn first_argmax<T: Real>(values: impl Iterator<Item = T>) -> usize {
    let mut best = (0, T::neg_infinity());
    for (i, v) in values.enumerate() {
        if i == 0 || best.1 < v {
            best = (i, v);
        }
    }
    best.0
}

/// One (n, c) slab: its cost, and the five weights of one direction.
struct Slab<'a, T> {
    cost: &'a [T],
    weights: [&'a [T]; SGA_WEIGHTS],
    dims: Dims,
}

impl<'a, T: Real> Slab<'a, T> {
    fn new(cost: &'a Tensor<T>, guidance: &'a Tensor<T>, dims: Dims, nc: usize, dir: usize) -> Self {
        let (n, c) = (nc / dims.c, nc % dims.c);
        let hw = dims.hw();
        let chan = |k: usize| n * SGA_DIRECTIONS * SGA_WEIGHTS * dims.c + (dir * dims.c + c) * SGA_WEIGHTS + k;
        Slab {
            cost: &cost.data()[nc * dims.d * hw..][..dims.d * hw],
            weights: std::array::from_fn(|k| &guidance.data()[chan(k) * hw..][..hw]),
            dims,
        }
    }

    fn c(&self, p: usize, d: usize) -> T {
        self.cost[d * self.dims.hw() + p]
    }

    fn w(&self, k: usize, p: usize) -> T {
        self.weights[k][p]
    }

    /// The aggregation A of this direction (D × HW) and k* of every pixel.
    fn aggregate(&self, paths: &[Vec<usize>]) -> (Vec<T>, Vec<usize>) {
        let (dd, hw) = (self.dims.d, self.dims.hw());
        let mut a = vec![T::zero(); dd * hw];
        let mut kstar = vec![0; hw];
        for path in paths {
            for (t, &p) in path.iter().enumerate() {
                for d in 0..dd {
                    a[d * hw + p] = if t == 0 {
                        self.c(p, d) * (0..SGA_WEIGHTS).map(|k| self.w(k, p)).sum::<T>()
                    } else {
                        let q = path[t - 1];
                        let cur = self.c(p, d);
                        let lower = if d >= 1 { a[(d - 1) * hw + q] } else { cur };
                        let upper = if d + 1 < dd { a[(d + 1) * hw + q] } else { cur };
                        self.w(0, p) * cur
                            + self.w(1, p) * a[d * hw + q]
                            + self.w(2, p) * lower
                            + self.w(3, p) * upper
                            + self.w(4, p) * a[kstar[q] * hw + q]
                    };
                }
                kstar[p] = first_argmax((0..dd).map(|d| a[d * hw + p]));
            }
        }
        (a, kstar)
    }
}

/// Forward: the aggregated cost and the winning direction of every element.
pub fn sga<T: Real>(cost: &Tensor<T>, guidance: &Tensor<T>) -> Result<(Tensor<T>, SgaMask)> {
    let dims = dims(cost.shape(), guidance.shape())?;
    let slab = dims.d * dims.hw();
    let mut out = Tensor::zeros(cost.shape());
    let mut mask = vec![0u8; cost.numel()];
    for dir in 0..SGA_DIRECTIONS {
        let paths = paths(dir, dims.h, dims.w);
        for nc in 0..dims.n * dims.c {
            let (a, _) = Slab::new(cost, guidance, dims, nc, dir).aggregate(&paths);
            let o = &mut out.data_mut()[nc * slab..][..slab];
            let m = &mut mask[nc * slab..][..slab];
            for i in 0..slab {
                if dir == 0 || o[i] < a[i] {
                    o[i] = a[i];
                    m[i] = dir as u8;
                }
            }
        }
    }
    Ok((out, mask))
}

/// Exact gradients of [`sga`] for the cost and the (normalized) guidance. Each output gradient goes
/// to the direction that won that element.
pub fn sga_backward<T: Real>(
    cost: &Tensor<T>,
    guidance: &Tensor<T>,
    mask: &SgaMask,
    gy: &Tensor<T>,
) -> Result<(Tensor<T>, Tensor<T>)> {
    let dims = dims(cost.shape(), guidance.shape())?;
    same_shape("sga_backward", "output gradient", gy.shape(), cost.shape())?;
    let (dd, hw) = (dims.d, dims.hw());
    let mut gcost = Tensor::zeros(cost.shape());
    let mut gguid = Tensor::zeros(guidance.shape());
    for dir in 0..SGA_DIRECTIONS {
        let paths = paths(dir, dims.h, dims.w);
        for nc in 0..dims.n * dims.c {
            let s = Slab::new(cost, guidance, dims, nc, dir);
            let (a, kstar) = s.aggregate(&paths);
            let g: Vec<T> = (0..dd * hw)
                .map(|i| if mask[nc * dd * hw + i] as usize == dir { gy.data()[nc * dd * hw + i] } else { T::zero() })
                .collect();
            let mut tot = vec![T::zero(); dd * hw];
            let mut gw = vec![[T::zero(); SGA_WEIGHTS]; hw];
            let gc = &mut gcost.data_mut()[nc * dd * hw..][..dd * hw];
            for path in &paths {
                for t in (0..path.len()).rev() {
                    let p = path[t];
                    // T(p) = G(p) + what the successor's recurrence draws from A(p).
                    for d in 0..dd {
                        tot[d * hw + p] = g[d * hw + p];
                    }
                    if let Some(&succ) = path.get(t + 1) {
                        let t_succ: Vec<T> = (0..dd).map(|d| tot[d * hw + succ]).collect();
                        let ts = |d: usize| t_succ[d];
                        let to_max: T = t_succ.iter().copied().sum::<T>() * s.w(4, succ);
                        for d in 0..dd {
                            let mut v = s.w(1, succ) * ts(d);
                            if d + 1 < dd {
                                v = v + s.w(2, succ) * ts(d + 1);
                            }
                            if d >= 1 {
                                v = v + s.w(3, succ) * ts(d - 1);
                            }
                            if d == kstar[p] {
                                v = v + to_max;
                            }
                            tot[d * hw + p] = tot[d * hw + p] + v;
                        }
                    }
                    let tp = |d: usize| tot[d * hw + p];
                    if t == 0 {
                        let sum_w: T = (0..SGA_WEIGHTS).map(|k| s.w(k, p)).sum();
                        let tc: T = (0..dd).map(|d| tp(d) * s.c(p, d)).sum();
                        for d in 0..dd {
                            gc[d * hw + p] = gc[d * hw + p] + tp(d) * sum_w;
                        }
                        gw[p] = [tc; SGA_WEIGHTS];
                    } else {
                        let q = path[t - 1];
                        let aq = |d: usize| a[d * hw + q];
                        let mut w = [T::zero(); SGA_WEIGHTS];
                        for d in 0..dd {
                            let (cur, td) = (s.c(p, d), tp(d));
                            let mut dc = s.w(0, p);
                            let lower = if d >= 1 { aq(d - 1) } else { cur };
                            let upper = if d + 1 < dd { aq(d + 1) } else { cur };
                            if d == 0 {
                                dc = dc + s.w(2, p);
                            }
                            if d + 1 == dd {
                                dc = dc + s.w(3, p);
                            }
                            gc[d * hw + p] = gc[d * hw + p] + td * dc;
                            w[0] = w[0] + td * cur;
                            w[1] = w[1] + td * aq(d);
                            w[2] = w[2] + td * lower;
                            w[3] = w[3] + td * upper;
                            w[4] = w[4] + td * aq(kstar[q]);
                        }
                        gw[p] = w;
                    }
                }
            }
            let (n, c) = (nc / dims.c, nc % dims.c);
            for (k, chan) in (0..SGA_WEIGHTS)
                .map(|k| (k, n * SGA_DIRECTIONS * SGA_WEIGHTS * dims.c + (dir * dims.c + c) * SGA_WEIGHTS + k))
            {
                for (p, w) in gw.iter().enumerate() {
                    gguid.data_mut()[chan * hw + p] = w[k];
                }
            }
        }
    }
    Ok((gcost, gguid))
}
