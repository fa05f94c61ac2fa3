//! `nn.Softmin(dim=1)`: `p = softmax(−x)` over the disparity axis of (N, D, H, W).

use gastereo_core::shapes::{around_axis, same_shape};
use gastereo_core::{Real, Result, Tensor};

pub fn softmin<T: Real>(x: &Tensor<T>) -> Result<Tensor<T>> {
    let (outer, len, inner) = around_axis("softmin", x.shape(), 1)?;
    let mut p = Tensor::zeros(x.shape());
    for o in 0..outer {
        for i in 0..inner {
            let idx = |a: usize| (o * len + a) * inner + i;
            let lowest = (0..len).map(|a| x.data()[idx(a)]).fold(T::infinity(), T::min);
            let total: T = (0..len).map(|a| (lowest - x.data()[idx(a)]).exp()).sum();
            for a in 0..len {
                p.data_mut()[idx(a)] = (lowest - x.data()[idx(a)]).exp() / total;
            }
        }
    }
    Ok(p)
}

/// From the output `p`: `gx = −p · (g − Σ g·p)`.
pub fn softmin_backward<T: Real>(p: &Tensor<T>, gy: &Tensor<T>) -> Result<Tensor<T>> {
    let (outer, len, inner) = around_axis("softmin_backward", p.shape(), 1)?;
    same_shape("softmin_backward", "output gradient", gy.shape(), p.shape())?;
    let mut gx = Tensor::zeros(p.shape());
    for o in 0..outer {
        for i in 0..inner {
            let idx = |a: usize| (o * len + a) * inner + i;
            let dot: T = (0..len).map(|a| gy.data()[idx(a)] * p.data()[idx(a)]).sum();
            for a in 0..len {
                gx.data_mut()[idx(a)] = -p.data()[idx(a)] * (gy.data()[idx(a)] - dot);
            }
        }
    }
    Ok(gx)
}
