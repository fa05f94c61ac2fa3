//! The concatenation cost volume of `GetCostVolume`, as `gastereo-ref/src/cost_volume.rs`. Where a
//! convolution reads it, the volume is never built: [`crate::im2col::Source::CostVolume`] builds
//! the rows the convolution gathers.

use gastereo_core::shapes::{self, same_shape};
use gastereo_core::{Result, Tensor};
use rayon::prelude::*;

pub fn cost_volume(left: &Tensor, right: &Tensor, planes: usize) -> Result<Tensor> {
    let [n, c, h, w] = shapes::cost_volume(left.shape(), right.shape())?;
    let mut cost = Tensor::zeros(&[n, 2 * c, planes, h, w]);
    cost.data_mut().par_chunks_mut(h * w).enumerate().for_each(|(t, plane)| {
        let (b, cc, i) = (t / (2 * c * planes), (t / planes) % (2 * c), t % planes);
        let (src, ch) = if cc < c { (left, cc) } else { (right, cc - c) };
        for y in 0..h {
            let row = &src.data()[((b * c + ch) * h + y) * w..][..w];
            let out = &mut plane[y * w..][..w];
            if i < w {
                if cc < c {
                    out[i..].copy_from_slice(&row[i..]);
                } else {
                    out[i..].copy_from_slice(&row[..w - i]);
                }
            }
        }
    });
    Ok(cost)
}

/// Gradients of [`cost_volume`] for the left and the right features.
pub fn cost_volume_backward(feature_shape: &[usize], gy: &Tensor) -> Result<(Tensor, Tensor)> {
    let [n, c, h, w] = shapes::cost_volume(feature_shape, feature_shape)?;
    let planes = gy.dim(2);
    same_shape("cost_volume_backward", "cost gradient", gy.shape(), &[n, 2 * c, planes, h, w])?;
    let (mut gl, mut gr) = (Tensor::zeros(feature_shape), Tensor::zeros(feature_shape));
    let at = |b: usize, cc: usize, i: usize, y: usize| &gy.data()[(((b * 2 * c + cc) * planes + i) * h + y) * w..][..w];
    gl.data_mut().par_chunks_mut(w).zip(gr.data_mut().par_chunks_mut(w)).enumerate().for_each(|(t, (l, r))| {
        let (b, ch, y) = (t / (c * h), (t / h) % c, t % h);
        for i in 0..planes.min(w) {
            let (gl_row, gr_row) = (at(b, ch, i, y), at(b, c + ch, i, y));
            for x in i..w {
                l[x] += gl_row[x];
                r[x - i] += gr_row[x];
            }
        }
    });
    Ok((gl, gr))
}
