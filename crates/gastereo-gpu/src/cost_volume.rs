//! The concatenation cost volume of `GetCostVolume` (see `gastereo_ref::cost_volume`), per sample,
//! half (left, right) and chunk of channels.

use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{shapes, Error, Result};

shader!("cost_volume");

const WG: usize = 64;

/// Calls `f(sample, half, chunk, feature range, cost range)` for every dispatch.
fn for_each_chunk(
    gpu: &Gpu,
    [n, c, h, w]: [usize; 4],
    planes: usize,
    mut f: impl FnMut(usize, (usize, usize), (usize, usize), (usize, usize)) -> Result<()>,
) -> Result<()> {
    let (hw, slab) = (h * w, planes * h * w);
    let per = gpu.units_per_window(slab, "cost_volume")?.min(gpu.units_per_window(hw, "cost_volume features")?);
    for b in 0..n {
        for half in 0..2 {
            for (c0, len) in pieces(c, per) {
                let feat = ((b * c + c0) * hw, len * hw);
                let cost = (((b * 2 + half) * c + c0) * slab, len * slab);
                f(half, (c0, len), feat, cost)?;
            }
        }
    }
    Ok(())
}

pub fn cost_volume(gpu: &Gpu, left: &GpuTensor, right: &GpuTensor, planes: usize) -> Result<GpuTensor> {
    let d4 = shapes::cost_volume(left.shape(), right.shape())?;
    let [n, c, h, w] = d4;
    let cost = gpu.empty(&[n, 2 * c, planes, h, w])?;
    for_each_chunk(gpu, d4, planes, |half, (_, len), feat, range| {
        let src = if half == 0 { left } else { right };
        let (wf, bf) = src.window(gpu, feat.0, feat.1)?;
        let (wc, bc) = cost.window(gpu, range.0, range.1)?;
        let p = [len, half, planes, h, w].map(|v| v as u32);
        let mut params = p.to_vec();
        params.extend([bf, bc]);
        gpu.dispatch(
            Kernel { shader: &SHADER, entry: "cost_volume_forward" },
            &params,
            &[wf, wc],
            grid(range.1.div_ceil(WG)),
        );
        Ok(())
    })?;
    Ok(cost)
}

/// Gradients of [`cost_volume`] for the left and the right features.
pub fn cost_volume_backward(gpu: &Gpu, feature_shape: &[usize], gy: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
    let d4 = shapes::cost_volume(feature_shape, feature_shape)?;
    let [n, c, h, w] = d4;
    let planes = gy.shape().get(2).copied().unwrap_or(0);
    if gy.shape() != [n, 2 * c, planes, h, w] {
        return Err(Error::shape(
            "cost_volume_backward",
            format!("gradient {:?} for features {feature_shape:?}", gy.shape()),
        ));
    }
    let (gl, gr) = (gpu.empty(feature_shape)?, gpu.empty(feature_shape)?);
    for_each_chunk(gpu, d4, planes, |half, (_, len), feat, range| {
        let dst = if half == 0 { &gl } else { &gr };
        let (wc, bc) = gy.window(gpu, range.0, range.1)?;
        let (wf, bf) = dst.window(gpu, feat.0, feat.1)?;
        let p = [len, half, planes, h, w].map(|v| v as u32);
        let mut params = p.to_vec();
        params.extend([bf, bc]);
        gpu.dispatch(
            Kernel { shader: &SHADER, entry: "cost_volume_backward" },
            &params,
            &[wc, wf],
            grid(feat.1.div_ceil(WG)),
        );
        Ok(())
    })?;
    Ok((gl, gr))
}

/// Channels `c0..c0 + len` (of the 2C) of sample `n` of the cost volume, as (len, planes, H, W).
pub fn cost_volume_slice(
    gpu: &Gpu,
    (left, right): (&GpuTensor, &GpuTensor),
    planes: usize,
    n: usize,
    (c0, len): (usize, usize),
) -> Result<GpuTensor> {
    let [_, c, h, w] = shapes::cost_volume(left.shape(), right.shape())?;
    let (hw, slab) = (h * w, planes * h * w);
    let out = gpu.empty(&[len, planes, h, w])?;
    for (half, lo, hi) in [(0, c0, (c0 + len).min(c)), (1, c0.max(c), c0 + len)] {
        if lo >= hi {
            continue;
        }
        let src = if half == 0 { left } else { right };
        let (wf, bf) = src.window(gpu, (n * c + lo - half * c) * hw, (hi - lo) * hw)?;
        let (wc, bc) = out.window(gpu, (lo - c0) * slab, (hi - lo) * slab)?;
        let mut params = [hi - lo, half, planes, h, w].map(|v| v as u32).to_vec();
        params.extend([bf, bc]);
        let kernel = Kernel { shader: &SHADER, entry: "cost_volume_forward" };
        gpu.dispatch(kernel, &params, &[wf, wc], grid(((hi - lo) * slab).div_ceil(WG)));
    }
    Ok(out)
}
