//! `F.normalize(x, p=1, dim=axis, eps=1e-12)`: `y = x / max(Σ|x|, eps)` along one axis.
//!
//! SGA normalizes its 5 weights per direction (axis 2 of (N, 4C, 5, H, W)), LGA its 75 taps and the
//! final probabilities their disparities (axis 1).

use gastereo_core::shapes::{around_axis, same_shape};
use gastereo_core::{Real, Result, Tensor, L1_EPS};

pub fn l1_normalize<T: Real>(x: &Tensor<T>, axis: usize) -> Result<Tensor<T>> {
    let (outer, len, inner) = around_axis("l1_normalize", x.shape(), axis)?;
    let mut y = x.clone();
    for o in 0..outer {
        for i in 0..inner {
            let idx = |a: usize| (o * len + a) * inner + i;
            let norm = (0..len).map(|a| x.data()[idx(a)].abs()).sum::<T>().max(T::of(L1_EPS));
            for a in 0..len {
                y.data_mut()[idx(a)] = x.data()[idx(a)] / norm;
            }
        }
    }
    Ok(y)
}

/// For `n = Σ|x| > eps`: `gx = g/n − sign(x)·(Σ g·x)/n²` (sign(0) = 0); below eps the norm is the
/// constant eps and `gx = g/eps`.
pub fn l1_normalize_backward<T: Real>(x: &Tensor<T>, gy: &Tensor<T>, axis: usize) -> Result<Tensor<T>> {
    let (outer, len, inner) = around_axis("l1_normalize_backward", x.shape(), axis)?;
    same_shape("l1_normalize_backward", "output gradient", gy.shape(), x.shape())?;
    let mut gx = Tensor::zeros(x.shape());
    for o in 0..outer {
        for i in 0..inner {
            let idx = |a: usize| (o * len + a) * inner + i;
            let norm = (0..len).map(|a| x.data()[idx(a)].abs()).sum::<T>();
            let clamped = norm <= T::of(L1_EPS);
            let n = norm.max(T::of(L1_EPS));
            let dot = (0..len).map(|a| gy.data()[idx(a)] * x.data()[idx(a)]).sum::<T>();
            for a in 0..len {
                let xa = x.data()[idx(a)];
                let sign = if xa > T::zero() {
                    T::one()
                } else if xa < T::zero() {
                    -T::one()
                } else {
                    T::zero()
                };
                let through_norm = if clamped { T::zero() } else { sign * dot / (n * n) };
                gx.data_mut()[idx(a)] = gy.data()[idx(a)] / n - through_norm;
            }
        }
    }
    Ok(gx)
}
