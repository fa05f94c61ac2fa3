//! Smooth L1 loss over valid pixels (`target < max_disp`), as `gastereo_ref::smooth_l1`.

use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{collective, Error, Result, Tensor};

shader!("smooth_l1");

const WG: usize = 256;

fn kernel(entry: &'static str) -> Kernel {
    Kernel { shader: &SHADER, entry }
}

fn check(op: &'static str, pred: &GpuTensor, target: &GpuTensor) -> Result<()> {
    if pred.shape() != target.shape() {
        return Err(Error::shape(op, format!("prediction {:?} vs target {:?}", pred.shape(), target.shape())));
    }
    Ok(())
}

fn words(len: usize, max_disp: f64, grad: f32, first_partial: usize, partials: usize, bases: [u32; 3]) -> Vec<u32> {
    let mut v = vec![len as u32, (max_disp as f32).to_bits(), grad.to_bits(), first_partial as u32, partials as u32];
    v.extend(bases);
    v
}

/// The mean loss and the number of valid pixels, as a 2-element tensor on the device.
pub fn smooth_l1(gpu: &Gpu, pred: &GpuTensor, target: &GpuTensor, max_disp: f64) -> Result<GpuTensor> {
    check("smooth_l1", pred, target)?;
    // Windows hold a whole number of workgroups so partial sums never straddle two of them.
    let per = (gpu.max_window_elems() / WG).max(1) * WG;
    let partials = pred.numel().div_ceil(WG).max(1);
    let sums = gpu.zeros(&[partials, 2])?;
    let ws = sums.whole(gpu)?;
    for (start, len) in pieces(pred.numel(), per) {
        let (wp, bp) = pred.window(gpu, start, len)?;
        let (wt, bt) = target.window(gpu, start, len)?;
        let p = words(len, max_disp, 0.0, start / WG, partials, [bp, bt, 0]);
        gpu.dispatch(kernel("smooth_l1_partials"), &p, &[wp, wt, ws], grid(len.div_ceil(WG)));
    }
    let total = gpu.empty(&[2])?;
    let p = words(0, max_disp, 0.0, 0, partials, [0; 3]);
    gpu.dispatch(kernel("smooth_l1_total"), &p, &[ws, total.whole(gpu)?], [1, 1, 1]);
    synchronized(gpu, total)
}

/// In a data-parallel run, this rank's sum over every rank's count of valid pixels (see
/// gastereo-ref), through the host.
fn synchronized(gpu: &Gpu, total: GpuTensor) -> Result<GpuTensor> {
    if collective::current().is_none() {
        return Ok(total);
    }
    let local = gpu.download(&total)?;
    let (mean, count) = (local.data()[0] as f64, local.data()[1] as usize);
    let all = collective::total(count);
    let mean = if all == 0 { 0.0 } else { mean * count as f64 / all as f64 };
    gpu.upload(&Tensor::from_vec(&[2], vec![mean as f32, all as f32]))
}

/// Gradient for the prediction, `grad · clamp(e, −1, 1) / count`; `total` is [`smooth_l1`]'s output.
pub fn smooth_l1_backward(
    gpu: &Gpu,
    pred: &GpuTensor,
    target: &GpuTensor,
    total: &GpuTensor,
    max_disp: f64,
    grad: f32,
) -> Result<GpuTensor> {
    check("smooth_l1_backward", pred, target)?;
    let gx = gpu.empty(pred.shape())?;
    let wt_total = total.whole(gpu)?;
    for (start, len) in pieces(pred.numel(), gpu.max_window_elems()) {
        let (wp, bp) = pred.window(gpu, start, len)?;
        let (wt, bt) = target.window(gpu, start, len)?;
        let (wg, bg) = gx.window(gpu, start, len)?;
        let p = words(len, max_disp, grad, 0, 0, [bp, bt, bg]);
        gpu.dispatch(kernel("smooth_l1_backward"), &p, &[wp, wt, wt_total, wg], grid(len.div_ceil(WG)));
    }
    Ok(gx)
}
