//! ReLU, multiplication by a constant, elementwise addition and concatenation along channels.

use gastereo_core::shapes::same_shape;
use gastereo_core::{Error, Real, Result, Tensor};

pub fn relu<T: Real>(x: &Tensor<T>) -> Tensor<T> {
    x.map(|v| if v > T::zero() { v } else { T::zero() })
}

/// PyTorch's rule: the gradient passes where the input is positive.
pub fn relu_backward<T: Real>(x: &Tensor<T>, gy: &Tensor<T>) -> Result<Tensor<T>> {
    same_shape("relu_backward", "output gradient", gy.shape(), x.shape())?;
    let data = x.data().iter().zip(gy.data()).map(|(&v, &g)| if v > T::zero() { g } else { T::zero() }).collect();
    Ok(Tensor::from_vec(x.shape(), data))
}

/// `factor · x`; also its own gradient.
pub fn scale<T: Real>(x: &Tensor<T>, factor: f64) -> Tensor<T> {
    let f = T::of(factor);
    x.map(|v| v * f)
}

pub fn add<T: Real>(a: &Tensor<T>, b: &Tensor<T>) -> Result<Tensor<T>> {
    same_shape("add", "operands", a.shape(), b.shape())?;
    let mut y = a.clone();
    y.add_assign(b);
    Ok(y)
}

/// `torch.cat(parts, dim=1)`.
pub fn concat<T: Real>(parts: &[&Tensor<T>]) -> Result<Tensor<T>> {
    let shape = gastereo_core::shapes::concat(&parts.iter().map(|p| p.shape()).collect::<Vec<_>>())?;
    let (n, inner): (usize, usize) = (shape[0], shape[2..].iter().product());
    let mut data = Vec::with_capacity(shape.iter().product());
    for b in 0..n {
        for p in parts {
            let len = p.dim(1) * inner;
            data.extend_from_slice(&p.data()[b * len..][..len]);
        }
    }
    Ok(Tensor::from_vec(&shape, data))
}

/// Splits the gradient of [`concat()`] back into one gradient per part, given their channel counts.
pub fn concat_backward<T: Real>(gy: &Tensor<T>, channels: &[usize]) -> Result<Vec<Tensor<T>>> {
    if channels.iter().sum::<usize>() != gy.dim(1) {
        return Err(Error::shape("concat_backward", format!("channels {channels:?} do not sum to {:?}", gy.shape())));
    }
    let (n, inner): (usize, usize) = (gy.dim(0), gy.shape()[2..].iter().product());
    let mut offset = 0;
    let mut out = Vec::new();
    for &c in channels {
        let mut shape = gy.shape().to_vec();
        shape[1] = c;
        let mut data = Vec::with_capacity(n * c * inner);
        for b in 0..n {
            data.extend_from_slice(&gy.data()[(b * gy.dim(1) + offset) * inner..][..c * inner]);
        }
        out.push(Tensor::from_vec(&shape, data));
        offset += c;
    }
    Ok(out)
}
