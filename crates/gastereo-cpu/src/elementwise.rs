//! ReLU, multiplication by a constant, elementwise addition and concatenation along channels, as
//! `gastereo-ref/src/elementwise.rs`.

use gastereo_core::shapes::same_shape;
use gastereo_core::{Error, Result, Tensor};
use rayon::prelude::*;

const CHUNK: usize = 1 << 16;

fn zip_map(a: &Tensor, b: &Tensor, f: impl Fn(f32, f32) -> f32 + Sync) -> Tensor {
    let mut y = Tensor::zeros(a.shape());
    y.data_mut().par_chunks_mut(CHUNK).zip(a.data().par_chunks(CHUNK).zip(b.data().par_chunks(CHUNK))).for_each(
        |(y, (a, b))| {
            for ((y, &a), &b) in y.iter_mut().zip(a).zip(b) {
                *y = f(a, b);
            }
        },
    );
    y
}

pub fn relu(x: &Tensor) -> Tensor {
    let mut y = x.clone();
    y.data_mut().par_chunks_mut(CHUNK).for_each(|c| c.iter_mut().for_each(|v| *v = v.max(0.0)));
    y
}

/// The gradient passes where the input is positive.
pub fn relu_backward(x: &Tensor, gy: &Tensor) -> Result<Tensor> {
    same_shape("relu_backward", "output gradient", gy.shape(), x.shape())?;
    Ok(zip_map(x, gy, |v, g| if v > 0.0 { g } else { 0.0 }))
}

/// `factor · x` (the factor rounded to f32, as the reference's f32 run does).
pub fn scale(x: &Tensor, factor: f64) -> Tensor {
    let f = factor as f32;
    let mut y = x.clone();
    y.data_mut().par_chunks_mut(CHUNK).for_each(|c| c.iter_mut().for_each(|v| *v *= f));
    y
}

pub fn add(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    same_shape("add", "operands", a.shape(), b.shape())?;
    Ok(zip_map(a, b, |a, b| a + b))
}

/// `a += b` (then the ReLU, with `relu`) in place: for an addition at its operand's last use.
pub fn add_in_place(a: &mut Tensor, b: &Tensor, relu: bool) -> Result<()> {
    same_shape("add", "operands", a.shape(), b.shape())?;
    let (ad, bd) = (a.data_mut(), b.data());
    ad.par_chunks_mut(CHUNK).zip(bd.par_chunks(CHUNK)).for_each(|(a, b)| {
        if relu {
            a.iter_mut().zip(b).for_each(|(a, &b)| *a = (*a + b).max(0.0));
        } else {
            a.iter_mut().zip(b).for_each(|(a, &b)| *a += b);
        }
    });
    Ok(())
}

/// `relu(a + b)` in one pass.
pub fn add_relu(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    same_shape("add", "operands", a.shape(), b.shape())?;
    Ok(zip_map(a, b, |a, b| (a + b).max(0.0)))
}

/// `torch.cat(parts, dim=1)`.
pub fn concat(parts: &[&Tensor]) -> Result<Tensor> {
    let shape = gastereo_core::shapes::concat(&parts.iter().map(|p| p.shape()).collect::<Vec<_>>())?;
    let inner: usize = shape[2..].iter().product();
    let mut y = Tensor::zeros(&shape);
    let per_sample = shape[1] * inner;
    y.data_mut().par_chunks_mut(per_sample.max(1)).enumerate().for_each(|(b, dst)| {
        let mut at = 0;
        for p in parts {
            let len = p.dim(1) * inner;
            dst[at..at + len].copy_from_slice(&p.data()[b * len..][..len]);
            at += len;
        }
    });
    Ok(y)
}

/// Splits the gradient of [`concat()`] back into one gradient per part, given their channel counts.
pub fn concat_backward(gy: &Tensor, channels: &[usize]) -> Result<Vec<Tensor>> {
    if channels.iter().sum::<usize>() != gy.dim(1) {
        return Err(Error::shape("concat_backward", format!("channels {channels:?} do not sum to {:?}", gy.shape())));
    }
    let inner: usize = gy.shape()[2..].iter().product();
    let mut offset = 0;
    let mut out = Vec::new();
    for &c in channels {
        let mut shape = gy.shape().to_vec();
        shape[1] = c;
        let mut part = Tensor::zeros(&shape);
        part.data_mut().par_chunks_mut((c * inner).max(1)).enumerate().for_each(|(b, dst)| {
            dst.copy_from_slice(&gy.data()[(b * gy.dim(1) + offset) * inner..][..c * inner]);
        });
        out.push(part);
        offset += c;
    }
    Ok(out)
}
