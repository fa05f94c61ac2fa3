//! The 3×3×3 convolution (stride 1, padding 1) of a concatenation cost volume, the first layer of
//! every GA-Net's cost aggregation, without the volume's GEMM.
//!
//! Plane `d` of the volume holds the left features at x ≥ d and the right features shifted by d
//! (`right[x − d]`), zeros before. Kernel column (kd, kw) of an output at (d, y, x) reads plane
//! `d' = d + kd − 1` at column `x' = x + kw − 1`: the left features at x', the right ones at
//! x' − d', both only where d' ≤ x' < W. Neither depends on d except through that mask and
//! the shift, so a 2D convolution per kernel column (3 × 1 along H) of each view's features, done
//! once, gives every plane: each output row is the sum of 18 masked, shifted feature-conv rows.
//! GA-Net-1 at 1000×300: 26 GFLOP of GEMM become 0.3 GFLOP of convolutions and 18 additions per
//! output. The result equals the dense convolution up to the order of the sums.

use crate::conv::{conv, conv_with};
use crate::im2col::{Epilogue, Source};
use crate::parallel::Shared;
use gastereo_core::{ConvParams, Result, Tensor};
use rayon::prelude::*;

/// Whether [`conv3x3x3`] computes this convolution of a cost volume.
pub fn applies(w: &[usize], p: ConvParams) -> bool {
    w.len() == 5 && w[2..] == [3, 3, 3] && p == ConvParams::conv3d(1, 1)
}

/// `conv(cost_volume(left, right, planes), w)` without the volume: by kernel columns where
/// [`applies`], else gathered from the two views by im2col. `epilogue` is applied as it is written.
pub fn conv_of_cost_volume(
    left: &Tensor,
    right: &Tensor,
    planes: usize,
    w: &Tensor,
    p: ConvParams,
    epilogue: Option<&Epilogue>,
) -> Result<Tensor> {
    if applies(w.shape(), p) {
        conv3x3x3(left, right, planes, w, epilogue)
    } else {
        conv_with(&Source::CostVolume { left, right, planes }, w, p, epilogue)
    }
}

/// The per-column weights of one view (channels `c0..c0 + c` of `w`, (O, 2C, 3, 3, 3)): a 2D
/// weight (9·O, C, 3, 1) whose output channel (kd·3 + kw)·O + o is kernel column (kd, kw) of
/// output channel o.
fn column_weights(w: &Tensor, c0: usize, c: usize) -> Tensor {
    let (o_n, c_all) = (w.dim(0), w.dim(1));
    let mut out = vec![0.0f32; 9 * o_n * c * 3];
    for kd in 0..3 {
        for kw in 0..3 {
            for o in 0..o_n {
                for ci in 0..c {
                    for kh in 0..3 {
                        let src = (((o * c_all + c0 + ci) * 3 + kd) * 3 + kh) * 3 + kw;
                        out[((((kd * 3 + kw) * o_n + o) * c + ci) * 3) + kh] = w.data()[src];
                    }
                }
            }
        }
    }
    Tensor::from_vec(&[9 * o_n, c, 3, 1], out)
}

/// `conv(cost_volume(left, right, planes), w)` for a 3×3×3 kernel, stride 1, padding 1; left and
/// right are (N, C, H, W), `w` is (O, 2C, 3, 3, 3). `epilogue` is applied to each output row.
pub fn conv3x3x3(
    left: &Tensor,
    right: &Tensor,
    planes: usize,
    w: &Tensor,
    epilogue: Option<&Epilogue>,
) -> Result<Tensor> {
    let [n_n, c, h_n, w_n] = *left.shape() else { unreachable!("checked by the graph") };
    let o_n = w.dim(0);
    let columns = ConvParams { stride: [1, 1, 1], padding: [0, 1, 0] };
    // (N, 9·O, H, W) each: kernel column (kd, kw) of each output channel, per view.
    let pl = conv(left, &column_weights(w, 0, c), columns)?;
    let pr = conv(right, &column_weights(w, c, c), columns)?;
    let mut out = Tensor::zeros(&[n_n, o_n, planes, h_n, w_n]);
    let dst = Shared::new(out.data_mut());
    let plane = h_n * w_n;
    (0..n_n * o_n * h_n).into_par_iter().for_each(|task| {
        let (n, o, y) = (task / (o_n * h_n), (task / h_n) % o_n, task % h_n);
        let at = |kd: usize, kw: usize| ((n * 9 * o_n + (kd * 3 + kw) * o_n + o) * h_n + y) * w_n;
        for d in 0..planes {
            // SAFETY: row y of plane d of channel (n, o) belongs to this task alone.
            let out = unsafe { dst.slice(((n * o_n + o) * planes + d) * plane + y * w_n, w_n) };
            for kd in 0..3 {
                let Some(dp) = (d + kd).checked_sub(1).filter(|&dp| dp < planes) else { continue };
                for kw in 0..3 {
                    // Outputs x whose tap x' = x + kw − 1 lies in [dp, W).
                    let lo = (dp + 1).saturating_sub(kw);
                    let hi = (w_n + 1 - kw).min(w_n);
                    if lo >= hi {
                        continue;
                    }
                    let first = lo + kw - 1;
                    let (l, r) = (&pl.data()[at(kd, kw) + first..], &pr.data()[at(kd, kw) + first - dp..]);
                    for ((v, &a), &b) in out[lo..hi].iter_mut().zip(l).zip(r) {
                        *v += a + b;
                    }
                }
            }
            if let Some(e) = epilogue {
                e.apply(o, out);
            }
        }
    });
    Ok(out)
}
