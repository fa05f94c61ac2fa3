//! `DisparityRegression`: `disp = Σ_d d · p_d` over the disparity axis of (N, D, H, W) → (N, H, W).

use gastereo_core::shapes::{self, same_shape};
use gastereo_core::{Real, Result, Tensor};

pub fn disparity_regression<T: Real>(p: &Tensor<T>) -> Result<Tensor<T>> {
    let [n, d, h, w] = shapes::disparity_regression(p.shape())?;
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

pub fn disparity_regression_backward<T: Real>(p_shape: &[usize], gy: &Tensor<T>) -> Result<Tensor<T>> {
    let [n, d, h, w] = shapes::disparity_regression(p_shape)?;
    same_shape("disparity_regression_backward", "output gradient", gy.shape(), &[n, h, w])?;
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

/// `Σ d·p_d / Σ p_d` over the planes within `k` of each pixel's most probable plane (the first, on
/// ties): [`gastereo_core::ops::Op::DisparityRegression`] with a window. That plane itself where
/// the window's probabilities sum to zero.
pub fn disparity_regression_window<T: Real>(p: &Tensor<T>, k: usize) -> Result<Tensor<T>> {
    let [n, d, h, w] = shapes::disparity_regression(p.shape())?;
    let mut disp = Tensor::zeros(&[n, h, w]);
    for b in 0..n {
        for i in 0..h * w {
            let at = |z: usize| p.data()[(b * d + z) * h * w + i];
            let best = (1..d).fold(0, |best, z| if at(z) > at(best) { z } else { best });
            let (mut total, mut weighted) = (T::zero(), T::zero());
            for z in best.saturating_sub(k)..(best + k + 1).min(d) {
                total = total + at(z);
                weighted = weighted + T::of(z as f64) * at(z);
            }
            disp.data_mut()[b * h * w + i] = if total != T::zero() { weighted / total } else { T::of(best as f64) };
        }
    }
    Ok(disp)
}
