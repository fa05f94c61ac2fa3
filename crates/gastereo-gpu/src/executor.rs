//! Runs a [`Graph`] on the GPU. Every kernel goes into the one open command encoder, submitted when
//! a result is read back (or, to report progress, about every percent of the work); every value
//! returns its buffer to the pool after its last use, so the pool's peak is the graph's peak memory
//! for this input size.

use crate::batch_norm::{batch_norm_inference, BatchNormTensors};
use crate::runtime::{Gpu, GpuTensor};
use crate::{batch_norm, resize, sga, smooth_l1, softmin};
use crate::{conv, conv_transpose, cost_volume, disparity_regression, elementwise, l1_normalize, lga};
use gastereo_core::graph::{fed, Graph, Op};
use gastereo_core::{Executor, Result, Tensor};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

enum Held<'a> {
    Own(GpuTensor),
    Fed(&'a GpuTensor),
    /// A cost volume or concatenation left to the convolution that reads it
    /// ([`Graph::fused_into_conv`]).
    Deferred,
}

impl Held<'_> {
    fn get(&self) -> &GpuTensor {
        match self {
            Held::Own(t) => t,
            Held::Fed(t) => t,
            Held::Deferred => unreachable!("a deferred cost volume is only read by its convolution"),
        }
    }
}

fn copy_of(gpu: &Gpu, t: &GpuTensor, shape: &[usize]) -> Result<GpuTensor> {
    let c = gpu.empty(shape)?;
    gpu.copy(t, 0, &c, 0, t.numel());
    Ok(c)
}

/// Evaluates `graph` with `feeds` holding its inputs and weights (already on the device) by name.
pub fn run(gpu: &Gpu, graph: &Graph, feeds: &HashMap<String, GpuTensor>) -> Result<Vec<GpuTensor>> {
    record(gpu, graph, feeds, None)
}

/// [`run`], waiting for the device and telling `progress` the fraction of the graph's FLOPs done
/// (0…1) as it goes: the work is submitted in about a hundred parts.
pub fn run_with_progress(
    gpu: &Gpu,
    graph: &Graph,
    feeds: &HashMap<String, GpuTensor>,
    progress: &mut dyn FnMut(f64),
) -> Result<Vec<GpuTensor>> {
    let mut parts = Parts { finished: Arc::new(AtomicU64::new(0)), told: 0.0, pending: Vec::new(), progress };
    let out = record(gpu, graph, feeds, Some(&mut parts))?;
    for index in std::mem::take(&mut parts.pending) {
        gpu.wait_for(index)?;
        parts.tell();
    }
    Ok(out)
}

/// The submissions of a run with progress. Some adapters run a submission before `submit`
/// returns (lavapipe), others long after: the fraction is told when a part completes.
struct Parts<'a> {
    /// Fraction done (f64 bits) of the last completed part, set by its completion callback.
    finished: Arc<AtomicU64>,
    told: f64,
    pending: Vec<wgpu::SubmissionIndex>,
    progress: &'a mut dyn FnMut(f64),
}

impl Parts<'_> {
    fn submit(&mut self, gpu: &Gpu, fraction: f64) -> Result<()> {
        let Some(index) = gpu.submit() else { return Ok(()) };
        let finished = self.finished.clone();
        gpu.when_done(move || finished.store(fraction.to_bits(), Ordering::Relaxed));
        self.pending.push(index);
        gpu.poll_now()?;
        self.tell();
        Ok(())
    }

    fn tell(&mut self) {
        let f = f64::from_bits(self.finished.load(Ordering::Relaxed));
        if f > self.told {
            self.told = f;
            (self.progress)(f);
        }
    }
}

/// Records the graph's kernels; with `parts`, submits whenever another percent of the FLOPs is
/// recorded.
fn record(
    gpu: &Gpu,
    graph: &Graph,
    feeds: &HashMap<String, GpuTensor>,
    mut parts: Option<&mut Parts>,
) -> Result<Vec<GpuTensor>> {
    let total = graph.flops().max(1.0);
    let (mut done, mut submitted) = (0.0, 0.0);
    let mut part_done = |i: usize| -> Result<()> {
        done += graph.node_flops(i);
        if let Some(parts) = parts.as_deref_mut() {
            if done - submitted >= total / 100.0 || i + 1 == graph.nodes().len() {
                submitted = done;
                parts.submit(gpu, done / total)?;
            }
        }
        Ok(())
    };
    let fused = graph.fused_into_conv();
    let last_use = graph.last_uses_fused(&fused);
    let mut values: Vec<Option<Held>> = (0..graph.nodes().len()).map(|_| None).collect();
    // The extra values of a multi-value node, until their `Output` node takes them.
    let mut extras: HashMap<usize, GpuTensor> = HashMap::new();
    for (i, node) in graph.nodes().iter().enumerate() {
        // A reshape takes over its input's buffer where this is the input's last use.
        if let Op::Reshape(shape) = &node.op {
            let src = node.inputs[0];
            if last_use[src] == i {
                if let Some(Held::Own(t)) = values[src].take_if(|h| matches!(h, Held::Own(_))) {
                    values[i] = Some(Held::Own(t.reshape(shape)));
                    part_done(i)?;
                    continue;
                }
            }
        }
        if fused.contains_key(&i) {
            values[i] = Some(Held::Deferred);
            continue;
        }
        if let (Op::Conv(p), Some(&src)) = (&node.op, node.inputs.first()) {
            if let Some(Held::Deferred) = &values[src] {
                let from = &graph.node(src).inputs;
                let get = |v: usize| values[v].as_ref().expect("inputs are computed before use").get();
                let w = get(node.inputs[1]);
                let out = match &graph.node(src).op {
                    Op::CostVolume(planes) => {
                        cost_volume::cost_volume_conv(gpu, (get(from[0]), get(from[1])), *planes, w, *p)?
                    }
                    Op::Concat => conv::conv_of_concat(gpu, &from.iter().map(|&v| get(v)).collect::<Vec<_>>(), w, *p)?,
                    _ => unreachable!("only cost volumes and concatenations are deferred"),
                };
                for &v in node.inputs.iter().chain(from) {
                    if last_use[v] == i {
                        values[v] = None;
                    }
                }
                values[i] = Some(Held::Own(out));
                part_done(i)?;
                continue;
            }
        }
        let out = match &node.op {
            Op::Input(name) | Op::Param(name) => Held::Fed(fed(feeds, name, &node.shape, GpuTensor::shape)?),
            Op::Output(_) => Held::Own(extras.remove(&i).expect("made by its node")),
            _ => {
                let args: Vec<&GpuTensor> = node
                    .inputs
                    .iter()
                    .map(|&v| values[v].as_ref().expect("inputs are computed before use").get())
                    .collect();
                let mut made = eval(gpu, graph, i, &args)?.into_iter();
                let out = made.next().expect("a node makes a value");
                // The extra values wait for their `Output` nodes.
                extras.extend(graph.extras(i).into_iter().zip(made));
                Held::Own(out)
            }
        };
        for &v in &node.inputs {
            if last_use[v] == i {
                values[v] = None;
            }
        }
        // A value nothing reads (a gradient the training does not need) goes at once.
        if last_use[i] != i {
            values[i] = Some(out);
        }
        part_done(i)?;
    }
    graph
        .outputs()
        .iter()
        .map(|&o| match values[o].take().expect("outputs are kept") {
            Held::Own(t) => Ok(t),
            Held::Fed(t) => copy_of(gpu, t, t.shape()),
            Held::Deferred => unreachable!("outputs are never deferred"),
        })
        .collect()
}

/// The values node `i` makes from its inputs `a`.
fn eval(gpu: &Gpu, graph: &Graph, i: usize, a: &[&GpuTensor]) -> Result<Vec<GpuTensor>> {
    let node = graph.node(i);
    let bn =
        |k: usize| BatchNormTensors { weight: a[k], bias: a[k + 1], running_mean: a[k + 2], running_var: a[k + 3] };
    let one = |t: GpuTensor| vec![t];
    let two = |(x, y): (GpuTensor, GpuTensor)| vec![x, y];
    Ok(match &node.op {
        Op::Conv(p) => one(conv::conv(gpu, a[0], a[1], *p)?),
        Op::ConvTranspose(p) => one(conv_transpose::conv_transpose(gpu, a[0], a[1], *p)?),
        Op::BatchNorm(p) => one(batch_norm_inference(gpu, a[0], &bn(1), *p)?),
        Op::Relu => one(elementwise::relu(gpu, a[0])?),
        Op::Add => one(elementwise::add(gpu, a[0], a[1])?),
        Op::Scale(f) => one(elementwise::scale(gpu, a[0], *f)?),
        Op::Concat => one(elementwise::concat(gpu, a)?),
        Op::Resize(size) => one(resize::resize(gpu, a[0], size)?),
        Op::CostVolume(planes) => one(cost_volume::cost_volume(gpu, a[0], a[1], *planes)?),
        Op::L1Normalize(axis) => one(l1_normalize::l1_normalize(gpu, a[0], *axis)?),
        Op::Sga => one(sga::sga_max(gpu, a[0], a[1])?),
        Op::Lga => one(lga::lga(gpu, a[0], a[1])?),
        Op::Softmin => one(softmin::softmin(gpu, a[0])?),
        Op::DisparityRegression(None) => one(disparity_regression::disparity_regression(gpu, a[0])?),
        Op::DisparityRegression(Some(k)) => one(disparity_regression::disparity_regression_window(gpu, a[0], *k)?),
        Op::Reshape(shape) => one(copy_of(gpu, a[0], shape)?),
        Op::BatchNormTrain(p) => {
            let (y, mean, var) = batch_norm::batch_norm_train(gpu, a[0], &bn(1), *p)?;
            vec![y, mean, var]
        }
        Op::SgaTrain => two(sga::sga(gpu, a[0], a[1])?),
        Op::SmoothL1 { max_disp } => one(smooth_l1::smooth_l1(gpu, a[0], a[1], *max_disp)?),
        Op::ConvBackwardInput(p) => one(conv::conv_backward_input(gpu, &node.shape, a[0], a[1], *p)?),
        Op::ConvBackwardWeight(p) => one(conv::conv_backward_weight(gpu, a[0], a[1], a[2], *p)?),
        Op::ConvTransposeBackwardInput(p) => {
            one(conv_transpose::conv_transpose_backward_input(gpu, &node.shape, a[0], a[1], *p)?)
        }
        Op::ConvTransposeBackwardWeight(p) => {
            one(conv_transpose::conv_transpose_backward_weight(gpu, a[0], a[1], a[2], *p)?)
        }
        Op::BatchNormTrainBackward(p) => {
            let (gx, gg, gb) = batch_norm::batch_norm_train_backward(gpu, a[0], &bn(1), a[5], *p)?;
            vec![gx, gg, gb]
        }
        Op::ReluBackward => one(elementwise::relu_backward(gpu, a[0], a[1])?),
        Op::ConcatBackward => elementwise::concat_backward(gpu, a[0], &graph.part_channels(i))?,
        Op::ResizeBackward => one(resize::resize_backward(gpu, &node.shape, a[0])?),
        Op::CostVolumeBackward => two(cost_volume::cost_volume_backward(gpu, &node.shape, a[0])?),
        Op::L1NormalizeBackward(axis) => one(l1_normalize::l1_normalize_backward(gpu, a[0], a[1], *axis)?),
        Op::SgaBackward => two(sga::sga_backward(gpu, a[0], a[1], a[2], a[3])?),
        Op::LgaBackward => two(lga::lga_backward(gpu, a[0], a[1], a[2])?),
        Op::SoftminBackward => one(softmin::softmin_backward(gpu, a[0], a[1])?),
        Op::DisparityRegressionBackward => {
            one(disparity_regression::disparity_regression_backward(gpu, &node.shape, a[0])?)
        }
        Op::SmoothL1Backward { max_disp, weight } => {
            one(smooth_l1::smooth_l1_backward(gpu, a[0], a[1], a[2], *max_disp, *weight as f32)?)
        }
        Op::Input(_) | Op::Param(_) | Op::Output(_) => unreachable!("handled by the caller"),
    })
}

/// The GPU behind the [`Executor`] interface: weights uploaded once, inputs with every run.
pub struct GpuExecutor {
    gpu: Gpu,
    weights: HashMap<String, GpuTensor>,
}

impl GpuExecutor {
    pub fn new(gpu: Gpu) -> Self {
        GpuExecutor { gpu, weights: HashMap::new() }
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }
}

impl Executor for GpuExecutor {
    fn name(&self) -> String {
        self.gpu.name().to_string()
    }

    fn load(&mut self, weights: &HashMap<String, Tensor>) -> Result<()> {
        for (k, t) in weights {
            self.weights.insert(k.clone(), self.gpu.upload(t)?);
        }
        Ok(())
    }

    fn run(
        &mut self,
        graph: &Graph,
        inputs: &HashMap<String, Tensor>,
        progress: Option<&mut dyn FnMut(f64)>,
    ) -> Result<Vec<Tensor>> {
        for (k, t) in inputs {
            self.weights.insert(k.clone(), self.gpu.upload(t)?);
        }
        let out = match progress {
            Some(p) => run_with_progress(&self.gpu, graph, &self.weights, p),
            None => run(&self.gpu, graph, &self.weights),
        };
        for k in inputs.keys() {
            self.weights.remove(k);
        }
        out?.iter().map(|t| self.gpu.download(t)).collect()
    }

    fn peak_bytes(&self) -> Option<u64> {
        Some(self.gpu.peak_bytes())
    }
}
