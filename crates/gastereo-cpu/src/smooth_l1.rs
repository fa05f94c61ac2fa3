//! The official loss, `F.smooth_l1_loss(pred[mask], target[mask])` (β 1, valid `0 < target < max_disp`),
//! as `gastereo-ref/src/smooth_l1.rs`; the sum runs in f64 over fixed parts.

use crate::parallel::reduction_ranges;
use gastereo_core::shapes::same_shape;
use gastereo_core::{collective, Result, Tensor};
use rayon::prelude::*;

fn valid(t: f32, max_disp: f64) -> bool {
    t > 0.0 && (t as f64) < max_disp
}

/// The mean loss over valid pixels (0 when there is none) and their number (every rank's).
pub fn smooth_l1(pred: &Tensor, target: &Tensor, max_disp: f64) -> Result<(f32, usize)> {
    same_shape("smooth_l1", "prediction and target", pred.shape(), target.shape())?;
    let (p, t) = (pred.data(), target.data());
    let parts: Vec<(f64, usize)> = reduction_ranges(p.len())
        .into_par_iter()
        .map(|r| {
            let mut acc = (0.0f64, 0usize);
            for (&p, &t) in p[r.clone()].iter().zip(&t[r]) {
                if valid(t, max_disp) {
                    let e = (p - t).abs();
                    acc.0 += if e < 1.0 { 0.5 * e * e } else { e - 0.5 } as f64;
                    acc.1 += 1;
                }
            }
            acc
        })
        .collect();
    let (sum, count) = parts.iter().fold((0.0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    // In a data-parallel run, the mean over every rank's valid pixels (see gastereo-ref).
    let count = collective::total(count);
    Ok((if count == 0 { 0.0 } else { (sum / count as f64) as f32 }, count))
}

/// Gradient for the prediction, scaled by the loss gradient `g`: `g · clamp(e, −1, 1) / count`,
/// `count` the forward's.
pub fn smooth_l1_backward(pred: &Tensor, target: &Tensor, max_disp: f64, g: f32, count: usize) -> Result<Tensor> {
    same_shape("smooth_l1_backward", "prediction and target", pred.shape(), target.shape())?;
    let count = count.max(1) as f32;
    let data = pred
        .data()
        .par_iter()
        .zip(target.data())
        .map(|(&p, &t)| if valid(t, max_disp) { g * (p - t).clamp(-1.0, 1.0) / count } else { 0.0 })
        .collect();
    Ok(Tensor::from_vec(pred.shape(), data))
}
