//! Fusions as graph rewrites: chains of ops that a backend may compute as one, replaced by one
//! [`Op::Fused`] node each. Every fused op has a default in [`crate::kernels::Kernels`] that runs
//! the plain ops, so any backend runs a rewritten graph correctly; a backend overrides the ones
//! it computes faster (the native CPU backend all of them, the GPU the convolutions of a cost
//! volume or a concatenation, which then never exist whole).

use crate::graph::{Graph, Node, Value};
use crate::ops::Op;
use crate::{BatchNormParams, ConvParams};
use std::collections::HashMap;

/// What a fused convolution reads, in its first inputs: one tensor, the parts of a
/// concatenation along channels, or the left and right features of a cost volume.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Source {
    Dense,
    Concat(usize),
    CostVolume(usize),
}

impl Source {
    /// How many inputs the source takes.
    pub fn inputs(&self) -> usize {
        match self {
            Source::Dense => 1,
            Source::Concat(parts) => *parts,
            Source::CostVolume(_) => 2,
        }
    }
}

/// An inference batch norm, and the ReLU after it if `relu`, applied to an op's output as it is
/// written; its four statistics are the fused node's last inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Epilogue {
    pub bn: BatchNormParams,
    pub relu: bool,
}

/// Several ops as one. Inference only: nothing differentiates a rewritten graph.
#[derive(Clone, Debug, PartialEq)]
pub enum Fused {
    /// A convolution of `source` (its inputs, then the weight), then the epilogue if any.
    Conv { conv: ConvParams, source: Source, epilogue: Option<Epilogue> },
    /// A transposed convolution (x, weight), then the epilogue.
    ConvTranspose { conv: ConvParams, epilogue: Epilogue },
    /// SGA (cost, guidance), then the epilogue.
    Sga { epilogue: Epilogue },
    /// `max(a + b, 0)`.
    AddRelu,
    /// The disparity regression (over `window` planes around the most probable one, or all) of
    /// the softmin of x, after a one-channel trilinear up-sampling of x to `resize` (then
    /// reshaped to (N, D, H, W)) if any: the probabilities and the up-sampled volume are never
    /// built.
    SoftArgmin { resize: Option<Vec<usize>>, window: Option<usize> },
    /// As `SoftArgmin`, the disparity confidence (x, disparities) of those probabilities instead.
    SoftConfidence { resize: Option<Vec<usize>>, radius: usize },
}

impl Fused {
    pub fn family(&self) -> &'static str {
        match self {
            Fused::Conv { .. } => "conv",
            Fused::ConvTranspose { .. } => "conv_transpose",
            Fused::Sga { .. } => "sga",
            Fused::AddRelu => "add",
            Fused::SoftArgmin { .. } => "soft_argmin",
            Fused::SoftConfidence { .. } => "soft_confidence",
        }
    }
}

/// Which rewrites a backend wants.
#[derive(Clone, Copy, Debug, Default)]
pub struct Fusions {
    /// Cost volumes and concatenations read by one convolution (`sources`).
    pub sources: bool,
    /// Batch norms and ReLUs after a convolution or an SGA (`epilogues`).
    pub epilogues: bool,
    /// ReLUs of additions (`add_relus`).
    pub add_relus: bool,
    /// Softmins and their regressions (`soft_argmins`).
    pub soft_argmins: bool,
}

impl Fusions {
    pub const NONE: Fusions = Fusions { sources: false, epilogues: false, add_relus: false, soft_argmins: false };
    pub const ALL: Fusions = Fusions { sources: true, epilogues: true, add_relus: true, soft_argmins: true };
}

/// A graph as a backend runs it, and the FLOPs of each of its nodes (a fused node's are those of
/// the ops it replaces, so that progress is told as for the plain graph).
pub struct Plan {
    pub graph: Graph,
    pub flops: Vec<f64>,
}

/// `graph` with the chains `fusions` asks for replaced by fused nodes, each placed where its last
/// op was (so that all its inputs exist) and making that op's value.
pub fn rewrite(graph: &Graph, fusions: Fusions) -> Plan {
    let sources = if fusions.sources { sources(graph) } else { HashMap::new() };
    let epilogues = if fusions.epilogues { epilogues(graph) } else { HashMap::new() };
    let add_relus = if fusions.add_relus { add_relus(graph) } else { HashMap::new() };
    let argmins = if fusions.soft_argmins { soft_argmins(graph) } else { HashMap::new() };
    // Each chain's ops, by the op that ends it (and makes the value the fused node makes).
    let mut chains: HashMap<Value, Vec<Value>> = HashMap::new();
    for (&c, &(bn, relu)) in &epilogues {
        let mut chain = vec![c, bn];
        chain.extend(relu);
        chains.insert(*chain.last().expect("a chain"), chain);
    }
    for (&a, &r) in &add_relus {
        chains.insert(r, vec![a, r]);
    }
    for chain in argmins.values() {
        chains.insert(*chain.last().expect("a chain"), chain.clone());
    }
    let inside: std::collections::HashSet<Value> =
        chains.values().flat_map(|c| c[..c.len() - 1].iter().copied()).chain(sources.keys().copied()).collect();

    let mut out = Graph::default();
    let mut flops = Vec::new();
    // Each value of `graph` as a value of the rewritten graph.
    let mut new: Vec<Option<Value>> = vec![None; graph.nodes().len()];
    for (i, node) in graph.nodes().iter().enumerate() {
        if inside.contains(&i) {
            continue;
        }
        let (op, old_inputs, cost) = match chains.get(&i) {
            Some(chain) => fused(graph, chain, &sources),
            None if matches!(node.op, Op::Conv(_)) && sources.contains_key(&node.inputs[0]) => {
                fused(graph, &[i], &sources)
            }
            None => (node.op.clone(), node.inputs.clone(), graph.node_flops(i)),
        };
        let inputs = old_inputs.iter().map(|&v| new[v].expect("inputs come first")).collect();
        new[i] = Some(out.push_node(Node { op, inputs, shape: node.shape.clone() }));
        flops.push(cost);
    }
    out.set_outputs(&graph.outputs().iter().map(|&o| new[o].expect("outputs are made")).collect::<Vec<_>>());
    Plan { graph: out, flops }
}

/// Cost volumes and concatenations whose only reader is a convolution, as its input: every
/// executor reads them chunk by chunk (GPU) or row by row (CPU), so they never exist whole. At
/// 1/3 resolution both are 64-channel volumes, larger than one GPU buffer at Middlebury sizes.
/// Maps each such node to its convolution.
fn sources(graph: &Graph) -> HashMap<Value, Value> {
    let readers = graph.readers();
    graph
        .nodes()
        .iter()
        .enumerate()
        .filter(|(i, n)| matches!(n.op, Op::CostVolume(_) | Op::Concat) && !graph.outputs().contains(i))
        .filter_map(|(i, _)| match readers.get(&i).map(Vec::as_slice) {
            Some(&[j]) if matches!(graph.node(j).op, Op::Conv(_)) && graph.node(j).inputs[0] == i => Some((i, j)),
            _ => None,
        })
        .collect()
}

/// Inference batch norms (each with the ReLU after it, if any) that only post-process the
/// output of a (transposed) convolution or an SGA: an executor may apply them to that output
/// as it writes it, so that neither intermediate exists. Maps the producer to the batch norm
/// and the ReLU.
fn epilogues(graph: &Graph) -> HashMap<Value, (Value, Option<Value>)> {
    let readers = graph.readers();
    let only = |v: Value| match readers.get(&v).map(Vec::as_slice) {
        Some(&[j]) if !graph.outputs().contains(&v) && graph.node(j).inputs[0] == v => Some(j),
        _ => None,
    };
    let mut out = HashMap::new();
    for (c, n) in graph.nodes().iter().enumerate() {
        if !matches!(n.op, Op::Conv(_) | Op::ConvTranspose(_) | Op::Sga) {
            continue;
        }
        if let Some(bn) = only(c).filter(|&b| matches!(graph.node(b).op, Op::BatchNorm(_))) {
            let relu = only(bn).filter(|&r| matches!(graph.node(r).op, Op::Relu));
            out.insert(c, (bn, relu));
        }
    }
    out
}

/// Additions whose only reader is a ReLU: an executor may compute `max(a + b, 0)` at once.
/// Maps the addition to the ReLU.
fn add_relus(graph: &Graph) -> HashMap<Value, Value> {
    let readers = graph.readers();
    graph
        .nodes()
        .iter()
        .enumerate()
        .filter(|(a, n)| matches!(n.op, Op::Add) && !graph.outputs().contains(a))
        .filter_map(|(a, _)| match readers.get(&a).map(Vec::as_slice) {
            Some(&[r]) if matches!(graph.node(r).op, Op::Relu) => Some((a, r)),
            _ => None,
        })
        .collect()
}

/// Disparity regressions (and confidences) of a softmin that only they read, and of a one-channel
/// trilinear up-sampling (reshaped to (N, D, H, W)) that only the softmin reads, if there is one:
/// an executor may compute the disparity (or its confidence) directly, never building the
/// probabilities (or the full-resolution volume). Maps the chain's first node to its nodes, the
/// regression last.
fn soft_argmins(graph: &Graph) -> HashMap<Value, Vec<Value>> {
    let readers = graph.readers();
    let only = |v: Value| match readers.get(&v).map(Vec::as_slice) {
        Some(&[j]) if !graph.outputs().contains(&v) => Some(j),
        _ => None,
    };
    let mut out = HashMap::new();
    for (r, n) in graph.nodes().iter().enumerate() {
        let s = n.inputs.first().copied();
        let Some(s) = s.filter(|_| matches!(n.op, Op::DisparityRegression(_) | Op::DisparityConfidence(_))) else {
            continue;
        };
        if !matches!(graph.node(s).op, Op::Softmin) || only(s) != Some(r) {
            continue;
        }
        let q = graph.node(s).inputs[0];
        let upsampled = (matches!(graph.node(q).op, Op::Reshape(_)) && only(q) == Some(s))
            .then(|| graph.node(q).inputs[0])
            .filter(|&z| matches!(graph.node(z).op, Op::Resize(_)) && only(z) == Some(q))
            .filter(|&z| matches!(*graph.shape(graph.node(z).inputs[0]), [_, 1, _, _, _]));
        match upsampled {
            Some(z) => out.insert(z, vec![z, q, s, r]),
            None => out.insert(s, vec![s, r]),
        };
    }
    out
}

/// The fused op of `chain` (its nodes in order), its inputs in `graph` and its FLOPs.
fn fused(graph: &Graph, chain: &[Value], sources: &HashMap<Value, Value>) -> (Op, Vec<Value>, f64) {
    let node = |v: Value| graph.node(v);
    let cost = chain.iter().map(|&v| graph.node_flops(v)).sum::<f64>();
    let first = node(chain[0]);
    let epilogue = || {
        let Op::BatchNorm(bn) = node(chain[1]).op else { unreachable!("an epilogue starts with a batch norm") };
        (Epilogue { bn, relu: chain.len() == 3 }, node(chain[1]).inputs[1..].to_vec())
    };
    let (op, inputs) = match &first.op {
        Op::Conv(conv) => {
            let x = first.inputs[0];
            let (source, mut inputs) = match sources.get(&x).map(|_| &node(x).op) {
                Some(Op::CostVolume(planes)) => (Source::CostVolume(*planes), node(x).inputs.clone()),
                Some(_) => (Source::Concat(node(x).inputs.len()), node(x).inputs.clone()),
                None => (Source::Dense, vec![x]),
            };
            inputs.push(first.inputs[1]);
            let epilogue = (chain.len() > 1).then(|| {
                let (e, stats) = epilogue();
                inputs.extend(stats);
                e
            });
            (Fused::Conv { conv: *conv, source, epilogue }, inputs)
        }
        Op::ConvTranspose(conv) => {
            let (epilogue, stats) = epilogue();
            (Fused::ConvTranspose { conv: *conv, epilogue }, [first.inputs.clone(), stats].concat())
        }
        Op::Sga => {
            let (epilogue, stats) = epilogue();
            (Fused::Sga { epilogue }, [first.inputs.clone(), stats].concat())
        }
        Op::Add => (Fused::AddRelu, first.inputs.clone()),
        Op::Resize(_) | Op::Softmin => {
            let last = node(chain[chain.len() - 1]);
            let resize = match &first.op {
                Op::Resize(size) => Some(size.clone()),
                _ => None,
            };
            match last.op {
                Op::DisparityRegression(window) => (Fused::SoftArgmin { resize, window }, first.inputs.clone()),
                Op::DisparityConfidence(radius) => {
                    (Fused::SoftConfidence { resize, radius }, vec![first.inputs[0], last.inputs[1]])
                }
                _ => unreachable!("a soft argmin ends with its regression or confidence"),
            }
        }
        op => unreachable!("no fusion starts with {}", op.family()),
    };
    (Op::Fused(op), inputs, cost)
}
