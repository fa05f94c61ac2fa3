//! `C = A·B` for row-major A (M, K) and B (K, N): no op of the models, the compute ceiling of
//! `gastereo bench`, whose GPU kernel is checked against this.

use gastereo_core::{shapes, Real, Result, Tensor};

pub fn matmul<T: Real>(a: &Tensor<T>, b: &Tensor<T>) -> Result<Tensor<T>> {
    let [m, k, n] = shapes::matmul(a.shape(), b.shape())?;
    let mut c = Tensor::zeros(&[m, n]);
    for i in 0..m {
        for kk in 0..k {
            let v = a.data()[i * k + kk];
            for j in 0..n {
                let at = &mut c.data_mut()[i * n + j];
                *at = *at + v * b.data()[kk * n + j];
            }
        }
    }
    Ok(c)
}
