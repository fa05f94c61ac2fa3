//! Bilinear / trilinear resizing as `F.interpolate(…, align_corners=False, size=…)`, as
//! `gastereo-ref/src/resize.rs`: the forward gathers 8 taps per output, the backward gathers, per
//! input position, the outputs whose taps reach it (no scatter, one writer per element).

use gastereo_core::{shapes, Result, Tensor};
use rayon::prelude::*;

/// Source taps (i0, i1, λ) of every output position along one axis, computed in f32 as PyTorch
/// does for float32 tensors (the same rule as the reference's `axis_taps`).
fn axis_taps(input: usize, output: usize) -> Vec<(usize, usize, f32)> {
    let scale = input as f32 / output as f32;
    (0..output)
        .map(|dst| {
            let src = ((dst as f32 + 0.5) * scale - 0.5).max(0.0);
            let i0 = (src.floor() as usize).min(input - 1);
            (i0, (i0 + 1).min(input - 1), src - i0 as f32)
        })
        .collect()
}

/// Per input position, the (output position, weight) pairs whose taps read it.
fn inverse_taps(input: usize, output: usize) -> Vec<Vec<(usize, f32)>> {
    let mut inv = vec![Vec::new(); input];
    for (o, (i0, i1, l)) in axis_taps(input, output).into_iter().enumerate() {
        inv[i0].push((o, 1.0 - l));
        inv[i1].push((o, l));
    }
    inv
}

pub fn resize(x: &Tensor, size: &[usize]) -> Result<Tensor> {
    let (_, input, out) = shapes::resize(x.shape(), size)?;
    let taps: Vec<_> = (0..3).map(|a| axis_taps(input[a], out[a])).collect();
    let mut shape = x.shape()[..2].to_vec();
    shape.extend_from_slice(size);
    let mut y = Tensor::zeros(&shape);
    let (si, plane_in, plane_out) = (input.iter().product::<usize>(), input[1] * input[2], out[1] * out[2]);
    y.data_mut().par_chunks_mut(plane_out).enumerate().for_each(|(t, dst)| {
        let (nc, od) = (t / out[0], t % out[0]);
        let src = &x.data()[nc * si..][..si];
        let (d0, d1, ld) = taps[0][od];
        for (oh, &(h0, h1, lh)) in taps[1].iter().enumerate() {
            let rows = [
                (d0, h0, (1.0 - ld) * (1.0 - lh)),
                (d0, h1, (1.0 - ld) * lh),
                (d1, h0, ld * (1.0 - lh)),
                (d1, h1, ld * lh),
            ];
            let row_out = &mut dst[oh * out[2]..][..out[2]];
            for (d, h, f) in rows {
                let row = &src[d * plane_in + h * input[2]..][..input[2]];
                for (v, &(w0, w1, lw)) in row_out.iter_mut().zip(&taps[2]) {
                    *v += f * ((1.0 - lw) * row[w0] + lw * row[w1]);
                }
            }
        }
    });
    Ok(y)
}

/// Gradient of [`resize`] for its input.
pub fn resize_backward(x_shape: &[usize], gy: &Tensor) -> Result<Tensor> {
    let (_, input, out) = shapes::resize(x_shape, &gy.shape()[2..])?;
    let inv: Vec<_> = (0..3).map(|a| inverse_taps(input[a], out[a])).collect();
    let (so, plane_in, plane_out) = (out.iter().product::<usize>(), input[1] * input[2], out[1] * out[2]);
    let mut gx = Tensor::zeros(x_shape);
    gx.data_mut().par_chunks_mut(plane_in).enumerate().for_each(|(t, dst)| {
        let (nc, id) = (t / input[0], t % input[0]);
        let src = &gy.data()[nc * so..][..so];
        for (ih, row_in) in dst.chunks_mut(input[2]).enumerate() {
            for &(od, fd) in &inv[0][id] {
                for &(oh, fh) in &inv[1][ih] {
                    let row = &src[od * plane_out + oh * out[2]..][..out[2]];
                    for (v, taps) in row_in.iter_mut().zip(&inv[2]) {
                        *v += fd * fh * taps.iter().map(|&(ow, fw)| fw * row[ow]).sum::<f32>();
                    }
                }
            }
        }
    });
    Ok(gx)
}
