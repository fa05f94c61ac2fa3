//! `F.normalize(x, p=1, dim=axis, eps=1e-12)`, as `gastereo-ref/src/l1_normalize.rs`.

use crate::parallel::{for_blocks, Shared};
use gastereo_core::shapes::{around_axis, same_shape};
use gastereo_core::{Result, Tensor, L1_EPS};

pub fn l1_normalize(x: &Tensor, axis: usize) -> Result<Tensor> {
    let (outer, len, inner) = around_axis("l1_normalize", x.shape(), axis)?;
    let mut y = Tensor::zeros(x.shape());
    let dst = Shared::new(y.data_mut());
    let xd = x.data();
    for_blocks(outer, inner, |o, r| {
        let mut norm = vec![0.0f32; r.len()];
        for a in 0..len {
            let row = &xd[(o * len + a) * inner..][r.clone()];
            norm.iter_mut().zip(row).for_each(|(n, v)| *n += v.abs());
        }
        norm.iter_mut().for_each(|n| *n = n.max(L1_EPS as f32));
        for a in 0..len {
            let at = (o * len + a) * inner + r.start;
            // SAFETY: this block's positions along the axis belong to this task alone.
            let out = unsafe { dst.slice(at, r.len()) };
            for ((y, &v), &n) in out.iter_mut().zip(&xd[at..at + r.len()]).zip(&norm) {
                *y = v / n;
            }
        }
    });
    Ok(y)
}

/// For `n = Σ|x| > eps`: `gx = g/n − sign(x)·(Σ g·x)/n²`; below eps `gx = g/eps`.
pub fn l1_normalize_backward(x: &Tensor, gy: &Tensor, axis: usize) -> Result<Tensor> {
    let (outer, len, inner) = around_axis("l1_normalize_backward", x.shape(), axis)?;
    same_shape("l1_normalize_backward", "output gradient", gy.shape(), x.shape())?;
    let mut gx = Tensor::zeros(x.shape());
    let dst = Shared::new(gx.data_mut());
    let (xd, gd) = (x.data(), gy.data());
    for_blocks(outer, inner, |o, r| {
        let (mut norm, mut dot) = (vec![0.0f32; r.len()], vec![0.0f32; r.len()]);
        for a in 0..len {
            let at = (o * len + a) * inner + r.start;
            for i in 0..r.len() {
                norm[i] += xd[at + i].abs();
                dot[i] += gd[at + i] * xd[at + i];
            }
        }
        for a in 0..len {
            let at = (o * len + a) * inner + r.start;
            // SAFETY: this block's positions along the axis belong to this task alone.
            let out = unsafe { dst.slice(at, r.len()) };
            for (i, g) in out.iter_mut().enumerate() {
                let clamped = norm[i] <= L1_EPS as f32;
                let n = norm[i].max(L1_EPS as f32);
                let v = xd[at + i];
                let sign = if v > 0.0 {
                    1.0
                } else if v < 0.0 {
                    -1.0
                } else {
                    0.0
                };
                let through_norm = if clamped { 0.0 } else { sign * dot[i] / (n * n) };
                *g = gd[at + i] / n - through_norm;
            }
        }
    });
    Ok(gx)
}
