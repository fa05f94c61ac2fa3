//! Warping along x by a disparity, as `gastereo-ref/src/warp.rs`: one task per row of x for the
//! output and x's gradient (a row's taps stay in the row, so each task writes its own row), one
//! per image row for the disparity's gradient (a sum over the channels).

use gastereo_core::ops::warp::shape;
use gastereo_core::shapes::same_shape;
use gastereo_core::{Result, Tensor};
use rayon::prelude::*;

/// The left tap's column (possibly −1 or W − 1, whose right neighbour is outside) and the right
/// tap's weight of sample position `s`; `None` where neither tap lies in `0..width`.
#[inline]
fn taps(s: f32, width: usize) -> Option<(isize, f32)> {
    // Also false for NaN: a non-finite position reads nothing.
    if !(s > -1.0 && s < width as f32) {
        return None;
    }
    let f = s.floor();
    Some((f as isize, s - f))
}

/// The value of row `x` at column `i`, 0 outside.
#[inline]
fn at(x: &[f32], i: isize) -> f32 {
    if i >= 0 && (i as usize) < x.len() {
        x[i as usize]
    } else {
        0.0
    }
}

pub fn warp(x: &Tensor, disp: &Tensor) -> Result<Tensor> {
    let [_, c, h, w] = shape(x.shape(), disp.shape())?;
    let mut y = Tensor::zeros(x.shape());
    let (xd, dd) = (x.data(), disp.data());
    y.data_mut().par_chunks_mut(w).enumerate().for_each(|(row, out)| {
        let (b, r) = (row / (c * h), row % h);
        let (src, d) = (&xd[row * w..][..w], &dd[(b * h + r) * w..][..w]);
        for (col, (o, &d)) in out.iter_mut().zip(d).enumerate() {
            *o = taps(col as f32 - d, w).map_or(0.0, |(i, l)| (1.0 - l) * at(src, i) + l * at(src, i + 1));
        }
    });
    Ok(y)
}

/// The gradients of x and of the disparities, given the output's gradient `gy`.
pub fn warp_backward(x: &Tensor, disp: &Tensor, gy: &Tensor) -> Result<(Tensor, Tensor)> {
    let [_, c, h, w] = shape(x.shape(), disp.shape())?;
    same_shape("warp_backward", "output gradient", gy.shape(), x.shape())?;
    let (xd, dd, gyd) = (x.data(), disp.data(), gy.data());
    let mut gx = Tensor::zeros(x.shape());
    gx.data_mut().par_chunks_mut(w).enumerate().for_each(|(row, gxr)| {
        let (b, r) = (row / (c * h), row % h);
        let (g, d) = (&gyd[row * w..][..w], &dd[(b * h + r) * w..][..w]);
        for (col, (&g, &d)) in g.iter().zip(d).enumerate() {
            if let Some((i, l)) = taps(col as f32 - d, w) {
                if i >= 0 {
                    gxr[i as usize] += (1.0 - l) * g;
                }
                if i + 1 < w as isize {
                    gxr[(i + 1) as usize] += l * g;
                }
            }
        }
    });
    let mut gd = Tensor::zeros(disp.shape());
    gd.data_mut().par_chunks_mut(w).enumerate().for_each(|(image_row, gdr)| {
        let (b, r) = (image_row / h, image_row % h);
        let d = &dd[image_row * w..][..w];
        for ch in 0..c {
            let row = (b * c + ch) * h + r;
            let (src, g) = (&xd[row * w..][..w], &gyd[row * w..][..w]);
            for (col, (o, (&g, &d))) in gdr.iter_mut().zip(g.iter().zip(d)).enumerate() {
                if let Some((i, _)) = taps(col as f32 - d, w) {
                    *o -= g * (at(src, i + 1) - at(src, i));
                }
            }
        }
    });
    Ok((gx, gd))
}
