//! Runs a [`Graph`] on the native CPU backend, with every fusion of [`gastereo_core::fusion`]:
//! cost volumes and concatenations read by a convolution are never built, batch norms and ReLUs
//! are applied as their convolution writes, the disparity comes straight from the cost. Before it
//! starts, a run knows the memory it will need from the graph's liveness and refuses, in one
//! line, a run the machine cannot hold.

use crate::kernels::CpuKernels;
use crate::Cpu;
use gastereo_core::executor::with_inputs;
use gastereo_core::executor::Progress;
use gastereo_core::fusion::{rewrite, Fused, Fusions, Plan, Source};
use gastereo_core::graph::Graph;
use gastereo_core::ops::Op;
use gastereo_core::{interpreter, ConvGeometry, Error, Executor, Result, Tensor};
use std::collections::HashMap;

fn bytes(shape: &[usize]) -> u64 {
    4 * shape.iter().product::<usize>() as u64
}

/// The shape of what a fused convolution `i` reads: its input, or the concatenation or cost
/// volume of its first inputs.
fn source_shape(graph: &Graph, i: usize, source: Source) -> Vec<usize> {
    let inputs = &graph.node(i).inputs;
    let first = graph.shape(inputs[0]);
    match source {
        Source::Dense => first.to_vec(),
        Source::Concat(parts) => {
            let mut shape = first.to_vec();
            shape[1] = inputs[..parts].iter().map(|&v| graph.shape(v)[1]).sum();
            shape
        }
        Source::CostVolume(planes) => vec![first[0], 2 * first[1], planes, first[2], first[3]],
    }
}

/// Working memory of node `i` beyond its output, over all threads (the per-task panels and buffers).
fn scratch_bytes(graph: &Graph, i: usize, threads: usize) -> u64 {
    let n = graph.node(i);
    let w_of = |k: usize| graph.shape(n.inputs[k]).to_vec();
    // The forward input and weight of a (transposed) convolution or of its gradients.
    let conv = match &n.op {
        Op::Conv(p) | Op::ConvBackwardWeight(p) => Some((w_of(0), w_of(1), *p, false)),
        Op::ConvTranspose(p) | Op::ConvTransposeBackwardWeight(p) => Some((w_of(0), w_of(1), *p, true)),
        Op::Fused(Fused::Conv { conv, source, .. }) => {
            Some((source_shape(graph, i, *source), w_of(source.inputs()), *conv, false))
        }
        Op::Fused(Fused::ConvTranspose { conv, .. }) => Some((w_of(0), w_of(1), *conv, true)),
        Op::ConvBackwardInput(p) => Some((n.shape.clone(), w_of(0), *p, false)),
        Op::ConvTransposeBackwardInput(p) => Some((n.shape.clone(), w_of(0), *p, true)),
        _ => None,
    };
    let per_thread = match (&n.op, conv) {
        (_, Some((x, w, p, transposed))) => {
            let geometry =
                if transposed { ConvGeometry::conv_transpose(&x, &w, p) } else { ConvGeometry::conv(&x, &w, p) };
            // A panel holds (input channels × taps) rows of at most max(256, a row) columns.
            geometry.map_or(0, |g| {
                let cols = 256.max(g.out_dims[2]).max(g.in_dims[2]) as u64;
                4 * (g.in_channels * g.kernel.iter().product::<usize>()) as u64 * cols
            })
        }
        (Op::Sga | Op::SgaTrain | Op::SgaBackward | Op::Fused(Fused::Sga { .. }), _) => {
            let s = graph.shape(i);
            // The transposed slab and its transposed output, one direction's weights.
            2 * bytes(&s[2..]) + 5 * bytes(&s[3..])
        }
        _ => 0,
    };
    let resized = match &n.op {
        Op::Resize(size)
        | Op::Fused(Fused::SoftArgmin { resize: Some(size), .. })
        | Op::Fused(Fused::SoftConfidence { resize: Some(size), .. }) => Some(size),
        _ => None,
    };
    // The passes along W and H of an up-sampling, alive at once (the D pass makes the output).
    let shared = resized.map_or(0, |size| {
        let x = graph.shape(n.inputs[0]);
        let (nc, w_out) = (x[0] * x[1], *size.last().expect("a size"));
        match *x {
            [_, _, d, h, _] => 4 * (nc * d * w_out * (h + size[1])) as u64,
            _ => 4 * (nc * x[2] * w_out) as u64,
        }
    });
    per_thread * threads as u64 + shared
}

/// The bytes a run of `graph` holds at its peak, weights and inputs excluded: the values alive at
/// once (by liveness, fused values never built) plus the working memory of the op being run.
pub fn planned_peak(graph: &Graph, threads: usize) -> u64 {
    peak_of(&rewrite(graph, Fusions::ALL), threads)
}

fn peak_of(plan: &Plan, threads: usize) -> u64 {
    let graph = &plan.graph;
    let last_use = graph.last_uses();
    let holds = |v: usize| !matches!(graph.node(v).op, Op::Input(_) | Op::Param(_));
    let (mut live, mut peak) = (0u64, 0u64);
    for (i, node) in graph.nodes().iter().enumerate() {
        let out = if holds(i) { bytes(&node.shape) } else { 0 };
        peak = peak.max(live + out + scratch_bytes(graph, i, threads));
        if last_use[i] != i {
            live += out;
        }
        for &v in &node.inputs {
            if last_use[v] == i && holds(v) {
                live -= bytes(graph.shape(v));
            }
        }
    }
    peak
}

/// `MemAvailable` of `/proc/meminfo`, where there is one.
pub fn available_memory() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    line.split_whitespace().nth(1)?.parse::<u64>().ok().map(|kb| kb * 1024)
}

fn gib(b: u64) -> f64 {
    b as f64 / (1u64 << 30) as f64
}

/// Evaluates `graph` with `feeds` holding its inputs and weights by name, on `cpu`'s threads;
/// `progress` is told the fraction of the graph's FLOPs done after every op that has any.
pub fn run(
    cpu: &Cpu,
    graph: &Graph,
    feeds: &HashMap<String, Tensor>,
    progress: &mut Progress<'_>,
) -> Result<Vec<Tensor>> {
    run_timed(cpu, graph, feeds, progress, &mut HashMap::new())
}

/// [`run`], adding the seconds spent in every op family to `times` (for benchmarks).
pub fn run_timed(
    cpu: &Cpu,
    graph: &Graph,
    feeds: &HashMap<String, Tensor>,
    progress: &mut Progress<'_>,
    times: &mut HashMap<&'static str, f64>,
) -> Result<Vec<Tensor>> {
    let plan = rewrite(graph, Fusions::ALL);
    let need = peak_of(&plan, cpu.threads());
    if let Some(have) = available_memory() {
        if need > have {
            let shape = graph.nodes().iter().find(|n| matches!(n.op, Op::Input(_))).map(|n| n.shape.clone());
            return Err(Error::Invalid(format!(
                "this run needs {:.1} GiB on the native CPU backend (input {:?}) and the machine has {:.1} GiB \
                 available: use a smaller image or a GPU",
                gib(need),
                shape.unwrap_or_default(),
                gib(have)
            )));
        }
    }
    let mut started = std::time::Instant::now();
    let mut after = |_: &mut CpuKernels, i: usize, done: f64| {
        let op = &plan.graph.node(i).op;
        if !matches!(op, Op::Input(_) | Op::Param(_) | Op::Output(_)) {
            *times.entry(op.family()).or_default() += started.elapsed().as_secs_f64();
        }
        started = std::time::Instant::now();
        if plan.flops[i] > 0.0 {
            progress(done);
        }
        Ok(())
    };
    cpu.install(|| interpreter::run(&mut CpuKernels, &plan, feeds, &mut after))
}

/// The native CPU backend behind the [`Executor`] interface.
pub struct CpuExecutor {
    cpu: Cpu,
    weights: HashMap<String, Tensor>,
    peak: u64,
}

impl CpuExecutor {
    /// On `threads` threads (0: one per core).
    pub fn new(threads: usize) -> Self {
        CpuExecutor::with_precision(threads, crate::Precision::F32)
    }

    /// [`CpuExecutor::new`] whose convolutions run in `precision`.
    pub fn with_precision(threads: usize, precision: crate::Precision) -> Self {
        CpuExecutor { cpu: Cpu::with_precision(threads, precision), weights: HashMap::new(), peak: 0 }
    }
}

impl Executor for CpuExecutor {
    fn name(&self) -> String {
        let threads = match self.cpu.threads() {
            1 => "1 thread".to_string(),
            n => format!("{n} threads"),
        };
        match self.cpu.precision() {
            crate::Precision::F32 => format!("native CPU ({threads})"),
            crate::Precision::Bf16 if crate::bf16::native() => format!("native CPU ({threads}, bf16)"),
            crate::Precision::Bf16 => format!("native CPU ({threads}, bf16 emulated: no AVX-512 BF16)"),
        }
    }

    fn load(&mut self, weights: &HashMap<String, Tensor>) -> Result<()> {
        self.weights.extend(weights.iter().map(|(k, t)| (k.clone(), t.clone())));
        Ok(())
    }

    fn run(
        &mut self,
        graph: &Graph,
        inputs: &HashMap<String, Tensor>,
        progress: Option<&mut Progress<'_>>,
    ) -> Result<Vec<Tensor>> {
        let inputs = inputs.iter().map(|(k, t)| (k.clone(), t.clone())).collect();
        let cpu = &self.cpu;
        let out =
            with_inputs(&mut self.weights, inputs, |feeds| run(cpu, graph, feeds, progress.unwrap_or(&mut |_| {})));
        self.peak = self.peak.max(planned_peak(graph, self.cpu.threads()));
        out
    }

    /// The planned peak of the largest run so far (values and working memory, weights excluded).
    fn peak_bytes(&self) -> Option<u64> {
        Some(self.peak)
    }
}
