//! `DisparityRegression`: `disp = Σ_d d · p_d`, or over a window around the most probable plane,
//! as `gastereo-ref/src/disparity_regression.rs`.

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

/// Over the planes within `k` of each pixel's most probable one (the first, on ties), renormalized.
pub fn disparity_regression_window(p: &Tensor, k: usize) -> Result<Tensor> {
    let [n, d, h, w] = shapes::disparity_regression(p.shape())?;
    let mut disp = Tensor::zeros(&[n, h, w]);
    let dst = Shared::new(disp.data_mut());
    for_blocks(n, h * w, |b, r| {
        // SAFETY: this block of pixels belongs to this task alone.
        let out = unsafe { dst.slice(b * h * w + r.start, r.len()) };
        let plane = |z: usize| &p.data()[(b * d + z) * h * w + r.start..][..r.len()];
        let (mut highest, mut best) = (plane(0).to_vec(), vec![0usize; r.len()]);
        for z in 1..d {
            for ((m, at), &v) in highest.iter_mut().zip(best.iter_mut()).zip(plane(z)) {
                if v > *m {
                    (*m, *at) = (v, z);
                }
            }
        }
        for (i, (o, &at)) in out.iter_mut().zip(&best).enumerate() {
            let (mut total, mut weighted) = (0.0f32, 0.0f32);
            for z in at.saturating_sub(k)..(at + k + 1).min(d) {
                let v = plane(z)[i];
                total += v;
                weighted += z as f32 * v;
            }
            *o = if total != 0.0 { weighted / total } else { at as f32 };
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

/// The planes of a soft argmin: `planes[d]` lists the (input plane, factor) pairs whose sum is
/// plane `d` (an up-sampling along D that is never built), or none for x's own planes.
pub(crate) fn plane_map(
    d_in: usize,
    planes: Option<&[Vec<(usize, f32)>]>,
) -> std::borrow::Cow<'_, [Vec<(usize, f32)>]> {
    match planes {
        Some(p) => std::borrow::Cow::Borrowed(p),
        None => std::borrow::Cow::Owned((0..d_in).map(|d| vec![(d, 1.0)]).collect()),
    }
}

/// `disparity_regression(softmin(x))` of x (N, D, H, W) without the probabilities:
/// `Σ_d d·e^(m − x_d) / Σ_d e^(m − x_d)`, `m` the minimum; with `window` k, over the planes within
/// k of the (first) minimum only. With `planes`, x is virtual: plane `d` is `Σ f · x[i]` over
/// `planes[d]`'s (i, f), e.g. an up-sampling along D that is never built.
pub fn soft_argmin(x: &Tensor, planes: Option<&[Vec<(usize, f32)>]>, window: Option<usize>) -> Result<Tensor> {
    let [n, d_in, h, w] = shapes::disparity_regression(x.shape())?;
    let planes = plane_map(d_in, planes);
    let mut disp = Tensor::zeros(&[n, h, w]);
    let dst = Shared::new(disp.data_mut());
    let xd = x.data();
    for_blocks(n, h * w, |b, r| {
        // SAFETY: this block of pixels belongs to this task alone.
        let out = unsafe { dst.slice(b * h * w + r.start, r.len()) };
        let k = window.unwrap_or(planes.len());
        soft_argmin_block(&xd[b * d_in * h * w..][..d_in * h * w], h * w, &planes, k, r.start, out);
    });
    Ok(disp)
}

/// The pixels `start..start + len` of one sample's virtual planes, one row of `len` a plane, and
/// each pixel's minimum over them and its (first) plane.
#[inline(always)]
pub(crate) fn block_planes(
    x: &[f32],
    plane: usize,
    planes: &[Vec<(usize, f32)>],
    start: usize,
    len: usize,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    // The block's planes, built once (D × 1024 values: in L2), their minimum and where it is.
    let mut v = vec![0.0f32; planes.len() * len];
    // Plane numbers as f32 (exact below 2^24) and selects, not branches, so that these loops
    // vectorize: with a usize index and an `if` they ran scalar, 5× slower (GA-Net-1 at 1000×300).
    let (mut lowest, mut at) = (vec![f32::INFINITY; len], vec![0.0f32; len]);
    for (d, row) in v.chunks_exact_mut(len).enumerate() {
        for &(i, f) in &planes[d] {
            let src = &x[i * plane + start..][..len];
            row.iter_mut().zip(src).for_each(|(v, &s)| *v += f * s);
        }
        for ((l, a), &x) in lowest.iter_mut().zip(at.iter_mut()).zip(&*row) {
            let lower = x < *l;
            *a = if lower { d as f32 } else { *a };
            *l = if lower { x } else { *l };
        }
    }
    (v, lowest, at)
}

/// [`soft_argmin`] of the pixels `start..start + out.len()` of one sample `x` (planes of `plane`
/// values), compiled for AVX2 and AVX-512 too and picked at run time: the same operations in the
/// same order on wider vectors, so the result is identical (AVX-512 halves it on a Zen 4 VM:
/// 0.095 → 0.05 s for GA-Net-1 at 1000×300; the target features need Rust 1.89).
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512dq+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
fn soft_argmin_block(x: &[f32], plane: usize, planes: &[Vec<(usize, f32)>], k: usize, start: usize, out: &mut [f32]) {
    let len = out.len();
    let (v, lowest, at) = block_planes(x, plane, planes, start, len);
    let k = k as f32;
    let (mut total, mut weighted) = (vec![0.0f32; len], vec![0.0f32; len]);
    for (d, row) in v.chunks_exact(len).enumerate() {
        let d = d as f32;
        for ((((t, s), &l), &a), &x) in total.iter_mut().zip(weighted.iter_mut()).zip(&lowest).zip(&at).zip(row) {
            let e = exp_nonpositive(l - x);
            let e = if (d - a).abs() <= k { e } else { 0.0 };
            *t += e;
            *s += d * e;
        }
    }
    for ((o, &s), &t) in out.iter_mut().zip(&weighted).zip(&total) {
        *o = s / t;
    }
}
