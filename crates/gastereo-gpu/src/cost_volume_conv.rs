//! The convolution of a concatenation cost volume that is never built whole (as
//! `gastereo_cpu::cost_volume_conv`): GA-Net's first 3D convolution by kernel columns, any other
//! from the volume's chunks as the convolution needs them.

use crate::cost_volume::cost_volume_slice;
use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{shapes, ConvParams, Result};

shader!("cost_volume_conv");

const WG: usize = 64;

/// `conv(cost_volume(left, right, planes), w)` without the cost volume ever existing whole. GA-Net's
/// first 3D convolution (3×3×3, stride 1, padding 1) runs by kernel columns (`conv3x3x3`); any
/// other builds each chunk of input channels the convolution sums over when it is needed (the
/// 64-channel volume is 2.6 GiB at 1296×1152, more than one buffer).
pub fn conv_of_cost_volume(
    gpu: &Gpu,
    (left, right): (&GpuTensor, &GpuTensor),
    planes: usize,
    w: &GpuTensor,
    p: ConvParams,
) -> Result<GpuTensor> {
    let [n, c, h, wd] = shapes::cost_volume(left.shape(), right.shape())?;
    let t = crate::conv::conv_taps(&[n, 2 * c, planes, h, wd], w, p)?;
    if w.shape()[2..] == [3, 3, 3] && p == ConvParams::conv3d(1, 1) {
        return conv3x3x3(gpu, (left, right), planes, w);
    }
    let make = |sample: usize, chunk: (usize, usize)| cost_volume_slice(gpu, (left, right), planes, sample, chunk);
    crate::conv::to_small_from(
        gpu,
        &t,
        crate::conv::Big::Produced(&make),
        w,
        crate::conv::ForwardVariant::for_adapter(gpu),
    )
}

/// The 3×3×3 convolution (stride 1, padding 1) of the volume as in `gastereo_cpu::cost_volume_conv`:
/// a 2D convolution (3 × 1 along H) of each view per kernel column, then each output the sum of
/// 18 masked, shifted rows of them. GA-Net-1 at 1000×300: 26 GFLOP become 0.3.
fn conv3x3x3(gpu: &Gpu, (left, right): (&GpuTensor, &GpuTensor), planes: usize, w: &GpuTensor) -> Result<GpuTensor> {
    let [n, c, h, wd] = shapes::cost_volume(left.shape(), right.shape())?;
    let o = w.shape()[0];
    let columns = ConvParams { stride: [1, 1, 1], padding: [0, 1, 0] };
    let mut views = Vec::new();
    for (half, x) in [left, right].into_iter().enumerate() {
        let cw = gpu.empty(&[9 * o, c, 3, 1])?;
        let (from, to) = (2 * c * 27, 27 * c);
        let per = gpu.units_per_window(from, "cost volume convolution weight")?;
        for (o0, len) in pieces(o, per) {
            let (ww, bw) = w.window(gpu, o0 * from, len * from)?;
            let (wc, bc) = cw.window(gpu, o0 * to, len * to)?;
            let params = [len, c, half, 0, 0, 0].map(|v| v as u32).into_iter().chain([bc, bw]).collect::<Vec<_>>();
            let kernel = Kernel { shader: &SHADER, entry: "column_weights" };
            gpu.dispatch(kernel, &params, &[ww, wc], grid((len * to).div_ceil(WG)));
        }
        views.push(crate::conv::conv(gpu, x, &cw, columns)?);
    }
    let out = gpu.empty(&[n, o, planes, h, wd])?;
    let (slab, rows) = (planes * h * wd, 9 * h * wd);
    let what = "cost volume convolution";
    let per = gpu.units_per_window(slab, what)?.min(gpu.units_per_window(rows, what)?);
    for b in 0..n {
        for (o0, len) in pieces(o, per) {
            let (wo, bo) = out.window(gpu, (b * o + o0) * slab, len * slab)?;
            let (wl, bl) = views[0].window(gpu, (b * o + o0) * rows, len * rows)?;
            let (wr, br) = views[1].window(gpu, (b * o + o0) * rows, len * rows)?;
            let params =
                [len, c, 0, planes, h, wd].map(|v| v as u32).into_iter().chain([bo, bl, br]).collect::<Vec<_>>();
            let kernel = Kernel { shader: &SHADER, entry: "column_sum" };
            gpu.dispatch(kernel, &params, &[wl, wr, wo], grid((len * slab).div_ceil(WG)));
        }
    }
    Ok(out)
}
