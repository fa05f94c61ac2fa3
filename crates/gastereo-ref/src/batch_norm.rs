//! `BatchNorm2d` / `BatchNorm3d` (affine) with the official `sync_bn` semantics.
//!
//! Inference uses the running statistics, with the official formula
//! `std = sqrt((running_var + mean²) − mean² + eps)`. Training uses the batch statistics over
//! (N, spatial) with the biased variance, and updates the running statistics with that biased
//! variance (stock PyTorch would use the unbiased one).
//!
//! In a data-parallel run the sums are every rank's (`gastereo_core::collective`), in the same
//! sequence on every backend, so that ranks on different backends can train together: forward,
//! the element count, Σx (C values), Σ(x − μ)² (C); backward, those three, then Σg (C) and
//! Σg·(x − μ) (C) in one sum.

use gastereo_core::shapes::same_shape;
use gastereo_core::{collective, BatchNormParams, Real, Result, Tensor};

/// Per-channel parameters and statistics of one batch-norm layer.
#[derive(Clone, Debug)]
pub struct BatchNormState<T> {
    pub weight: Tensor<T>,
    pub bias: Tensor<T>,
    pub running_mean: Tensor<T>,
    pub running_var: Tensor<T>,
}

/// The batch statistics a training forward used, kept for its backward.
#[derive(Clone, Debug)]
pub struct BatchStats<T> {
    pub mean: Vec<T>,
    /// Biased variance.
    pub var: Vec<T>,
    /// The elements per channel they are over (every rank's).
    pub count: T,
}

/// (N, C, spatial) of an NC… tensor, checked against a state with C channels.
fn dims<T: Real>(x: &Tensor<T>, st: &BatchNormState<T>) -> Result<(usize, usize, usize)> {
    gastereo_core::shapes::batch_norm(
        x.shape(),
        &[
            ("weight", st.weight.shape()),
            ("bias", st.bias.shape()),
            ("running_mean", st.running_mean.shape()),
            ("running_var", st.running_var.shape()),
        ],
    )
}

fn inference_std<T: Real>(mean: T, var: T, eps: f64) -> T {
    let exs = var + mean * mean;
    (exs - mean * mean + T::of(eps)).sqrt()
}

/// `y = γ (x − μ) / σ + β` per channel.
fn normalize<T: Real>(x: &Tensor<T>, st: &BatchNormState<T>, mean: &[T], std: &[T]) -> Result<Tensor<T>> {
    let (n, c, s) = dims(x, st)?;
    let mut y = Tensor::zeros(x.shape());
    for b in 0..n {
        for ch in 0..c {
            let (g, be) = (st.weight.data()[ch], st.bias.data()[ch]);
            let base = (b * c + ch) * s;
            for i in base..base + s {
                y.data_mut()[i] = g * (x.data()[i] - mean[ch]) / std[ch] + be;
            }
        }
    }
    Ok(y)
}

pub fn batch_norm_inference<T: Real>(x: &Tensor<T>, st: &BatchNormState<T>, p: BatchNormParams) -> Result<Tensor<T>> {
    let mean = st.running_mean.data();
    let std: Vec<T> = mean.iter().zip(st.running_var.data()).map(|(&m, &v)| inference_std(m, v, p.eps)).collect();
    normalize(x, st, mean, &std)
}

/// Gradients of [`batch_norm_inference`] for the input, γ and β.
pub fn batch_norm_inference_backward<T: Real>(
    x: &Tensor<T>,
    st: &BatchNormState<T>,
    gy: &Tensor<T>,
    p: BatchNormParams,
) -> Result<(Tensor<T>, Tensor<T>, Tensor<T>)> {
    let (n, c, s) = dims(x, st)?;
    same_shape("batch_norm_inference_backward", "output gradient", gy.shape(), x.shape())?;
    let mut gx = Tensor::zeros(x.shape());
    let (mut gg, mut gb) = (Tensor::zeros(&[c]), Tensor::zeros(&[c]));
    for ch in 0..c {
        let (m, v) = (st.running_mean.data()[ch], st.running_var.data()[ch]);
        let std = inference_std(m, v, p.eps);
        let scale = st.weight.data()[ch] / std;
        let (mut sg, mut sb) = (T::zero(), T::zero());
        for b in 0..n {
            let base = (b * c + ch) * s;
            for i in base..base + s {
                let g = gy.data()[i];
                gx.data_mut()[i] = g * scale;
                sg = sg + g * (x.data()[i] - m) / std;
                sb = sb + g;
            }
        }
        gg.data_mut()[ch] = sg;
        gb.data_mut()[ch] = sb;
    }
    Ok((gx, gg, gb))
}

/// What a training forward gives: the output, the batch statistics it used and the updated running
/// statistics `(1 − m)·running + m·batch`.
#[derive(Clone, Debug)]
pub struct BatchNormTrain<T> {
    pub y: Tensor<T>,
    pub stats: BatchStats<T>,
    pub running_mean: Tensor<T>,
    pub running_var: Tensor<T>,
}

/// Training forward: normalizes with the batch statistics.
pub fn batch_norm_train<T: Real>(
    x: &Tensor<T>,
    st: &BatchNormState<T>,
    p: BatchNormParams,
) -> Result<BatchNormTrain<T>> {
    let stats = batch_stats(x, st)?;
    let std: Vec<T> = stats.var.iter().map(|&v| (v + T::of(p.eps)).sqrt()).collect();
    let y = normalize(x, st, &stats.mean, &std)?;
    let m = T::of(p.momentum);
    let blend = |run: &Tensor<T>, batch: &[T]| {
        Tensor::from_vec(run.shape(), run.data().iter().zip(batch).map(|(&r, &b)| (T::one() - m) * r + m * b).collect())
    };
    let (running_mean, running_var) = (blend(&st.running_mean, &stats.mean), blend(&st.running_var, &stats.var));
    Ok(BatchNormTrain { y, stats, running_mean, running_var })
}

/// Mean and biased variance per channel over the batch, or over every rank's batch in a
/// data-parallel run (the official `sync_bn`).
fn batch_stats<T: Real>(x: &Tensor<T>, st: &BatchNormState<T>) -> Result<BatchStats<T>> {
    let (n, c, s) = dims(x, st)?;
    let count = T::of(collective::total(n * s) as f64);
    let values = |ch: usize| (0..n).flat_map(move |b| x.data()[(b * c + ch) * s..][..s].iter().copied());
    let mut mean: Vec<T> = (0..c).map(|ch| values(ch).sum::<T>()).collect();
    collective::sum_reals(&mut mean);
    mean.iter_mut().for_each(|m| *m = *m / count);
    let mut var: Vec<T> = (0..c).map(|ch| values(ch).map(|v| (v - mean[ch]) * (v - mean[ch])).sum::<T>()).collect();
    collective::sum_reals(&mut var);
    var.iter_mut().for_each(|v| *v = *v / count);
    Ok(BatchStats { mean, var, count })
}

/// Gradients of [`batch_norm_train`] for the input, γ and β, through the batch statistics.
pub fn batch_norm_train_backward<T: Real>(
    x: &Tensor<T>,
    st: &BatchNormState<T>,
    stats: &BatchStats<T>,
    gy: &Tensor<T>,
    p: BatchNormParams,
) -> Result<(Tensor<T>, Tensor<T>, Tensor<T>)> {
    let (n, c, s) = dims(x, st)?;
    same_shape("batch_norm_train_backward", "output gradient", gy.shape(), x.shape())?;
    let count = stats.count;
    let std: Vec<T> = stats.var.iter().map(|&v| (v + T::of(p.eps)).sqrt()).collect();
    let centred = |ch: usize, i: usize| x.data()[i] - stats.mean[ch];
    let idx = |ch: usize| (0..n).flat_map(move |b| (b * c + ch) * s..(b * c + ch + 1) * s);
    // This rank's Σg and Σg·x̂ are β's and γ's gradients (the run sums gradients over the ranks);
    // the input's gradient takes every rank's.
    let sum_g = (0..c).map(|ch| idx(ch).map(|i| gy.data()[i]).sum());
    let sum_gc = (0..c).map(|ch| idx(ch).map(|i| gy.data()[i] * centred(ch, i)).sum());
    let local: Vec<T> = sum_g.chain(sum_gc).collect();
    let mut global = local.clone();
    collective::sum_reals(&mut global);
    let mut gx = Tensor::zeros(x.shape());
    for ch in 0..c {
        let (sum_g, sum_gx) = (global[ch], global[c + ch] / std[ch]);
        let scale = st.weight.data()[ch] / std[ch];
        for i in idx(ch) {
            let xhat = centred(ch, i) / std[ch];
            gx.data_mut()[i] = scale * (gy.data()[i] - sum_g / count - xhat * sum_gx / count);
        }
    }
    let gg = Tensor::from_vec(&[c], (0..c).map(|ch| local[c + ch] / std[ch]).collect());
    Ok((gx, gg, Tensor::from_vec(&[c], local[..c].to_vec())))
}
