//! `BatchNorm2d` / `BatchNorm3d` (affine) with the official `sync_bn` semantics, as
//! `gastereo-ref/src/batch_norm.rs`. Per-channel sums run in f64 in sample order, one channel per
//! task, so they do not depend on the number of threads.

use gastereo_core::shapes::same_shape;
use gastereo_core::{collective, BatchNormParams, Result, Tensor};
use rayon::prelude::*;

/// The parameters and running statistics of one batch-norm layer.
pub struct BatchNormTensors<'a> {
    pub weight: &'a Tensor,
    pub bias: &'a Tensor,
    pub running_mean: &'a Tensor,
    pub running_var: &'a Tensor,
}

/// (N, C, spatial).
type Dims = (usize, usize, usize);

fn dims(x: &Tensor, bn: &BatchNormTensors) -> Result<Dims> {
    gastereo_core::shapes::batch_norm(
        x.shape(),
        &[
            ("weight", bn.weight.shape()),
            ("bias", bn.bias.shape()),
            ("running_mean", bn.running_mean.shape()),
            ("running_var", bn.running_var.shape()),
        ],
    )
}

/// The official inference σ: `sqrt((var + mean²) − mean² + eps)`, in f32 like the reference.
pub(crate) fn inference_std(mean: f32, var: f32, eps: f64) -> f32 {
    let exs = var + mean * mean;
    (exs - mean * mean + eps as f32).sqrt()
}

/// `out[i] = f(channel, x[i], gy[i])` over (N, C, S) slabs, in parallel.
fn map_slabs(x: &Tensor, gy: &Tensor, (_, c, s): Dims, f: impl Fn(usize, f32, f32) -> f32 + Sync) -> Tensor {
    let mut y = Tensor::zeros(x.shape());
    let s = s.max(1);
    y.data_mut().par_chunks_mut(s).zip(x.data().par_chunks(s).zip(gy.data().par_chunks(s))).enumerate().for_each(
        |(bc, (y, (x, g)))| {
            for ((y, &x), &g) in y.iter_mut().zip(x).zip(g) {
                *y = f(bc % c, x, g);
            }
        },
    );
    y
}

/// Per channel, `[Σ f(x, gy)[0], Σ f(x, gy)[1]]` over samples and positions, in f64.
fn channel_sums(
    x: &Tensor,
    gy: &Tensor,
    (n, c, s): Dims,
    f: impl Fn(usize, f32, f32) -> [f64; 2] + Sync,
) -> Vec<[f64; 2]> {
    (0..c)
        .into_par_iter()
        .map(|ch| {
            let mut acc = [0.0f64; 2];
            for b in 0..n {
                let at = (b * c + ch) * s;
                for (&x, &g) in x.data()[at..at + s].iter().zip(&gy.data()[at..at + s]) {
                    let [u, v] = f(ch, x, g);
                    acc[0] += u;
                    acc[1] += v;
                }
            }
            acc
        })
        .collect()
}

/// `y = γ (x − μ) / σ + β` per channel.
fn normalize(x: &Tensor, d: Dims, bn: &BatchNormTensors, mean: &[f32], std: &[f32]) -> Tensor {
    let (g, b) = (bn.weight.data(), bn.bias.data());
    map_slabs(x, x, d, |ch, x, _| g[ch] * (x - mean[ch]) / std[ch] + b[ch])
}

/// σ per channel from the running statistics.
fn inference_stds(bn: &BatchNormTensors, p: BatchNormParams) -> Vec<f32> {
    bn.running_mean.data().iter().zip(bn.running_var.data()).map(|(&m, &v)| inference_std(m, v, p.eps)).collect()
}

pub fn batch_norm_inference(x: &Tensor, bn: &BatchNormTensors, p: BatchNormParams) -> Result<Tensor> {
    let d = dims(x, bn)?;
    Ok(normalize(x, d, bn, bn.running_mean.data(), &inference_stds(bn, p)))
}

/// Gradients of [`batch_norm_inference`] for the input, γ and β.
pub fn batch_norm_inference_backward(
    x: &Tensor,
    bn: &BatchNormTensors,
    gy: &Tensor,
    p: BatchNormParams,
) -> Result<(Tensor, Tensor, Tensor)> {
    let d = dims(x, bn)?;
    same_shape("batch_norm_inference_backward", "output gradient", gy.shape(), x.shape())?;
    let (mean, std) = (bn.running_mean.data(), inference_stds(bn, p));
    let gamma = bn.weight.data();
    let gx = map_slabs(x, gy, d, |ch, _, g| g * (gamma[ch] / std[ch]));
    let sums = channel_sums(x, gy, d, |ch, x, g| [(g * (x - mean[ch]) / std[ch]) as f64, g as f64]);
    Ok((gx, column(&sums, 0), column(&sums, 1)))
}

fn column(sums: &[[f64; 2]], k: usize) -> Tensor {
    Tensor::from_vec(&[sums.len()], sums.iter().map(|s| s[k] as f32).collect())
}

/// Mean and biased variance per channel (two passes, in f64), and the elements per channel they
/// are over: the batch's, or every rank's in a data-parallel run (the official `sync_bn`; the
/// sums in the sequence `gastereo-ref/src/batch_norm.rs` gives).
fn batch_stats(x: &Tensor, d: Dims) -> (Vec<f32>, Vec<f32>, f64) {
    let count = collective::total(d.0 * d.2) as f64;
    let mut mean: Vec<f64> = channel_sums(x, x, d, |_, x, _| [x as f64, 0.0]).iter().map(|s| s[0]).collect();
    collective::sum(&mut mean);
    mean.iter_mut().for_each(|m| *m /= count);
    let mut var: Vec<f64> =
        channel_sums(x, x, d, |ch, x, _| [(x as f64 - mean[ch]).powi(2), 0.0]).iter().map(|s| s[0]).collect();
    collective::sum(&mut var);
    (mean.iter().map(|&m| m as f32).collect(), var.iter().map(|v| (v / count) as f32).collect(), count)
}

/// Training forward: the output, normalized with the batch statistics, and the running mean and
/// variance updated with the biased variance and momentum.
pub fn batch_norm_train(x: &Tensor, bn: &BatchNormTensors, p: BatchNormParams) -> Result<(Tensor, Tensor, Tensor)> {
    let d = dims(x, bn)?;
    let (mean, var, _) = batch_stats(x, d);
    let std: Vec<f32> = var.iter().map(|&v| (v + p.eps as f32).sqrt()).collect();
    let y = normalize(x, d, bn, &mean, &std);
    let m = p.momentum as f32;
    let blend = |run: &Tensor, batch: &[f32]| {
        Tensor::from_vec(run.shape(), run.data().iter().zip(batch).map(|(&r, &b)| (1.0 - m) * r + m * b).collect())
    };
    Ok((y, blend(bn.running_mean, &mean), blend(bn.running_var, &var)))
}

/// Gradients of [`batch_norm_train`] for the input, γ and β, through the batch statistics.
pub fn batch_norm_train_backward(
    x: &Tensor,
    bn: &BatchNormTensors,
    gy: &Tensor,
    p: BatchNormParams,
) -> Result<(Tensor, Tensor, Tensor)> {
    let d = dims(x, bn)?;
    same_shape("batch_norm_train_backward", "output gradient", gy.shape(), x.shape())?;
    let (mean, var, count) = batch_stats(x, d);
    let std: Vec<f32> = var.iter().map(|&v| (v + p.eps as f32).sqrt()).collect();
    // Σg and Σg·(x − μ): this rank's are β's and γ's gradients (the run sums gradients over the
    // ranks); the input's gradient takes every rank's.
    let sums = channel_sums(x, gy, d, |ch, x, g| [g as f64, g as f64 * (x - mean[ch]) as f64]);
    let mut global: Vec<f64> = sums.iter().map(|s| s[0]).chain(sums.iter().map(|s| s[1])).collect();
    collective::sum(&mut global);
    let c = d.1;
    let sum_gx: Vec<f32> = (0..c).map(|ch| (global[c + ch] / std[ch] as f64) as f32).collect();
    let (count, gamma) = (count as f32, bn.weight.data());
    let gx = map_slabs(x, gy, d, |ch, x, g| {
        let xhat = (x - mean[ch]) / std[ch];
        gamma[ch] / std[ch] * (g - global[ch] as f32 / count - xhat * sum_gx[ch] / count)
    });
    let gg = Tensor::from_vec(&[c], sums.iter().zip(&std).map(|(s, &sd)| (s[1] / sd as f64) as f32).collect());
    Ok((gx, gg, column(&sums, 0)))
}
