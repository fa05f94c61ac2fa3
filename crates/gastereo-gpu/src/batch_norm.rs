//! Batch norm 2D/3D with the official `sync_bn` semantics (see `gastereo_ref::batch_norm`):
//! per-channel sums per (sample, channel chunk), statistics and coefficients in a small state
//! tensor, then an elementwise pass.

use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{collective, shapes, BatchNormParams, Error, Result};

shader!("batch_norm");

const WG: usize = 256;
/// Slots of the state tensor (see `shaders/batch_norm.wgsl`).
const SLOTS: usize = 12;
const MEAN: u32 = 2;
const NEW_MEAN: usize = 8;
const NEW_VAR: usize = 9;
const GRAD_GAMMA: usize = 10;
const GRAD_BETA: usize = 11;
const ZERO: u32 = 12;

/// The parameters and running statistics of one batch-norm layer on the device.
pub struct BatchNormTensors<'a> {
    pub weight: &'a GpuTensor,
    pub bias: &'a GpuTensor,
    pub running_mean: &'a GpuTensor,
    pub running_var: &'a GpuTensor,
}

#[derive(Clone, Copy)]
enum Finish {
    Inference = 0,
    Mean = 1,
    Train = 2,
    GradInference = 3,
    GradTrain = 4,
}

struct Layout {
    n: usize,
    c: usize,
    spatial: usize,
    per: usize,
    /// The elements per channel of the batch, or of every rank's in a data-parallel run.
    count: usize,
}

impl Layout {
    fn of(gpu: &Gpu, x: &GpuTensor, bn: &BatchNormTensors) -> Result<Layout> {
        let per_channel = [
            ("weight", bn.weight.shape()),
            ("bias", bn.bias.shape()),
            ("running_mean", bn.running_mean.shape()),
            ("running_var", bn.running_var.shape()),
        ];
        let (n, c, spatial) = shapes::batch_norm(x.shape(), &per_channel)?;
        let per = gpu.units_per_window(spatial, "batch_norm")?;
        Ok(Layout { n, c, spatial, per, count: collective::total(n * spatial) })
    }

    /// (sample, first channel, channels) of every dispatch of a pass over the input.
    fn chunks(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        (0..self.n).flat_map(move |b| pieces(self.c, self.per).map(move |(c0, len)| (b, c0, len)))
    }

    fn range(&self, (b, c0, len): (usize, usize, usize)) -> (usize, usize) {
        ((b * self.c + c0) * self.spatial, len * self.spatial)
    }

    fn words(&self, c0: usize, len: usize, extra: [u32; 7], bases: [u32; 3]) -> Vec<u32> {
        let mut v = vec![self.c as u32, c0 as u32, len as u32, self.spatial as u32];
        v.extend(extra);
        v.extend(bases);
        v
    }
}

fn kernel(entry: &'static str) -> Kernel {
    Kernel { shader: &SHADER, entry }
}

/// `st[0], st[1] = Σ(a − ca), Σ(a − ca)(b − cb)` per channel over the batch.
fn sums(gpu: &Gpu, l: &Layout, a: &GpuTensor, b: &GpuTensor, st: &GpuTensor, (ca, cb): (u32, u32)) -> Result<()> {
    let ws = st.whole(gpu)?;
    for (i, chunk) in l.chunks().enumerate() {
        let (start, len) = l.range(chunk);
        let (wa, ba) = a.window(gpu, start, len)?;
        let (wb, bb) = b.window(gpu, start, len)?;
        let accumulate = (i >= l.c.div_ceil(l.per)) as u32;
        let p = l.words(chunk.1, chunk.2, [ca, cb, accumulate, 0, 0, 0, 0], [ba, bb, 0]);
        gpu.dispatch(kernel("bn_sums"), &p, &[wa, wb, ws], [chunk.2 as u32, 1, 1]);
    }
    Ok(())
}

/// In a data-parallel run, the sums of every rank's batch in place of this one's in the state's
/// `slots` (the official `sync_bn`), through the host, a few numbers per channel: in the sequence
/// `gastereo-ref/src/batch_norm.rs` gives, so that ranks on other backends can train with this one.
fn synchronized(gpu: &Gpu, l: &Layout, st: &GpuTensor, slots: std::ops::Range<usize>) -> Result<()> {
    if collective::current().is_none() {
        return Ok(());
    }
    let (start, end) = (slots.start * l.c, slots.end * l.c);
    let mut host = gpu.download(st)?;
    let mut sums: Vec<f64> = host.data()[start..end].iter().map(|&v| v as f64).collect();
    collective::sum(&mut sums);
    host.data_mut()[start..end].iter_mut().zip(sums).for_each(|(v, s)| *v = s as f32);
    gpu.copy(&gpu.upload(&host)?, start, st, start, end - start);
    Ok(())
}

fn finish(
    gpu: &Gpu,
    l: &Layout,
    bn: &BatchNormTensors,
    st: &GpuTensor,
    mode: Finish,
    p: BatchNormParams,
) -> Result<()> {
    let count = l.count as f32;
    let extra = [0, 0, 0, mode as u32, count.to_bits(), (p.eps as f32).to_bits(), (p.momentum as f32).to_bits()];
    let windows = [
        bn.weight.whole(gpu)?,
        bn.bias.whole(gpu)?,
        bn.running_mean.whole(gpu)?,
        bn.running_var.whole(gpu)?,
        st.whole(gpu)?,
    ];
    gpu.dispatch(kernel("bn_finish"), &l.words(0, l.c, extra, [0; 3]), &windows, grid(l.c.div_ceil(64)));
    Ok(())
}

/// The state after the forward statistics: running ones for inference, batch ones for training.
fn statistics(
    gpu: &Gpu,
    l: &Layout,
    x: &GpuTensor,
    bn: &BatchNormTensors,
    train: bool,
    p: BatchNormParams,
) -> Result<GpuTensor> {
    let st = gpu.zeros(&[SLOTS, l.c])?;
    if train {
        sums(gpu, l, x, x, &st, (ZERO, ZERO))?;
        synchronized(gpu, l, &st, 0..1)?;
        finish(gpu, l, bn, &st, Finish::Mean, p)?;
        sums(gpu, l, x, x, &st, (MEAN, MEAN))?;
        synchronized(gpu, l, &st, 1..2)?;
        finish(gpu, l, bn, &st, Finish::Train, p)?;
    } else {
        finish(gpu, l, bn, &st, Finish::Inference, p)?;
    }
    Ok(st)
}

/// An elementwise pass of `entry` over one or two inputs, the state and one output; the shader's
/// bases are (input 0, input 1, output).
fn elementwise(gpu: &Gpu, l: &Layout, entry: &'static str, inputs: &[&GpuTensor], st: &GpuTensor) -> Result<GpuTensor> {
    let out = gpu.empty(inputs[0].shape())?;
    let ws = st.whole(gpu)?;
    for chunk in l.chunks() {
        let (start, len) = l.range(chunk);
        let mut windows = Vec::new();
        let mut bases = [0; 3];
        for (i, t) in inputs.iter().enumerate() {
            let (w, b) = t.window(gpu, start, len)?;
            windows.push(w);
            bases[i] = b;
        }
        let (wo, bo) = out.window(gpu, start, len)?;
        bases[2] = bo;
        windows.extend([ws, wo]);
        let p = l.words(chunk.1, chunk.2, [0; 7], bases);
        gpu.dispatch(kernel(entry), &p, &windows, grid(len.div_ceil(WG)));
    }
    Ok(out)
}

fn slot(gpu: &Gpu, st: &GpuTensor, s: usize, c: usize) -> Result<GpuTensor> {
    let t = gpu.empty(&[c])?;
    gpu.copy(st, s * c, &t, 0, c);
    Ok(t)
}

fn gradients(
    gpu: &Gpu,
    l: &Layout,
    (x, gy): (&GpuTensor, &GpuTensor),
    bn: &BatchNormTensors,
    train: bool,
    p: BatchNormParams,
) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
    if gy.shape() != x.shape() {
        return Err(Error::shape("batch_norm_backward", format!("gradient {:?} vs input {:?}", gy.shape(), x.shape())));
    }
    let st = statistics(gpu, l, x, bn, train, p)?;
    // Σg and Σg·(x − mean), then the coefficients of gx and the parameter gradients.
    sums(gpu, l, gy, x, &st, (ZERO, MEAN))?;
    let mode = if train { Finish::GradTrain } else { Finish::GradInference };
    finish(gpu, l, bn, &st, mode, p)?;
    // γ's and β's gradients are this rank's sums (the run sums gradients over the ranks); in a
    // data-parallel run the input's gradient takes every rank's, so they are copied out first.
    let (gg, gb) = (slot(gpu, &st, GRAD_GAMMA, l.c)?, slot(gpu, &st, GRAD_BETA, l.c)?);
    if train && collective::current().is_some() {
        synchronized(gpu, l, &st, 0..2)?;
        finish(gpu, l, bn, &st, mode, p)?;
    }
    let gx = elementwise(gpu, l, "bn_backward_apply", &[x, gy], &st)?;
    Ok((gx, gg, gb))
}

pub fn batch_norm_inference(gpu: &Gpu, x: &GpuTensor, bn: &BatchNormTensors, p: BatchNormParams) -> Result<GpuTensor> {
    let l = Layout::of(gpu, x, bn)?;
    let st = statistics(gpu, &l, x, bn, false, p)?;
    elementwise(gpu, &l, "bn_apply", &[x], &st)
}

/// Gradients of [`batch_norm_inference`] for the input, γ and β.
pub fn batch_norm_inference_backward(
    gpu: &Gpu,
    x: &GpuTensor,
    bn: &BatchNormTensors,
    gy: &GpuTensor,
    p: BatchNormParams,
) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
    let l = Layout::of(gpu, x, bn)?;
    gradients(gpu, &l, (x, gy), bn, false, p)
}

/// Training forward: the output and the updated running mean and variance.
pub fn batch_norm_train(
    gpu: &Gpu,
    x: &GpuTensor,
    bn: &BatchNormTensors,
    p: BatchNormParams,
) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
    let l = Layout::of(gpu, x, bn)?;
    let st = statistics(gpu, &l, x, bn, true, p)?;
    let y = elementwise(gpu, &l, "bn_apply", &[x], &st)?;
    Ok((y, slot(gpu, &st, NEW_MEAN, l.c)?, slot(gpu, &st, NEW_VAR, l.c)?))
}

/// Gradients of [`batch_norm_train`] for the input, γ and β, through the batch statistics.
pub fn batch_norm_train_backward(
    gpu: &Gpu,
    x: &GpuTensor,
    bn: &BatchNormTensors,
    gy: &GpuTensor,
    p: BatchNormParams,
) -> Result<(GpuTensor, GpuTensor, GpuTensor)> {
    let l = Layout::of(gpu, x, bn)?;
    gradients(gpu, &l, (x, gy), bn, true, p)
}
