//! `nn.Softmin(dim=1)` over the disparities of (N, D, H, W), as `gastereo-ref/src/softmin.rs`.

use crate::parallel::{exp_nonpositive, for_blocks, Shared};
use gastereo_core::shapes::{around_axis, same_shape};
use gastereo_core::{Result, Tensor};

pub fn softmin(x: &Tensor) -> Result<Tensor> {
    let (outer, len, inner) = around_axis("softmin", x.shape(), 1)?;
    let mut p = Tensor::zeros(x.shape());
    let dst = Shared::new(p.data_mut());
    let xd = x.data();
    for_blocks(outer, inner, |o, r| {
        let n = r.len();
        let row = |a: usize| &xd[(o * len + a) * inner + r.start..][..n];
        let mut lowest = vec![f32::INFINITY; n];
        for a in 0..len {
            lowest.iter_mut().zip(row(a)).for_each(|(l, &v)| *l = l.min(v));
        }
        let mut total = vec![0.0f32; n];
        for a in 0..len {
            // SAFETY: this block's positions along the axis belong to this task alone.
            let out = unsafe { dst.slice((o * len + a) * inner + r.start, n) };
            for (((e, t), &l), &v) in out.iter_mut().zip(total.iter_mut()).zip(&lowest).zip(row(a)) {
                *e = exp_nonpositive(l - v);
                *t += *e;
            }
        }
        for a in 0..len {
            // SAFETY: as above.
            let out = unsafe { dst.slice((o * len + a) * inner + r.start, n) };
            out.iter_mut().zip(&total).for_each(|(v, t)| *v /= t);
        }
    });
    Ok(p)
}

/// From the output `p`: `gx = −p · (g − Σ g·p)`.
pub fn softmin_backward(p: &Tensor, gy: &Tensor) -> Result<Tensor> {
    let (outer, len, inner) = around_axis("softmin_backward", p.shape(), 1)?;
    same_shape("softmin_backward", "output gradient", gy.shape(), p.shape())?;
    let mut gx = Tensor::zeros(p.shape());
    let dst = Shared::new(gx.data_mut());
    let (pd, gd) = (p.data(), gy.data());
    for_blocks(outer, inner, |o, r| {
        let n = r.len();
        let mut dot = vec![0.0f32; n];
        for a in 0..len {
            let at = (o * len + a) * inner + r.start;
            for i in 0..n {
                dot[i] += gd[at + i] * pd[at + i];
            }
        }
        for a in 0..len {
            let at = (o * len + a) * inner + r.start;
            // SAFETY: this block's positions along the axis belong to this task alone.
            let out = unsafe { dst.slice(at, n) };
            for i in 0..n {
                out[i] = -pd[at + i] * (gd[at + i] - dot[i]);
            }
        }
    });
    Ok(gx)
}
