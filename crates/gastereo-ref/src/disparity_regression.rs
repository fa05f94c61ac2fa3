//! `DisparityRegression`: `disp = Σ_d d · p_d` over the disparity axis of (N, D, H, W) → (N, H, W).

use crate::layout::same_shape;
use gastereo_core::{Error, Real, Result, Tensor};

fn dims(op: &'static str, p: &[usize]) -> Result<[usize; 4]> {
    match *p {
        [n, d, h, w] => Ok([n, d, h, w]),
        _ => Err(Error::shape(
            op,
            format!("probabilities must be N, D, H, W; got {p:?}"),
        )),
    }
}

pub fn disparity_regression<T: Real>(p: &Tensor<T>) -> Result<Tensor<T>> {
    let [n, d, h, w] = dims("disparity_regression", p.shape())?;
    let mut disp = Tensor::zeros(&[n, h, w]);
    for b in 0..n {
        for z in 0..d {
            for i in 0..h * w {
                let v = &mut disp.data_mut()[b * h * w + i];
                *v = *v + T::of(z as f64) * p.data()[(b * d + z) * h * w + i];
            }
        }
    }
    Ok(disp)
}

pub fn disparity_regression_backward<T: Real>(
    p_shape: &[usize],
    gy: &Tensor<T>,
) -> Result<Tensor<T>> {
    let [n, d, h, w] = dims("disparity_regression_backward", p_shape)?;
    same_shape(
        "disparity_regression_backward",
        "output gradient",
        gy.shape(),
        &[n, h, w],
    )?;
    let mut gp = Tensor::zeros(p_shape);
    for b in 0..n {
        for z in 0..d {
            for i in 0..h * w {
                gp.data_mut()[(b * d + z) * h * w + i] = T::of(z as f64) * gy.data()[b * h * w + i];
            }
        }
    }
    Ok(gp)
}
