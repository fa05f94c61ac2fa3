//! A model as a graph of ops over shaped values, written once and run by either executor (the CPU
//! reference or the GPU). Every node makes one value; node ids are value ids, in a valid order.
//! Shapes are inferred when a node is added, so a graph that builds is a graph that runs.

use crate::fusion::Fused;
use crate::{shapes, BatchNormParams, ConvGeometry, ConvParams, Error, Result};
use std::collections::HashMap;

pub type Value = usize;

/// The tensor fed for input or weight `name`, checked against the shape the graph expects;
/// `shape_of` reads the shape of a backend's tensor.
pub fn fed<'a, T>(
    feeds: &'a HashMap<String, T>,
    name: &str,
    want: &[usize],
    shape_of: impl Fn(&T) -> &[usize],
) -> Result<&'a T> {
    let t = feeds.get(name).ok_or_else(|| Error::shape("graph", format!("nothing given for {name}")))?;
    if shape_of(t) != want {
        return Err(Error::shape("graph", format!("{name} is {:?}, expected {want:?}", shape_of(t))));
    }
    Ok(t)
}

#[derive(Clone, Debug, PartialEq)]
pub enum Op {
    /// An input given at run time (the left or right image).
    Input(String),
    /// A weight, found by its (official) name.
    Param(String),
    /// x, weight (Co, Ci, k…)
    Conv(ConvParams),
    /// x, weight (Ci, Co, k…)
    ConvTranspose(ConvParams),
    /// x, weight, bias, running mean, running var: inference with running statistics.
    BatchNorm(BatchNormParams),
    Relu,
    Add,
    /// Multiplication by a constant (its own gradient's op).
    Scale(f64),
    /// Along channels.
    Concat,
    /// Bilinear / trilinear to this spatial size.
    Resize(Vec<usize>),
    /// left, right features → (N, 2C, planes, H, W)
    CostVolume(usize),
    L1Normalize(usize),
    /// cost, normalized guidance (N, 20C, H, W)
    Sga,
    /// x (N, D, H, W), normalized filters (N, 75, H, W)
    Lga,
    Softmin,
    /// `Σ d·p_d` over every plane, or with `Some(k)` over the 2k + 1 planes around the most
    /// probable one (the first, on ties), renormalized: an inference-only sharpening, since a
    /// distribution with two modes (depth edges) otherwise regresses to a disparity between them.
    DisparityRegression(Option<usize>),
    /// The same values under another shape.
    Reshape(Vec<usize>),

    // Training. A node that makes several values is followed at once by an `Output(k)` node for
    // each value after its first.
    /// Extra value `k` (1, 2, …) of the node it reads, made by that node.
    Output(usize),
    /// As `BatchNorm`, with the batch's statistics (biased variance); values 1 and 2 are the running
    /// mean and variance updated with the momentum.
    BatchNormTrain(BatchNormParams),
    /// As `Sga`; value 1 is the direction (0..4, as f32) that won each element, for the backward.
    SgaTrain,
    /// prediction, target → [mean smooth L1 over valid pixels (0 < target < max), their count].
    SmoothL1 {
        max_disp: f64,
    },

    // Backward: each makes the gradients of one forward op from its output gradient `gy`.
    /// weight, gy → input gradient.
    ConvBackwardInput(ConvParams),
    /// x, weight, gy → weight gradient.
    ConvBackwardWeight(ConvParams),
    /// weight, gy → input gradient.
    ConvTransposeBackwardInput(ConvParams),
    /// x, weight, gy → weight gradient.
    ConvTransposeBackwardWeight(ConvParams),
    /// x, weight, bias, running mean, running var, gy → input gradient; values 1 and 2: γ and β.
    BatchNormTrainBackward(BatchNormParams),
    /// x, gy
    ReluBackward,
    /// gy → the gradient of the first part; value k: of part k.
    ConcatBackward,
    /// gy → the gradient of the resized input.
    ResizeBackward,
    /// gy → left features; value 1: right features.
    CostVolumeBackward,
    /// x, gy
    L1NormalizeBackward(usize),
    /// cost, guidance, winning directions, gy → cost; value 1: guidance.
    SgaBackward,
    /// x, filters, gy → x; value 1: filters.
    LgaBackward,
    /// probabilities (the softmin's output), gy
    SoftminBackward,
    /// gy → probabilities.
    DisparityRegressionBackward,
    /// prediction, target, [`Op::SmoothL1`]'s output → prediction, for the loss scaled by `weight`.
    SmoothL1Backward {
        max_disp: f64,
        weight: f64,
    },

    /// Several inference ops as one, made by a rewrite ([`crate::fusion`]).
    Fused(Fused),
}

impl Op {
    /// The op family's name, as its modules are named ("conv", "sga", …).
    pub fn family(&self) -> &'static str {
        match self {
            Op::Input(_) => "input",
            Op::Param(_) => "param",
            Op::Conv(_) => "conv",
            Op::ConvTranspose(_) => "conv_transpose",
            Op::BatchNorm(_) => "batch_norm",
            Op::Relu => "relu",
            Op::Add => "add",
            Op::Scale(_) => "scale",
            Op::Concat => "concat",
            Op::Resize(_) => "resize",
            Op::CostVolume(_) => "cost_volume",
            Op::L1Normalize(_) => "l1_normalize",
            Op::Sga => "sga",
            Op::Lga => "lga",
            Op::Softmin => "softmin",
            Op::DisparityRegression(_) => "disparity_regression",
            Op::Reshape(_) => "reshape",
            Op::Output(_) => "output",
            Op::BatchNormTrain(_) | Op::BatchNormTrainBackward(_) => "batch_norm",
            Op::SgaTrain | Op::SgaBackward => "sga",
            Op::SmoothL1 { .. } | Op::SmoothL1Backward { .. } => "smooth_l1",
            Op::ConvBackwardInput(_) | Op::ConvBackwardWeight(_) => "conv",
            Op::ConvTransposeBackwardInput(_) | Op::ConvTransposeBackwardWeight(_) => "conv_transpose",
            Op::ReluBackward => "relu",
            Op::ConcatBackward => "concat",
            Op::ResizeBackward => "resize",
            Op::CostVolumeBackward => "cost_volume",
            Op::L1NormalizeBackward(_) => "l1_normalize",
            Op::LgaBackward => "lga",
            Op::SoftminBackward => "softmin",
            Op::DisparityRegressionBackward => "disparity_regression",
            Op::Fused(f) => f.family(),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Node {
    pub op: Op,
    pub inputs: Vec<Value>,
    pub shape: Vec<usize>,
}

#[derive(Clone, Debug, Default)]
pub struct Graph {
    nodes: Vec<Node>,
    outputs: Vec<Value>,
}

impl Graph {
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    pub fn node(&self, v: Value) -> &Node {
        &self.nodes[v]
    }

    pub fn shape(&self, v: Value) -> &[usize] {
        &self.nodes[v].shape
    }

    pub fn outputs(&self) -> &[Value] {
        &self.outputs
    }

    pub fn set_outputs(&mut self, outputs: &[Value]) {
        self.outputs = outputs.to_vec();
    }

    /// The `(name, shape)` of every weight, in the order the graph first uses them.
    pub fn params(&self) -> Vec<(&str, &[usize])> {
        self.nodes
            .iter()
            .filter_map(|n| match &n.op {
                Op::Param(name) => Some((name.as_str(), n.shape.as_slice())),
                _ => None,
            })
            .collect()
    }

    /// For every value, the index of the last node that reads it (outputs live to the end).
    pub fn last_uses(&self) -> Vec<usize> {
        let mut last: Vec<usize> = (0..self.nodes.len()).collect();
        for (i, n) in self.nodes.iter().enumerate() {
            for &v in &n.inputs {
                last[v] = i;
            }
        }
        for &o in &self.outputs {
            last[o] = usize::MAX;
        }
        last
    }

    /// Cost volumes and concatenations whose only reader is a convolution, as its input: every
    /// executor reads them chunk by chunk (GPU) or row by row (CPU), so they never exist whole. At
    /// 1/3 resolution both are 64-channel volumes, larger than one GPU buffer at Middlebury sizes.
    /// Maps each such node to its convolution.
    pub fn fused_into_conv(&self) -> HashMap<Value, Value> {
        let readers = self.readers();
        self.nodes
            .iter()
            .enumerate()
            .filter(|(i, n)| matches!(n.op, Op::CostVolume(_) | Op::Concat) && !self.outputs.contains(i))
            .filter_map(|(i, _)| match readers.get(&i).map(Vec::as_slice) {
                Some(&[j]) if matches!(self.nodes[j].op, Op::Conv(_)) && self.nodes[j].inputs[0] == i => Some((i, j)),
                _ => None,
            })
            .collect()
    }

    /// Inference batch norms (each with the ReLU after it, if any) that only post-process the
    /// output of a (transposed) convolution or an SGA: an executor may apply them to that output
    /// as it writes it, so that neither intermediate exists. Maps the producer to the batch norm
    /// and the ReLU.
    pub fn epilogues(&self) -> HashMap<Value, (Value, Option<Value>)> {
        let readers = self.readers();
        let only = |v: Value| match readers.get(&v).map(Vec::as_slice) {
            Some(&[j]) if !self.outputs.contains(&v) && self.nodes[j].inputs[0] == v => Some(j),
            _ => None,
        };
        let mut out = HashMap::new();
        for (c, n) in self.nodes.iter().enumerate() {
            if !matches!(n.op, Op::Conv(_) | Op::ConvTranspose(_) | Op::Sga) {
                continue;
            }
            if let Some(bn) = only(c).filter(|&b| matches!(self.nodes[b].op, Op::BatchNorm(_))) {
                let relu = only(bn).filter(|&r| matches!(self.nodes[r].op, Op::Relu));
                out.insert(c, (bn, relu));
            }
        }
        out
    }

    /// Additions whose only reader is a ReLU: an executor may compute `max(a + b, 0)` at once.
    /// Maps the addition to the ReLU.
    pub fn add_relus(&self) -> HashMap<Value, Value> {
        let readers = self.readers();
        self.nodes
            .iter()
            .enumerate()
            .filter(|(a, n)| matches!(n.op, Op::Add) && !self.outputs.contains(a))
            .filter_map(|(a, _)| match readers.get(&a).map(Vec::as_slice) {
                Some(&[r]) if matches!(self.nodes[r].op, Op::Relu) => Some((a, r)),
                _ => None,
            })
            .collect()
    }

    /// Disparity regressions of a softmin that only they read, and of a one-channel trilinear
    /// up-sampling (reshaped to (N, D, H, W)) that only the softmin reads, if there is one: an
    /// executor may compute the disparity directly, never building the probabilities (or the
    /// full-resolution volume). Maps the chain's first node to its nodes, the regression last.
    pub fn soft_argmins(&self) -> HashMap<Value, Vec<Value>> {
        let readers = self.readers();
        let only = |v: Value| match readers.get(&v).map(Vec::as_slice) {
            Some(&[j]) if !self.outputs.contains(&v) => Some(j),
            _ => None,
        };
        let mut out = HashMap::new();
        for (r, n) in self.nodes.iter().enumerate() {
            let s = n.inputs.first().copied();
            let Some(s) = s.filter(|_| matches!(n.op, Op::DisparityRegression(_))) else { continue };
            if !matches!(self.nodes[s].op, Op::Softmin) || only(s) != Some(r) {
                continue;
            }
            let q = self.nodes[s].inputs[0];
            let upsampled = (matches!(self.nodes[q].op, Op::Reshape(_)) && only(q) == Some(s))
                .then(|| self.nodes[q].inputs[0])
                .filter(|&z| matches!(self.nodes[z].op, Op::Resize(_)) && only(z) == Some(q))
                .filter(|&z| matches!(*self.shape(self.nodes[z].inputs[0]), [_, 1, _, _, _]));
            match upsampled {
                Some(z) => out.insert(z, vec![z, q, s, r]),
                None => out.insert(s, vec![s, r]),
            };
        }
        out
    }

    /// The nodes that read each value, in order.
    fn readers(&self) -> HashMap<Value, Vec<Value>> {
        let mut readers: HashMap<Value, Vec<Value>> = HashMap::new();
        for (j, n) in self.nodes.iter().enumerate() {
            for &v in &n.inputs {
                readers.entry(v).or_default().push(j);
            }
        }
        readers
    }

    /// [`Graph::last_uses`] where the inputs of each fused value (see [`Graph::fused_into_conv`])
    /// live until its convolution.
    pub fn last_uses_fused(&self, fused: &HashMap<Value, Value>) -> Vec<usize> {
        let mut last = self.last_uses();
        for (&v, &conv) in fused {
            for &i in &self.nodes[v].inputs {
                last[i] = last[i].max(conv);
            }
        }
        last
    }

    /// Floating-point operations of one run: 2 per multiply-add of the (transposed) convolutions,
    /// and the few per element of the other ops (SGA: 4 directions × 10; LGA: 75 taps × 2).
    pub fn flops(&self) -> f64 {
        (0..self.nodes.len()).map(|i| self.node_flops(i)).sum()
    }

    /// The share of [`Graph::flops`] of node `v`.
    pub fn node_flops(&self, v: Value) -> f64 {
        let numel = |v: Value| self.shape(v).iter().product::<usize>() as f64;
        let n = &self.nodes[v];
        match n.op {
            Op::Conv(_) => {
                let w = self.shape(n.inputs[1]);
                2.0 * numel(v) * w[1..].iter().product::<usize>() as f64
            }
            Op::ConvTranspose(_) => {
                let w = self.shape(n.inputs[1]);
                2.0 * numel(n.inputs[0]) * (w[1] * w[2..].iter().product::<usize>()) as f64
            }
            // A gradient of a (transposed) convolution costs what its forward does: 2 per tap of
            // every element of the small side (a convolution's output, a transposed one's input).
            Op::ConvBackwardInput(_) | Op::ConvBackwardWeight(_) => {
                let (w, gy) = (n.inputs[n.inputs.len() - 2], n.inputs[n.inputs.len() - 1]);
                2.0 * numel(gy) * self.shape(w)[1..].iter().product::<usize>() as f64
            }
            Op::ConvTransposeBackwardInput(_) | Op::ConvTransposeBackwardWeight(_) => {
                let w = n.inputs[n.inputs.len() - 2];
                let small = if matches!(n.op, Op::ConvTransposeBackwardInput(_)) { v } else { n.inputs[0] };
                2.0 * numel(small) * self.shape(w)[1..].iter().product::<usize>() as f64
            }
            Op::Sga | Op::SgaTrain => 40.0 * numel(v),
            Op::SgaBackward => 120.0 * numel(v),
            Op::Lga => 150.0 * numel(v),
            Op::LgaBackward => 300.0 * numel(v),
            Op::Resize(_) => 16.0 * numel(v),
            Op::BatchNorm(_) | Op::Softmin | Op::L1Normalize(_) | Op::DisparityRegression(_) => {
                4.0 * numel(n.inputs[0])
            }
            Op::BatchNormTrain(_) | Op::BatchNormTrainBackward(_) => 8.0 * numel(n.inputs[0]),
            Op::SoftminBackward | Op::L1NormalizeBackward(_) | Op::DisparityRegressionBackward => 4.0 * numel(v),
            Op::ResizeBackward => 16.0 * numel(n.inputs[0]),
            Op::Relu | Op::Add | Op::Scale(_) | Op::ReluBackward => numel(v),
            _ => 0.0,
        }
    }

    /// Appends `node` as it is (for rewrites, whose nodes were checked when first built).
    pub(crate) fn push_node(&mut self, node: Node) -> Value {
        self.nodes.push(node);
        self.nodes.len() - 1
    }

    fn push(&mut self, op: Op, inputs: &[Value], shape: Vec<usize>) -> Value {
        self.push_node(Node { op, inputs: inputs.to_vec(), shape })
    }

    /// A node making one value per shape: the node itself, then an `Output(k)` node for each after
    /// the first.
    fn push_multi(&mut self, op: Op, inputs: &[Value], shapes: Vec<Vec<usize>>) -> Vec<Value> {
        let mut shapes = shapes.into_iter();
        let first = self.push(op, inputs, shapes.next().expect("a node makes a value"));
        let mut values = vec![first];
        values.extend(shapes.enumerate().map(|(k, s)| self.push(Op::Output(k + 1), &[first], s)));
        values
    }

    /// The `Output` nodes of node `v`'s extra values, in order (none for a node of one value).
    pub fn extras(&self, v: Value) -> Vec<Value> {
        (v + 1..self.nodes.len())
            .take_while(|&u| matches!(self.nodes[u].op, Op::Output(_)) && self.nodes[u].inputs[0] == v)
            .collect()
    }

    /// The channels of each part a [`Op::ConcatBackward`] node `v` splits its gradient into.
    pub fn part_channels(&self, v: Value) -> Vec<usize> {
        std::iter::once(v).chain(self.extras(v)).map(|u| self.shape(u)[1]).collect()
    }

    /// A backward node (see [`Op`]) making values of `shapes`: the gradients of a forward node's
    /// inputs, whose shapes the caller takes from that node.
    pub fn gradient(&mut self, op: Op, inputs: &[Value], shapes: Vec<Vec<usize>>) -> Vec<Value> {
        self.push_multi(op, inputs, shapes)
    }

    pub fn input(&mut self, name: &str, shape: &[usize]) -> Value {
        self.push(Op::Input(name.into()), &[], shape.to_vec())
    }

    pub fn param(&mut self, name: &str, shape: &[usize]) -> Value {
        self.push(Op::Param(name.into()), &[], shape.to_vec())
    }

    pub fn conv(&mut self, x: Value, w: Value, p: ConvParams) -> Result<Value> {
        let g = ConvGeometry::conv(self.shape(x), self.shape(w), p)?;
        let shape = g.out_shape(self.shape(x).len());
        Ok(self.push(Op::Conv(p), &[x, w], shape))
    }

    pub fn conv_transpose(&mut self, x: Value, w: Value, p: ConvParams) -> Result<Value> {
        let g = ConvGeometry::conv_transpose(self.shape(x), self.shape(w), p)?;
        let shape = g.out_shape(self.shape(x).len());
        Ok(self.push(Op::ConvTranspose(p), &[x, w], shape))
    }

    /// `stats` are weight, bias, running mean and running var.
    pub fn batch_norm(&mut self, x: Value, stats: [Value; 4], p: BatchNormParams) -> Result<Value> {
        let names = ["weight", "bias", "running_mean", "running_var"];
        let per_channel: Vec<(&str, &[usize])> = names.iter().zip(stats).map(|(n, v)| (*n, self.shape(v))).collect();
        shapes::batch_norm(self.shape(x), &per_channel)?;
        let shape = self.shape(x).to_vec();
        Ok(self.push(Op::BatchNorm(p), &[x, stats[0], stats[1], stats[2], stats[3]], shape))
    }

    /// Training-mode batch norm: the output, and the updated running mean and variance.
    pub fn batch_norm_train(&mut self, x: Value, stats: [Value; 4], p: BatchNormParams) -> Result<[Value; 3]> {
        let y = self.batch_norm(x, stats, p)?;
        self.nodes[y].op = Op::BatchNormTrain(p);
        let c = vec![self.shape(x)[1]];
        let extra: Vec<Value> = (1..=2).map(|k| self.push(Op::Output(k), &[y], c.clone())).collect();
        Ok([y, extra[0], extra[1]])
    }

    /// Training-mode SGA: the output and the winning direction of each element.
    pub fn sga_train(&mut self, cost: Value, guidance: Value) -> Result<[Value; 2]> {
        let y = self.sga(cost, guidance)?;
        self.nodes[y].op = Op::SgaTrain;
        let mask = self.push(Op::Output(1), &[y], self.shape(cost).to_vec());
        Ok([y, mask])
    }

    /// The official loss of `pred` against `target` (same shape): [mean, count of valid pixels].
    pub fn smooth_l1(&mut self, pred: Value, target: Value, max_disp: f64) -> Result<Value> {
        shapes::same_shape("smooth_l1", "prediction and target", self.shape(pred), self.shape(target))?;
        Ok(self.push(Op::SmoothL1 { max_disp }, &[pred, target], vec![2]))
    }

    pub fn relu(&mut self, x: Value) -> Value {
        let shape = self.shape(x).to_vec();
        self.push(Op::Relu, &[x], shape)
    }

    pub fn scale(&mut self, x: Value, factor: f64) -> Value {
        let shape = self.shape(x).to_vec();
        self.push(Op::Scale(factor), &[x], shape)
    }

    pub fn add(&mut self, a: Value, b: Value) -> Result<Value> {
        shapes::same_shape("add", "operands", self.shape(a), self.shape(b))?;
        let shape = self.shape(a).to_vec();
        Ok(self.push(Op::Add, &[a, b], shape))
    }

    pub fn concat(&mut self, parts: &[Value]) -> Result<Value> {
        let shape = shapes::concat(&parts.iter().map(|&p| self.shape(p)).collect::<Vec<_>>())?;
        Ok(self.push(Op::Concat, parts, shape))
    }

    pub fn resize(&mut self, x: Value, size: &[usize]) -> Result<Value> {
        shapes::resize(self.shape(x), size)?;
        let mut shape = self.shape(x)[..2].to_vec();
        shape.extend_from_slice(size);
        Ok(self.push(Op::Resize(size.to_vec()), &[x], shape))
    }

    pub fn cost_volume(&mut self, left: Value, right: Value, planes: usize) -> Result<Value> {
        let [n, c, h, w] = shapes::cost_volume(self.shape(left), self.shape(right))?;
        Ok(self.push(Op::CostVolume(planes), &[left, right], vec![n, 2 * c, planes, h, w]))
    }

    pub fn l1_normalize(&mut self, x: Value, axis: usize) -> Result<Value> {
        shapes::around_axis("l1_normalize", self.shape(x), axis)?;
        let shape = self.shape(x).to_vec();
        Ok(self.push(Op::L1Normalize(axis), &[x], shape))
    }

    pub fn sga(&mut self, cost: Value, guidance: Value) -> Result<Value> {
        shapes::sga(self.shape(cost), self.shape(guidance))?;
        let shape = self.shape(cost).to_vec();
        Ok(self.push(Op::Sga, &[cost, guidance], shape))
    }

    pub fn lga(&mut self, x: Value, filters: Value) -> Result<Value> {
        shapes::lga(self.shape(x), self.shape(filters))?;
        let shape = self.shape(x).to_vec();
        Ok(self.push(Op::Lga, &[x, filters], shape))
    }

    pub fn softmin(&mut self, x: Value) -> Result<Value> {
        shapes::around_axis("softmin", self.shape(x), 1)?;
        let shape = self.shape(x).to_vec();
        Ok(self.push(Op::Softmin, &[x], shape))
    }

    /// See [`Op::DisparityRegression`] for `window`.
    pub fn disparity_regression(&mut self, p: Value, window: Option<usize>) -> Result<Value> {
        let [n, _, h, w] = shapes::disparity_regression(self.shape(p))?;
        Ok(self.push(Op::DisparityRegression(window), &[p], vec![n, h, w]))
    }

    pub fn reshape(&mut self, x: Value, shape: &[usize]) -> Result<Value> {
        if shape.iter().product::<usize>() != self.shape(x).iter().product::<usize>() {
            return Err(Error::shape("reshape", format!("{:?} to {shape:?}", self.shape(x))));
        }
        Ok(self.push(Op::Reshape(shape.to_vec()), &[x], shape.to_vec()))
    }
}
