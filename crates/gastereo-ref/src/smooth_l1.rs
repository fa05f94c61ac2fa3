//! `F.smooth_l1_loss(pred[mask], target[mask])` with beta 1, the mean over valid pixels of `0.5·e²`
//! (|e| < 1) or `|e| − 0.5`. Valid is `0 < target < max_disp`: the official training's
//! `target < max_disp`, and also KITTI's 0 and Middlebury's +inf (and NaN) marked unknown. With no
//! valid pixel the loss is 0 (PyTorch would give NaN).

use gastereo_core::shapes::same_shape;
use gastereo_core::{collective, Real, Result, Tensor};

fn valid<T: Real>(target: T, max_disp: f64) -> bool {
    target > T::zero() && target < T::of(max_disp)
}

pub fn count_valid<T: Real>(target: &Tensor<T>, max_disp: f64) -> usize {
    target.data().iter().filter(|&&t| valid(t, max_disp)).count()
}

/// The mean loss and the count of valid pixels it is over: in a data-parallel run, every rank's
/// (the loss of the global batch is the sum of the ranks' shares, each its sum over that count).
pub fn smooth_l1<T: Real>(pred: &Tensor<T>, target: &Tensor<T>, max_disp: f64) -> Result<(T, usize)> {
    same_shape("smooth_l1", "prediction and target", pred.shape(), target.shape())?;
    let count = collective::total(count_valid(target, max_disp));
    let sum: T = pred
        .data()
        .iter()
        .zip(target.data())
        .filter(|&(_, &t)| valid(t, max_disp))
        .map(|(&p, &t)| {
            let e = (p - t).abs();
            if e < T::one() {
                T::of(0.5) * e * e
            } else {
                e - T::of(0.5)
            }
        })
        .sum();
    Ok((if count == 0 { T::zero() } else { sum / T::of(count as f64) }, count))
}

/// Gradient for the prediction, scaled by the loss gradient `g`: `g · clamp(e, −1, 1) / count`,
/// `count` the forward's.
pub fn smooth_l1_backward<T: Real>(
    pred: &Tensor<T>,
    target: &Tensor<T>,
    max_disp: f64,
    g: T,
    count: usize,
) -> Result<Tensor<T>> {
    same_shape("smooth_l1_backward", "prediction and target", pred.shape(), target.shape())?;
    let count = T::of(count.max(1) as f64);
    let data = pred
        .data()
        .iter()
        .zip(target.data())
        .map(|(&p, &t)| if valid(t, max_disp) { g * (p - t).max(-T::one()).min(T::one()) / count } else { T::zero() })
        .collect();
    Ok(Tensor::from_vec(pred.shape(), data))
}
