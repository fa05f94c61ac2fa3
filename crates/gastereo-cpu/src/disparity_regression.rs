//! `DisparityRegression`: `disp = Σ_d d · p_d`, as `gastereo-ref/src/disparity_regression.rs`.

use crate::parallel::{exp_nonpositive, for_blocks, Shared};
use gastereo_core::shapes::{self, same_shape};
use gastereo_core::{Result, Tensor};
use multiversion::multiversion;

pub fn disparity_regression(p: &Tensor) -> Result<Tensor> {
    let [n, d, h, w] = shapes::disparity_regression(p.shape())?;
    let mut disp = Tensor::zeros(&[n, h, w]);
    let dst = Shared::new(disp.data_mut());
    for_blocks(n, h * w, |b, r| {
        // SAFETY: this block of pixels belongs to this task alone.
        let out = unsafe { dst.slice(b * h * w + r.start, r.len()) };
        for z in 0..d {
            let row = &p.data()[(b * d + z) * h * w + r.start..][..r.len()];
            out.iter_mut().zip(row).for_each(|(o, &v)| *o += z as f32 * v);
        }
    });
    Ok(disp)
}

pub fn disparity_regression_backward(p_shape: &[usize], gy: &Tensor) -> Result<Tensor> {
    let [n, d, h, w] = shapes::disparity_regression(p_shape)?;
    same_shape("disparity_regression_backward", "output gradient", gy.shape(), &[n, h, w])?;
    let mut gp = Tensor::zeros(p_shape);
    let dst = Shared::new(gp.data_mut());
    for_blocks(n, h * w, |b, r| {
        let g = &gy.data()[b * h * w + r.start..][..r.len()];
        for z in 0..d {
            // SAFETY: this block of pixels belongs to this task alone.
            let out = unsafe { dst.slice((b * d + z) * h * w + r.start, r.len()) };
            out.iter_mut().zip(g).for_each(|(o, &v)| *o = z as f32 * v);
        }
    });
    Ok(gp)
}

/// `disparity_regression(softmin(x))` of x (N, D, H, W) without the probabilities:
/// `Σ_d d·e^(m − x_d) / Σ_d e^(m − x_d)`, `m` the minimum. With `planes`, x is virtual: plane
/// `d` is `Σ f · x[i]` over `planes[d]`'s (i, f), e.g. an up-sampling along D that is never built.
pub fn soft_argmin(x: &Tensor, planes: Option<&[Vec<(usize, f32)>]>) -> Result<Tensor> {
    let [n, d_in, h, w] = shapes::disparity_regression(x.shape())?;
    let identity: Vec<Vec<(usize, f32)>>;
    let planes = match planes {
        Some(p) => p,
        None => {
            identity = (0..d_in).map(|d| vec![(d, 1.0)]).collect();
            &identity
        }
    };
    let mut disp = Tensor::zeros(&[n, h, w]);
    let dst = Shared::new(disp.data_mut());
    let xd = x.data();
    for_blocks(n, h * w, |b, r| {
        // SAFETY: this block of pixels belongs to this task alone.
        let out = unsafe { dst.slice(b * h * w + r.start, r.len()) };
        soft_argmin_block(&xd[b * d_in * h * w..][..d_in * h * w], h * w, planes, r.start, out);
    });
    Ok(disp)
}

/// [`soft_argmin`] of the pixels `start..start + out.len()` of one sample `x` (planes of `plane`
/// values), compiled for AVX2 too and picked at run time: the same operations in the same order
/// on wider vectors, so the result is identical.
#[multiversion(targets("x86_64+avx2+fma"))]
fn soft_argmin_block(x: &[f32], plane: usize, planes: &[Vec<(usize, f32)>], start: usize, out: &mut [f32]) {
    let len = out.len();
    // The block's planes, built once (D × 1024 values: in L2), and their minimum.
    let mut v = vec![0.0f32; planes.len() * len];
    let mut lowest = vec![f32::INFINITY; len];
    for (d, row) in v.chunks_exact_mut(len).enumerate() {
        for &(i, f) in &planes[d] {
            let src = &x[i * plane + start..][..len];
            row.iter_mut().zip(src).for_each(|(v, &s)| *v += f * s);
        }
        lowest.iter_mut().zip(&*row).for_each(|(l, &x)| *l = l.min(x));
    }
    let (mut total, mut weighted) = (vec![0.0f32; len], vec![0.0f32; len]);
    for (d, row) in v.chunks_exact(len).enumerate() {
        for (((t, s), &l), &x) in total.iter_mut().zip(weighted.iter_mut()).zip(&lowest).zip(row) {
            let e = exp_nonpositive(l - x);
            *t += e;
            *s += d as f32 * e;
        }
    }
    for ((o, &s), &t) in out.iter_mut().zip(&weighted).zip(&total) {
        *o = s / t;
    }
}
