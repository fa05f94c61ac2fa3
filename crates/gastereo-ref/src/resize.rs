//! Bilinear (NCHW) and trilinear (NCDHW) resizing to an explicit output size, as
//! `F.interpolate(mode=…linear, align_corners=False, size=…)`.
//!
//! Per axis, with `scale = in / out`: `src = max(0, (dst + 0.5)·scale − 0.5)`, `i0 = floor(src)`,
//! `i1 = min(i0 + 1, in − 1)`, `λ = src − i0` (0 where `i1 = i0`, past the last position: PyTorch
//! weighs that one value (1 − λ) + λ, which rounds differently from one output to the next, and
//! the outputs there would not be exact copies of it); the 3D weights are the product of the axes'.

use gastereo_core::{shapes, Real, Result, Tensor};

/// Source taps (i0, i1, λ) of every output position along one axis. Like PyTorch, the scale and
/// the source coordinate are computed in the tensor's precision (float32 for float32 tensors).
pub fn axis_taps<T: Real>(input: usize, output: usize) -> Vec<(usize, usize, T)> {
    let scale = T::of(input as f64) / T::of(output as f64);
    let half = T::of(0.5);
    (0..output)
        .map(|dst| {
            let src = ((T::of(dst as f64) + half) * scale - half).max(T::zero());
            let i0 = src.floor().to_usize().unwrap().min(input - 1);
            let i1 = (i0 + 1).min(input - 1);
            (i0, i1, if i1 == i0 { T::zero() } else { src - T::of(i0 as f64) })
        })
        .collect()
}

/// Calls `f(output index, input index, weight)` for the 8 taps of every output position of one
/// slab: the product of the axes' taps.
fn for_each_tap<T: Real>(input: [usize; 3], out: [usize; 3], mut f: impl FnMut(usize, usize, T)) {
    let t: Vec<Vec<(usize, usize, T)>> = (0..3).map(|a| axis_taps(input[a], out[a])).collect();
    let one = T::one();
    for (od, &(d0, d1, ld)) in t[0].iter().enumerate() {
        for (oh, &(h0, h1, lh)) in t[1].iter().enumerate() {
            for (ow, &(w0, w1, lw)) in t[2].iter().enumerate() {
                let o = (od * out[1] + oh) * out[2] + ow;
                for (d, fd) in [(d0, one - ld), (d1, ld)] {
                    for (h, fh) in [(h0, one - lh), (h1, lh)] {
                        for (x, fw) in [(w0, one - lw), (w1, lw)] {
                            f(o, (d * input[1] + h) * input[2] + x, fd * fh * fw);
                        }
                    }
                }
            }
        }
    }
}

pub fn resize<T: Real>(x: &Tensor<T>, size: &[usize]) -> Result<Tensor<T>> {
    let (slabs, input, out) = shapes::resize(x.shape(), size)?;
    let (si, so) = (input.iter().product::<usize>(), out.iter().product::<usize>());
    let mut shape = x.shape()[..2].to_vec();
    shape.extend_from_slice(size);
    let mut y = Tensor::zeros(&shape);
    for nc in 0..slabs {
        let (src, dst) = (&x.data()[nc * si..][..si], &mut y.data_mut()[nc * so..][..so]);
        for_each_tap(input, out, |o, i, f: T| dst[o] = dst[o] + f * src[i]);
    }
    Ok(y)
}

/// Gradient of [`resize`] for its input: each output gradient flows back along its taps.
pub fn resize_backward<T: Real>(x_shape: &[usize], gy: &Tensor<T>) -> Result<Tensor<T>> {
    let (slabs, input, out) = shapes::resize(x_shape, &gy.shape()[2..])?;
    let (si, so) = (input.iter().product::<usize>(), out.iter().product::<usize>());
    let mut gx = Tensor::zeros(x_shape);
    for nc in 0..slabs {
        let (src, dst) = (&gy.data()[nc * so..][..so], &mut gx.data_mut()[nc * si..][..si]);
        for_each_tap(input, out, |o, i, f: T| dst[i] = dst[i] + f * src[o]);
    }
    Ok(gx)
}
