//! `DisparityConfidence`: the probability mass on the planes within a radius of each pixel's
//! disparity, as `gastereo-ref/src/disparity_confidence.rs`; and fused with the softmin (and the
//! up-sampling) before it, as the soft argmin of `disparity_regression.rs` is.

use crate::disparity_regression::{block_planes, plane_map};
use crate::parallel::{exp_nonpositive, for_blocks, Shared};
use gastereo_core::shapes::{self, same_shape};
use gastereo_core::{Result, Tensor};
use multiversion::multiversion;

/// `disparity_confidence(softmin(x), disp, radius)` of x (N, D, H, W), virtual as in
/// `disparity_regression::soft_argmin`, without the probabilities.
pub fn soft_confidence(
    x: &Tensor,
    disp: &Tensor,
    planes: Option<&[Vec<(usize, f32)>]>,
    radius: usize,
) -> Result<Tensor> {
    let [n, d_in, h, w] = shapes::disparity_regression(x.shape())?;
    same_shape("disparity_confidence", "disparities", disp.shape(), &[n, h, w])?;
    let planes = plane_map(d_in, planes);
    let mut conf = Tensor::zeros(&[n, h, w]);
    let dst = Shared::new(conf.data_mut());
    let xd = x.data();
    for_blocks(n, h * w, |b, r| {
        // SAFETY: this block of pixels belongs to this task alone.
        let out = unsafe { dst.slice(b * h * w + r.start, r.len()) };
        let at = &disp.data()[b * h * w + r.start..][..r.len()];
        soft_confidence_block(&xd[b * d_in * h * w..][..d_in * h * w], h * w, &planes, radius, r.start, at, out);
    });
    Ok(conf)
}

/// [`soft_confidence`] of the pixels `start..start + out.len()`, whose disparities are `disp`, as
/// `soft_argmin_block`.
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512dq+avx512vl+avx2+fma", "x86_64+avx2+fma"))]
fn soft_confidence_block(
    x: &[f32],
    plane: usize,
    planes: &[Vec<(usize, f32)>],
    radius: usize,
    start: usize,
    disp: &[f32],
    out: &mut [f32],
) {
    let len = out.len();
    let (v, lowest, _) = block_planes(x, plane, planes, start, len);
    let last = (planes.len() - 1) as f32;
    let centre: Vec<f32> = disp.iter().map(|&d| (d + 0.5).floor().clamp(0.0, last)).collect();
    let r = radius as f32;
    let (mut total, mut near) = (vec![0.0f32; len], vec![0.0f32; len]);
    for (d, row) in v.chunks_exact(len).enumerate() {
        let d = d as f32;
        for ((((t, s), &l), &c), &x) in total.iter_mut().zip(near.iter_mut()).zip(&lowest).zip(&centre).zip(row) {
            let e = exp_nonpositive(l - x);
            *t += e;
            *s += if (d - c).abs() <= r { e } else { 0.0 };
        }
    }
    for ((o, &s), &t) in out.iter_mut().zip(&near).zip(&total) {
        *o = s / t;
    }
}

/// [`gastereo_core::ops::Op::DisparityConfidence`] of probabilities p (N, D, H, W).
pub fn disparity_confidence(p: &Tensor, disp: &Tensor, radius: usize) -> Result<Tensor> {
    let [n, d, h, w] = shapes::disparity_confidence(p.shape(), disp.shape())?;
    let mut conf = Tensor::zeros(&[n, h, w]);
    let dst = Shared::new(conf.data_mut());
    for_blocks(n, h * w, |b, r| {
        // SAFETY: this block of pixels belongs to this task alone.
        let out = unsafe { dst.slice(b * h * w + r.start, r.len()) };
        let at = &disp.data()[b * h * w + r.start..][..r.len()];
        for (i, (o, &v)) in out.iter_mut().zip(at).enumerate() {
            let c = nearest_plane(v, d);
            *o = (c.saturating_sub(radius)..(c + radius + 1).min(d))
                .map(|z| p.data()[(b * d + z) * h * w + r.start + i])
                .sum();
        }
    });
    Ok(conf)
}

/// The plane nearest disparity `v` among `d` planes.
fn nearest_plane(v: f32, d: usize) -> usize {
    (v + 0.5).floor().clamp(0.0, (d - 1) as f32) as usize
}
