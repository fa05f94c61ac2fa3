//! Bilinear / trilinear resizing, `align_corners=False` (see `gastereo_ref::resize`), per chunk of
//! (sample, channel) slabs, or per range of planes where one slab exceeds a binding (the
//! 193 × H × W disparity volume of GA-Net's heads).

use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{shapes, Error, Result};

shader!("resize");

const WG: usize = 64;

/// (i0, i1, λ) of output `o` along an axis, as the shader's `taps`.
fn taps(o: usize, insz: usize, outsz: usize) -> (usize, usize, f32) {
    let s = ((o as f32 + 0.5) * (insz as f32 / outsz as f32) - 0.5).max(0.0);
    let i0 = (s.floor() as usize).min(insz - 1);
    (i0, (i0 + 1).min(insz - 1), s - i0 as f32)
}

/// The outputs that read input `i` with a non-zero weight along an axis. The shader loops over a
/// wider range but reads only where the weight is non-zero, so these planes are all it touches.
fn reach(i: usize, insz: usize, outsz: usize) -> (usize, usize) {
    let reads = |o: usize| {
        let (i0, i1, l) = taps(o, insz, outsz);
        (i0 == i && l != 1.0) || (i1 == i && l != 0.0)
    };
    let centre = ((i as f32 + 0.5) * outsz as f32 / insz as f32) as usize;
    let (from, to) = (centre.saturating_sub(outsz / insz + 3), (centre + outsz / insz + 3).min(outsz - 1));
    let lo = (from..=to).find(|&o| reads(o)).unwrap_or(from);
    (lo, (from..=to).rev().find(|&o| reads(o)).unwrap_or(lo))
}

/// Source planes (first axis) that destination planes `p0..p1` read.
type Planes = fn(usize, usize, usize, usize) -> (usize, usize);

fn forward_planes(p0: usize, p1: usize, insz: usize, outsz: usize) -> (usize, usize) {
    (taps(p0, insz, outsz).0, taps(p1 - 1, insz, outsz).1 + 1)
}

fn backward_planes(p0: usize, p1: usize, insz: usize, outsz: usize) -> (usize, usize) {
    (reach(p0, insz, outsz).0, reach(p1 - 1, insz, outsz).1 + 1)
}

/// Runs `entry` from `src` to `dst`; `src_dims`/`dst_dims` are their 3-axis slab shapes.
#[allow(clippy::too_many_arguments)]
fn run(
    gpu: &Gpu,
    entry: &'static str,
    (src, src_dims): (&GpuTensor, [usize; 3]),
    (dst, dst_dims): (&GpuTensor, [usize; 3]),
    slabs: usize,
    (input, out): ([usize; 3], [usize; 3]),
    planes_of: Planes,
) -> Result<()> {
    let (src_plane, dst_plane) = (src_dims[1] * src_dims[2], dst_dims[1] * dst_dims[2]);
    let (src_slab, dst_slab) = (src_dims[0] * src_plane, dst_dims[0] * dst_plane);
    let max = gpu.max_window_elems();
    let dispatch = |(s0, len): (usize, usize), (p0, p1): (usize, usize), (q0, q1): (usize, usize)| -> Result<()> {
        let (ws, bs) =
            src.window(gpu, s0 * src_slab + q0 * src_plane, ((len - 1) * src_dims[0] + q1 - q0) * src_plane)?;
        let (wd, bd) =
            dst.window(gpu, s0 * dst_slab + p0 * dst_plane, ((len - 1) * dst_dims[0] + p1 - p0) * dst_plane)?;
        let mut params: Vec<u32> =
            [len, input[0], input[1], input[2], out[0], out[1], out[2]].map(|v| v as u32).to_vec();
        params.extend([bs, bd, p0 as u32, q0 as u32, (q1 - q0) as u32, (p1 - p0) as u32]);
        gpu.dispatch(
            Kernel { shader: &SHADER, entry },
            &params,
            &[ws, wd],
            grid((len * (p1 - p0) * dst_plane).div_ceil(WG)),
        );
        Ok(())
    };
    if src_slab <= max && dst_slab <= max {
        for chunk in pieces(slabs, max / src_slab.max(dst_slab)) {
            dispatch(chunk, (0, dst_dims[0]), (0, src_dims[0]))?;
        }
        return Ok(());
    }
    // One slab at a time, in ranges of destination planes whose source planes fit too.
    let (insz, outsz) = (input[0], out[0]);
    let fits = |p0: usize, p1: usize| {
        let (q0, q1) = planes_of(p0, p1, insz, outsz);
        (p1 - p0) * dst_plane <= max && (q1 - q0) * src_plane <= max
    };
    for slab in 0..slabs {
        let mut p0 = 0;
        while p0 < dst_dims[0] {
            if !fits(p0, p0 + 1) {
                return Err(Error::Gpu(format!(
                    "resize: one plane of {dst_dims:?} with its source rows exceeds the {}-byte binding limit",
                    gpu.max_binding_bytes()
                )));
            }
            let mut p1 = p0 + 1;
            while p1 < dst_dims[0] && fits(p0, p1 + 1) {
                p1 += 1;
            }
            dispatch((slab, 1), (p0, p1), planes_of(p0, p1, insz, outsz))?;
            p0 = p1;
        }
    }
    Ok(())
}

/// Resizes the spatial axes of an NCHW or NCDHW tensor to `size` ([H, W] or [D, H, W]).
pub fn resize(gpu: &Gpu, x: &GpuTensor, size: &[usize]) -> Result<GpuTensor> {
    let (slabs, input, out) = shapes::resize(x.shape(), size)?;
    let mut shape = x.shape()[..2].to_vec();
    shape.extend_from_slice(size);
    let y = gpu.empty(&shape)?;
    run(gpu, "resize_forward", (x, input), (&y, out), slabs, (input, out), forward_planes)?;
    Ok(y)
}

/// Gradient of [`resize`] for its input of shape `x_shape`.
pub fn resize_backward(gpu: &Gpu, x_shape: &[usize], gy: &GpuTensor) -> Result<GpuTensor> {
    let (slabs, input, out) = shapes::resize(x_shape, &gy.shape()[2..])?;
    let gx = gpu.empty(x_shape)?;
    run(gpu, "resize_backward", (gy, out), (&gx, input), slabs, (input, out), backward_planes)?;
    Ok(gx)
}
