//! Runs a [`Graph`] on the GPU. Every kernel goes into the one open command encoder, submitted when
//! a result is read back (or, to report progress, about every percent of the work); every value
//! returns its buffer to the pool after its last use, so the pool's peak is the graph's peak memory
//! for this input size.

use crate::kernels::{copy_of, GpuKernels};
use crate::runtime::{Gpu, GpuTensor};
use crate::{conv, cost_volume};
use gastereo_core::graph::{fed, Graph, Op};
use gastereo_core::kernels;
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
                let mut made = kernels::eval(&mut GpuKernels(gpu), graph, i, &args)?.into_iter();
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
