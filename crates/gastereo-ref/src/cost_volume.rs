//! The concatenation cost volume of `GetCostVolume`.
//!
//! From left and right features (N, C, H, W) it builds (N, 2C, D, H, W) with
//! `cost[n, c, i, y, x] = L[n, c, y, x]` and `cost[n, C + c, i, y, x] = R[n, c, y, x − i]` where
//! `x ≥ i`, and zeros where `x < i`. The official code uses D = maxdisp / 3 + 1 = 65 planes.

use gastereo_core::shapes::{self, same_shape};
use gastereo_core::{Real, Result, Tensor};

pub fn cost_volume<T: Real>(left: &Tensor<T>, right: &Tensor<T>, planes: usize) -> Result<Tensor<T>> {
    let [n, c, h, w] = shapes::cost_volume(left.shape(), right.shape())?;
    let mut cost = Tensor::zeros(&[n, 2 * c, planes, h, w]);
    for b in 0..n {
        for ch in 0..c {
            for i in 0..planes {
                for y in 0..h {
                    for x in i..w {
                        let src = ((b * c + ch) * h + y) * w;
                        let dst = |cc: usize| (((b * 2 * c + cc) * planes + i) * h + y) * w + x;
                        cost.data_mut()[dst(ch)] = left.data()[src + x];
                        cost.data_mut()[dst(c + ch)] = right.data()[src + x - i];
                    }
                }
            }
        }
    }
    Ok(cost)
}

/// Gradients of [`cost_volume`] for the left and the right features.
pub fn cost_volume_backward<T: Real>(feature_shape: &[usize], gy: &Tensor<T>) -> Result<(Tensor<T>, Tensor<T>)> {
    let [n, c, h, w] = shapes::cost_volume(feature_shape, feature_shape)?;
    let planes = gy.dim(2);
    same_shape("cost_volume_backward", "cost gradient", gy.shape(), &[n, 2 * c, planes, h, w])?;
    let (mut gl, mut gr) = (Tensor::zeros(feature_shape), Tensor::zeros(feature_shape));
    for b in 0..n {
        for ch in 0..c {
            for i in 0..planes {
                for y in 0..h {
                    for x in i..w {
                        let src = ((b * c + ch) * h + y) * w;
                        let at = |cc: usize| gy.data()[(((b * 2 * c + cc) * planes + i) * h + y) * w + x];
                        gl.data_mut()[src + x] = gl.data()[src + x] + at(ch);
                        gr.data_mut()[src + x - i] = gr.data()[src + x - i] + at(c + ch);
                    }
                }
            }
        }
    }
    Ok((gl, gr))
}
