//! Runs a [`Graph`] on the native CPU backend. Every value is freed after its last use; cost volumes
//! and concatenations read by one convolution are never built ([`Graph::fused_into_conv`]). Before
//! it starts, a run knows the memory it will need from the graph's liveness and refuses, in one
//! line, a run the machine cannot hold.

use crate::im2col::{Epilogue, Source};
use crate::kernels::CpuKernels;
use crate::{conv, conv_transpose, cost_volume_conv, disparity_regression, elementwise, resize, sga, Cpu};
use gastereo_core::graph::{fed, Graph, Op};
use gastereo_core::kernels;
use gastereo_core::{ConvGeometry, Error, Executor, Result, Tensor};
use std::collections::HashMap;

enum Held<'a> {
    Own(Tensor),
    Fed(&'a Tensor),
    /// Never built: a cost volume or concatenation the convolution reading it gathers in place,
    /// or a convolution (and batch norm) whose epilogue yields a later node's value.
    Fused,
}

/// What a run builds, decided from the graph: the values read in place by a convolution, and the
/// convolutions that apply a batch norm (and ReLU) as they write.
struct Plan {
    fused: HashMap<usize, usize>,
    last_use: Vec<usize>,
    /// Convolution or SGA → (batch norm, ReLU) applied as its epilogue.
    epilogues: HashMap<usize, (usize, Option<usize>)>,
    /// First node → the chain (a softmin and the regression of it, maybe after an up-sampling)
    /// computed as one soft argmin.
    argmins: HashMap<usize, Vec<usize>>,
    /// Addition → the ReLU of it, computed together.
    add_relus: HashMap<usize, usize>,
    /// The node whose value each chain (epilogue or soft argmin) yields, for each member of the
    /// chain before it.
    yields: HashMap<usize, usize>,
}

impl Plan {
    fn new(graph: &Graph) -> Plan {
        let fused = graph.fused_into_conv();
        let last_use = graph.last_uses_fused(&fused);
        let epilogues = graph.epilogues();
        let mut yields = HashMap::new();
        for (&c, &(bn, relu)) in &epilogues {
            let last = relu.unwrap_or(bn);
            yields.insert(c, last);
            if relu.is_some() {
                yields.insert(bn, last);
            }
        }
        let add_relus = graph.add_relus();
        yields.extend(add_relus.iter().map(|(&a, &r)| (a, r)));
        let argmins = graph.soft_argmins();
        for chain in argmins.values() {
            let (last, members) = chain.split_last().expect("chains are not empty");
            yields.extend(members.iter().map(|&m| (m, *last)));
        }
        Plan { fused, last_use, epilogues, argmins, add_relus, yields }
    }

    /// Whether node `v` holds a buffer of its own while it lives (a yielded value lives in the
    /// buffer its convolution made).
    fn holds(&self, graph: &Graph, v: usize) -> bool {
        !matches!(graph.node(v).op, Op::Input(_) | Op::Param(_))
            && !self.fused.contains_key(&v)
            && !self.yields.contains_key(&v)
    }
}

impl Held<'_> {
    fn get(&self) -> &Tensor {
        match self {
            Held::Own(t) => t,
            Held::Fed(t) => t,
            Held::Fused => unreachable!("a fused value is only read by its convolution"),
        }
    }
}

fn bytes(shape: &[usize]) -> u64 {
    4 * shape.iter().product::<usize>() as u64
}

/// Working memory of node `i` beyond its output, over all threads (the per-task panels and buffers).
fn scratch_bytes(graph: &Graph, i: usize, threads: usize) -> u64 {
    let n = graph.node(i);
    // The forward input and weight of a (transposed) convolution or of its gradients.
    let conv = match n.op {
        Op::Conv(p) | Op::ConvBackwardWeight(p) => Some((graph.shape(n.inputs[0]), graph.shape(n.inputs[1]), p, false)),
        Op::ConvTranspose(p) | Op::ConvTransposeBackwardWeight(p) => {
            Some((graph.shape(n.inputs[0]), graph.shape(n.inputs[1]), p, true))
        }
        Op::ConvBackwardInput(p) => Some((n.shape.as_slice(), graph.shape(n.inputs[0]), p, false)),
        Op::ConvTransposeBackwardInput(p) => Some((n.shape.as_slice(), graph.shape(n.inputs[0]), p, true)),
        _ => None,
    };
    let per_thread = match n.op {
        _ if conv.is_some() => {
            let (x, w, p, transposed) = conv.expect("checked");
            let geometry = if transposed { ConvGeometry::conv_transpose(x, w, p) } else { ConvGeometry::conv(x, w, p) };
            // A panel holds (input channels × taps) rows of at most max(256, a row) columns.
            geometry.map_or(0, |g| {
                let cols = 256.max(g.out_dims[2]).max(g.in_dims[2]) as u64;
                4 * (g.in_channels * g.kernel.iter().product::<usize>()) as u64 * cols
            })
        }
        Op::Sga | Op::SgaTrain | Op::SgaBackward => {
            let s = graph.shape(i);
            // The transposed slab and its transposed output, one direction's weights.
            2 * bytes(&s[2..]) + 5 * bytes(&s[3..])
        }
        _ => 0,
    };
    let shared = match &n.op {
        // The passes along W and H, alive at once (the D pass makes the output).
        Op::Resize(size) => {
            let x = graph.shape(n.inputs[0]);
            let (nc, w_out) = (x[0] * x[1], *size.last().expect("a size"));
            match *x {
                [_, _, d, h, _] => 4 * (nc * d * w_out * (h + size[1])) as u64,
                _ => 4 * (nc * x[2] * w_out) as u64,
            }
        }
        _ => 0,
    };
    per_thread * threads as u64 + shared
}

/// The bytes a run of `graph` holds at its peak, weights and inputs excluded: the values alive at
/// once (by liveness, fused values never built) plus the working memory of the op being run.
pub fn planned_peak(graph: &Graph, threads: usize) -> u64 {
    peak_of(graph, &Plan::new(graph), threads)
}

fn peak_of(graph: &Graph, plan: &Plan, threads: usize) -> u64 {
    let yielded: Vec<usize> = plan.yields.values().copied().collect();
    let mut live = 0u64;
    let mut peak = 0u64;
    for (i, node) in graph.nodes().iter().enumerate() {
        // The first node of a chain makes the buffer of the value the chain yields.
        let out = match (plan.epilogues.contains_key(&i) || plan.add_relus.contains_key(&i), plan.argmins.get(&i)) {
            (true, _) => bytes(&node.shape),
            (_, Some(chain)) => bytes(graph.shape(*chain.last().expect("chains are not empty"))),
            _ if plan.holds(graph, i) && !yielded.contains(&i) => bytes(&node.shape),
            _ => 0,
        };
        peak = peak.max(live + out + scratch_bytes(graph, i, threads));
        if plan.last_use[i] != i {
            live += out;
        }
        for &v in &node.inputs {
            if plan.last_use[v] == i && plan.holds(graph, v) {
                live -= bytes(&graph.node(v).shape);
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
    progress: &mut dyn FnMut(f64),
) -> Result<Vec<Tensor>> {
    run_timed(cpu, graph, feeds, progress, &mut HashMap::new())
}

/// [`run`], adding the seconds spent in every op family to `times` (for benchmarks).
pub fn run_timed(
    cpu: &Cpu,
    graph: &Graph,
    feeds: &HashMap<String, Tensor>,
    progress: &mut dyn FnMut(f64),
    times: &mut HashMap<&'static str, f64>,
) -> Result<Vec<Tensor>> {
    let plan = Plan::new(graph);
    let need = peak_of(graph, &plan, cpu.threads());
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
    let total = graph.flops().max(1.0);
    let mut done = 0.0;
    let (fused, last_use) = (&plan.fused, &plan.last_use);
    let mut values: Vec<Option<Held>> = (0..graph.nodes().len()).map(|_| None).collect();
    // Values made ahead of their node by an epilogue.
    let mut ready: HashMap<usize, Tensor> = HashMap::new();
    for (i, node) in graph.nodes().iter().enumerate() {
        let out = if let Some(t) = ready.remove(&i) {
            Held::Own(t)
        } else if let Some(chain) = plan.argmins.get(&i) {
            let x = values[node.inputs[0]].as_ref().expect("inputs are computed before use").get();
            let started = std::time::Instant::now();
            let disp = cpu.install(|| soft_argmin_chain(graph, chain, x))?;
            *times.entry("soft_argmin").or_default() += started.elapsed().as_secs_f64();
            ready.insert(*chain.last().expect("chains are not empty"), disp);
            Held::Fused
        } else if fused.contains_key(&i)
            || (plan.yields.contains_key(&i) && !plan.epilogues.contains_key(&i) && !plan.add_relus.contains_key(&i))
        {
            Held::Fused
        } else if let Some(k) = in_place_operand(graph, &plan, &values, i) {
            // An addition at an operand's last use writes into that operand.
            let Some(Held::Own(mut t)) = values[node.inputs[k]].take() else { unreachable!("checked") };
            let other = values[node.inputs[1 - k]].as_ref().expect("inputs are computed before use").get();
            let relu_after = plan.add_relus.get(&i);
            let started = std::time::Instant::now();
            cpu.install(|| elementwise::add_in_place(&mut t, other, relu_after.is_some()))?;
            *times.entry("add").or_default() += started.elapsed().as_secs_f64();
            match relu_after {
                Some(&r) => {
                    ready.insert(r, t);
                    Held::Fused
                }
                None => Held::Own(t),
            }
        } else if let Op::Reshape(shape) = &node.op {
            let src = node.inputs[0];
            // A reshape takes over its input's buffer where this is the input's last use.
            match values[src].take() {
                Some(Held::Own(t)) if last_use[src] == i => Held::Own(t.reshape(shape)),
                held => {
                    let t = held.as_ref().expect("inputs are computed before use").get().clone().reshape(shape);
                    values[src] = held;
                    Held::Own(t)
                }
            }
        } else {
            let get = |v: usize| values[v].as_ref().expect("inputs are computed before use");
            match &node.op {
                Op::Input(name) | Op::Param(name) => Held::Fed(fed(feeds, name, &node.shape, Tensor::shape)?),
                _ => {
                    let args: Vec<&Held> = node.inputs.iter().map(|&v| get(v)).collect();
                    let from = |v: usize| graph.node(v).inputs.iter().map(|&u| get(u).get()).collect::<Vec<_>>();
                    let epilogue =
                        plan.epilogues.get(&i).map(|&(bn, relu)| epilogue(graph, feeds, bn, relu)).transpose()?;
                    let started = std::time::Instant::now();
                    let relu_after = plan.add_relus.contains_key(&i);
                    let made = cpu.install(|| eval(graph, i, &args, &from, epilogue.as_ref(), relu_after))?;
                    *times.entry(node.op.family()).or_default() += started.elapsed().as_secs_f64();
                    let mut made = made.into_iter();
                    let out = made.next().expect("a node makes a value");
                    // The extra values wait for their `Output` nodes.
                    ready.extend(graph.extras(i).into_iter().zip(made));
                    match plan.yields.get(&i) {
                        Some(&last) => {
                            ready.insert(last, out);
                            Held::Fused
                        }
                        None => Held::Own(out),
                    }
                }
            }
        };
        // The inputs at their last use go, and so do those of a fused value read here.
        let mut freed = Vec::new();
        for &v in &node.inputs {
            freed.push(v);
            if fused.contains_key(&v) {
                freed.extend(&graph.node(v).inputs);
            }
        }
        for v in freed {
            if last_use[v] == i {
                values[v] = None;
            }
        }
        // A value nothing reads (a gradient the training does not need) goes at once.
        if last_use[i] != i {
            values[i] = Some(out);
        }
        let flops = graph.node_flops(i);
        if flops > 0.0 {
            done += flops;
            progress(done / total);
        }
    }
    graph
        .outputs()
        .iter()
        .map(|&o| match values[o].take().expect("outputs are kept") {
            Held::Own(t) => Ok(t),
            Held::Fed(t) => Ok(t.clone()),
            Held::Fused => unreachable!("outputs are never fused"),
        })
        .collect()
}

/// The operand (0 or 1) an addition `i` may write into: one of its own, at its last use.
fn in_place_operand(graph: &Graph, plan: &Plan, values: &[Option<Held>], i: usize) -> Option<usize> {
    let node = graph.node(i);
    if !matches!(node.op, Op::Add) || node.inputs[0] == node.inputs[1] {
        return None;
    }
    (0..2).find(|&k| {
        let v = node.inputs[k];
        plan.last_use[v] == i && matches!(values[v], Some(Held::Own(_))) && graph.shape(v) == node.shape
    })
}

/// The disparity of a soft-argmin chain ([`Graph::soft_argmins`]) from `x`, the input of its first
/// node: an up-sampling is done in H and W, and its D axis read plane by plane.
fn soft_argmin_chain(graph: &Graph, chain: &[usize], x: &Tensor) -> Result<Tensor> {
    let last = chain.last().expect("a chain ends with its regression");
    let Op::DisparityRegression(window) = graph.node(*last).op else { unreachable!("chains end with a regression") };
    match &graph.node(chain[0]).op {
        Op::Resize(size) => {
            let (planes, map) = resize::resize_but_depth(x, size)?;
            let [n, _, d, h, w] = *planes.shape() else { unreachable!("one-channel 5D up-sampling") };
            disparity_regression::soft_argmin(&planes.reshape(&[n, d, h, w]), Some(&map), window)
        }
        _ => disparity_regression::soft_argmin(x, None, window),
    }
}

/// The batch norm `bn` (inference, with the ReLU if any) as a per-channel `x·scale + shift`.
fn epilogue(graph: &Graph, feeds: &HashMap<String, Tensor>, bn: usize, relu: Option<usize>) -> Result<Epilogue> {
    let node = graph.node(bn);
    let Op::BatchNorm(p) = node.op else { unreachable!("epilogues are batch norms") };
    let param = |k: usize| {
        let v = graph.node(node.inputs[k]);
        match &v.op {
            Op::Param(name) | Op::Input(name) => fed(feeds, name, &v.shape, Tensor::shape),
            _ => Err(Error::shape("graph", "a batch norm's statistics must be weights")),
        }
    };
    let (g, b, m, v) = (param(1)?.data(), param(2)?.data(), param(3)?.data(), param(4)?.data());
    let scale: Vec<f32> = (0..g.len()).map(|c| g[c] / crate::batch_norm::inference_std(m[c], v[c], p.eps)).collect();
    let shift = (0..g.len()).map(|c| b[c] - m[c] * scale[c]).collect();
    Ok(Epilogue { scale, shift, relu: relu.is_some() })
}

/// The values of node `i` from its inputs; `from(v)` gives the inputs of a fused value `v`; a
/// convolution or an SGA applies `epilogue` as it writes; an addition `relu_after` is followed by
/// its ReLU.
fn eval<'a>(
    graph: &Graph,
    i: usize,
    args: &[&Held],
    from: &(dyn Fn(usize) -> Vec<&'a Tensor> + Sync),
    epilogue: Option<&Epilogue>,
    relu_after: bool,
) -> Result<Vec<Tensor>> {
    let node = graph.node(i);
    let a = |k: usize| args[k].get();
    Ok(match &node.op {
        Op::Conv(p) => vec![match args[0] {
            Held::Fused => {
                let v = node.inputs[0];
                let parts = from(v);
                match graph.node(v).op {
                    Op::CostVolume(planes) => {
                        cost_volume_conv::conv_of_cost_volume(parts[0], parts[1], planes, a(1), *p, epilogue)?
                    }
                    _ => conv::conv_with(&Source::Concat(parts), a(1), *p, epilogue)?,
                }
            }
            _ => conv::conv_with(&Source::Dense(a(0)), a(1), *p, epilogue)?,
        }],
        Op::ConvTranspose(p) if epilogue.is_some() => {
            vec![conv_transpose::conv_transpose_with(a(0), a(1), *p, epilogue)?]
        }
        Op::Sga if epilogue.is_some() => vec![sga::sga_inference(a(0), a(1), epilogue)?],
        Op::Add if relu_after => vec![elementwise::add_relu(a(0), a(1))?],
        _ => kernels::eval(&mut CpuKernels, graph, i, &args.iter().map(|h| h.get()).collect::<Vec<_>>())?,
    })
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
        CpuExecutor { cpu: Cpu::new(threads), weights: HashMap::new(), peak: 0 }
    }
}

impl Executor for CpuExecutor {
    fn name(&self) -> String {
        format!("native CPU ({} threads)", self.cpu.threads())
    }

    fn load(&mut self, weights: &HashMap<String, Tensor>) -> Result<()> {
        self.weights.extend(weights.iter().map(|(k, t)| (k.clone(), t.clone())));
        Ok(())
    }

    fn run(
        &mut self,
        graph: &Graph,
        inputs: &HashMap<String, Tensor>,
        progress: Option<&mut dyn FnMut(f64)>,
    ) -> Result<Vec<Tensor>> {
        self.weights.extend(inputs.iter().map(|(k, t)| (k.clone(), t.clone())));
        let out = run(&self.cpu, graph, &self.weights, progress.unwrap_or(&mut |_| {}));
        for k in inputs.keys() {
            self.weights.remove(k);
        }
        self.peak = self.peak.max(planned_peak(graph, self.cpu.threads()));
        out
    }

    /// The planned peak of the largest run so far (values and working memory, weights excluded).
    fn peak_bytes(&self) -> Option<u64> {
        Some(self.peak)
    }
}
