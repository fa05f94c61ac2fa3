//! Bilinear / trilinear resizing as `F.interpolate(…, align_corners=False, size=…)`, as
//! `gastereo-ref/src/resize.rs`. The weights are a product over axes, so both directions run one
//! axis at a time (W, then H, then D; the backward in reverse): each pass is a row gather or a
//! weighted sum of whole rows or planes, which vectorizes. One task per output plane or row, one
//! writer per element.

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
            let i1 = (i0 + 1).min(input - 1);
            (i0, i1, if i1 == i0 { 0.0 } else { src - i0 as f32 })
        })
        .collect()
}

/// The linear map of one axis from `input` to `output` positions as, per output position, its
/// (source, weight) pairs: the forward taps, or (`transposed`) for the backward, per input
/// position the outputs that read it.
fn axis_map(input: usize, output: usize, transposed: bool) -> AxisMap {
    let taps = axis_taps(input, output);
    if !transposed {
        return taps.into_iter().map(|(i0, i1, l)| vec![(i0, 1.0 - l), (i1, l)]).collect();
    }
    let mut inv = vec![Vec::new(); input];
    for (o, (i0, i1, l)) in taps.into_iter().enumerate() {
        inv[i0].push((o, 1.0 - l));
        inv[i1].push((o, l));
    }
    inv
}

/// Applies `map` (positions of the new axis → (old position, weight)) along axis `axis` (0 D,
/// 1 H, 2 W) of `slabs` slabs of `dims`; returns the new data and dims.
fn along(
    src: &[f32],
    slabs: usize,
    dims: [usize; 3],
    axis: usize,
    map: &[Vec<(usize, f32)>],
) -> (Vec<f32>, [usize; 3]) {
    let mut out_dims = dims;
    out_dims[axis] = map.len();
    let [d, h, w] = dims;
    let [od, oh, ow] = out_dims;
    let mut out = vec![0.0f32; slabs * od * oh * ow];
    match axis {
        // W: gather along every row.
        2 => out.par_chunks_mut(ow).enumerate().for_each(|(r, row)| {
            let s = &src[r * w..][..w];
            for (v, taps) in row.iter_mut().zip(map) {
                *v = taps.iter().map(|&(i, f)| f * s[i]).sum();
            }
        }),
        // H: weighted sums of rows, one output row per task.
        1 => out.par_chunks_mut(ow).enumerate().for_each(|(r, row)| {
            let (plane, y) = (r / oh, r % oh);
            for &(i, f) in &map[y] {
                let s = &src[(plane * h + i) * w..][..w];
                row.iter_mut().zip(s).for_each(|(v, &x)| *v += f * x);
            }
        }),
        // D: weighted sums of planes, one output plane per task.
        _ => out.par_chunks_mut(oh * ow).enumerate().for_each(|(p, plane)| {
            let (slab, z) = (p / od, p % od);
            for &(i, f) in &map[z] {
                let s = &src[(slab * d + i) * h * w..][..h * w];
                plane.iter_mut().zip(s).for_each(|(v, &x)| *v += f * x);
            }
        }),
    }
    (out, out_dims)
}

/// Runs [`along`] for the axes in `order` whose length changes; `map(axis)` gives the new length
/// and the map. An axis of unchanged length is the identity (λ = 0) and is skipped.
fn passes(
    src: &[f32],
    slabs: usize,
    dims: [usize; 3],
    order: impl IntoIterator<Item = usize>,
    map: impl Fn(usize) -> (usize, AxisMap),
) -> Vec<f32> {
    let (mut data, mut dims): (Option<Vec<f32>>, [usize; 3]) = (None, dims);
    for axis in order {
        let (len, m) = map(axis);
        if len != dims[axis] {
            let (next, d) = along(data.as_deref().unwrap_or(src), slabs, dims, axis, &m);
            (data, dims) = (Some(next), d);
        }
    }
    data.unwrap_or_else(|| src.to_vec())
}

/// Per position of a resized axis, its (source position, weight) pairs.
pub type AxisMap = Vec<Vec<(usize, f32)>>;

/// The trilinear resize of `x` (N, C, D, H, W) to `size` but for the D axis: the volume resized
/// in H and W only, and the map that gives each output plane from its planes (pairs of (plane,
/// weight)), for an op that reads the planes it needs without the volume being built.
pub fn resize_but_depth(x: &Tensor, size: &[usize]) -> Result<(Tensor, AxisMap)> {
    let (slabs, input, out) = shapes::resize(x.shape(), size)?;
    let flat = [input[0], out[1], out[2]];
    let data = passes(x.data(), slabs, input, [2, 1], |a| (flat[a], axis_map(input[a], out[a], false)));
    let mut shape = x.shape()[..3].to_vec();
    shape.extend_from_slice(&size[1..]);
    Ok((Tensor::from_vec(&shape, data), axis_map(input[0], out[0], false)))
}

pub fn resize(x: &Tensor, size: &[usize]) -> Result<Tensor> {
    let (slabs, input, out) = shapes::resize(x.shape(), size)?;
    let data = passes(x.data(), slabs, input, [2, 1, 0], |a| (out[a], axis_map(input[a], out[a], false)));
    let mut shape = x.shape()[..2].to_vec();
    shape.extend_from_slice(size);
    Ok(Tensor::from_vec(&shape, data))
}

/// Gradient of [`resize`] for its input: the transposed passes in reverse order.
pub fn resize_backward(x_shape: &[usize], gy: &Tensor) -> Result<Tensor> {
    let (slabs, input, out) = shapes::resize(x_shape, &gy.shape()[2..])?;
    let data = passes(gy.data(), slabs, out, [0, 1, 2], |a| (input[a], axis_map(input[a], out[a], true)));
    Ok(Tensor::from_vec(x_shape, data))
}
