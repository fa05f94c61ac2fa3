//! `DisparityRegression`: `disp = Σ_d d · p_d`, as `gastereo-ref/src/disparity_regression.rs`.

use crate::parallel::{for_blocks, Shared};
use gastereo_core::shapes::{self, same_shape};
use gastereo_core::{Result, Tensor};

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
