//! Reverse mode over a forward graph in training mode. The backward nodes are appended to the same
//! graph, so an executor runs forward, loss and backward as one graph and frees every activation
//! after its last use, forward or backward (the liveness of the whole graph). Built once per
//! input shape.

use gastereo_core::graph::{Graph, Op, Value};
use gastereo_core::{Error, Result};
use gastereo_models::ganet::Training;
use std::collections::HashMap;

/// A training graph: inputs "left", "right" (N, 3, H, W) and "target" (N, H, W).
pub struct TrainGraph {
    pub graph: Graph,
    /// Per head: its loss weight, the output index of its [mean loss, valid pixels] and of its
    /// disparity; the inference head last.
    pub heads: Vec<Head>,
    /// Every trainable parameter's name and the output index of its gradient.
    pub grads: Vec<(String, usize)>,
    /// Every running statistic's name and the output index of its value after the batch.
    pub running: Vec<(String, usize)>,
}

pub struct Head {
    pub weight: f64,
    pub loss: usize,
    pub disparity: usize,
}

/// Running statistics are parameters the loss does not differentiate.
pub fn trainable(name: &str) -> bool {
    !name.ends_with("running_mean") && !name.ends_with("running_var")
}

/// The inputs of a forward node that a gradient flows to. Every op is named (no wildcard), so a new
/// op does not compile until it says whether and how it is differentiated.
fn differentiable(graph: &Graph, v: Value) -> Result<Vec<usize>> {
    let n = graph.node(v);
    Ok(match &n.op {
        Op::Input(_) | Op::Param(_) | Op::Output(_) => vec![],
        Op::BatchNormTrain(_) => vec![0, 1, 2],
        Op::BatchNorm(_) | Op::Sga | Op::DisparityRegression(Some(_)) | Op::Fused(_) => {
            return Err(Error::Invalid(format!("{} in inference mode in a training graph", n.op.family())))
        }
        Op::Conv(_)
        | Op::ConvTranspose(_)
        | Op::Relu
        | Op::Add
        | Op::Scale(_)
        | Op::Concat
        | Op::Resize(_)
        | Op::CostVolume(_)
        | Op::L1Normalize(_)
        | Op::SgaTrain
        | Op::Lga
        | Op::Softmin
        | Op::DisparityRegression(None)
        | Op::Reshape(_)
        | Op::SmoothL1 { .. } => (0..n.inputs.len()).collect(),
        Op::ConvBackwardInput(_)
        | Op::ConvBackwardWeight(_)
        | Op::ConvTransposeBackwardInput(_)
        | Op::ConvTransposeBackwardWeight(_)
        | Op::BatchNormTrainBackward(_)
        | Op::ReluBackward
        | Op::ConcatBackward
        | Op::ResizeBackward
        | Op::CostVolumeBackward
        | Op::L1NormalizeBackward(_)
        | Op::SgaBackward
        | Op::LgaBackward
        | Op::SoftminBackward
        | Op::DisparityRegressionBackward
        | Op::SmoothL1Backward { .. } => {
            return Err(Error::Invalid(format!("{} backward in a forward graph: no second derivatives", n.op.family())))
        }
    })
}

/// Appends the official loss (smooth L1 over `0 < target < max_disp`, weighted per head) and the
/// gradients of every trainable parameter to the forward graph `t`.
pub fn with_backward(t: Training, max_disp: f64) -> Result<TrainGraph> {
    let mut g = t.graph;
    let forward = g.nodes().len();
    let shape = |g: &Graph, v: Value| g.shape(v).to_vec();
    // Which values depend on a trainable parameter.
    let mut needs = vec![false; forward];
    for v in 0..forward {
        needs[v] = match &g.node(v).op {
            Op::Param(name) => trainable(name),
            _ => differentiable(&g, v)?.iter().any(|&k| needs[g.node(v).inputs[k]]),
        };
    }
    let target_shape = shape(&g, t.heads.last().expect("a model has a head").0);
    let target = g.input("target", &target_shape);
    let mut grads: HashMap<Value, Value> = HashMap::new();
    let accumulate = |g: &mut Graph, grads: &mut HashMap<Value, Value>, v: Value, gv: Value| -> Result<()> {
        let sum = match grads.get(&v) {
            Some(&old) => g.add(old, gv)?,
            None => gv,
        };
        grads.insert(v, sum);
        Ok(())
    };
    let mut losses = Vec::new();
    for &(head, weight) in &t.heads {
        let loss = g.smooth_l1(head, target, max_disp)?;
        let op = Op::SmoothL1Backward { max_disp, weight };
        let gy = g.gradient(op, &[head, target, loss], vec![shape(&g, head)])[0];
        accumulate(&mut g, &mut grads, head, gy)?;
        losses.push(loss);
    }
    for v in (0..forward).rev() {
        let Some(&gy) = grads.get(&v).filter(|_| needs[v]) else { continue };
        let node = g.node(v).clone();
        let ins = &node.inputs;
        // Each (input, its gradient) of this node.
        let made: Vec<(Value, Value)> = match &node.op {
            Op::Conv(p) | Op::ConvTranspose(p) => {
                let (x, w) = (ins[0], ins[1]);
                let (input, weight) = match node.op {
                    Op::Conv(_) => (Op::ConvBackwardInput(*p), Op::ConvBackwardWeight(*p)),
                    _ => (Op::ConvTransposeBackwardInput(*p), Op::ConvTransposeBackwardWeight(*p)),
                };
                let mut made = Vec::new();
                if needs[x] {
                    made.push((x, g.gradient(input, &[w, gy], vec![shape(&g, x)])[0]));
                }
                if needs[w] {
                    made.push((w, g.gradient(weight, &[x, w, gy], vec![shape(&g, w)])[0]));
                }
                made
            }
            Op::BatchNormTrain(p) => {
                let mut inputs = ins.clone();
                inputs.push(gy);
                let shapes = ins[..3].iter().map(|&u| shape(&g, u)).collect();
                let gs = g.gradient(Op::BatchNormTrainBackward(*p), &inputs, shapes);
                ins[..3].iter().copied().zip(gs).collect()
            }
            Op::Relu => vec![(ins[0], g.gradient(Op::ReluBackward, &[ins[0], gy], vec![shape(&g, ins[0])])[0])],
            Op::Add => vec![(ins[0], gy), (ins[1], gy)],
            Op::Scale(f) => vec![(ins[0], g.gradient(Op::Scale(*f), &[gy], vec![shape(&g, ins[0])])[0])],
            Op::Concat => {
                let shapes = ins.iter().map(|&u| shape(&g, u)).collect();
                ins.iter().copied().zip(g.gradient(Op::ConcatBackward, &[gy], shapes)).collect()
            }
            Op::Resize(_) => vec![(ins[0], g.gradient(Op::ResizeBackward, &[gy], vec![shape(&g, ins[0])])[0])],
            Op::CostVolume(_) => {
                let shapes = vec![shape(&g, ins[0]), shape(&g, ins[1])];
                ins.iter().copied().zip(g.gradient(Op::CostVolumeBackward, &[gy], shapes)).collect()
            }
            Op::L1Normalize(axis) => {
                let op = Op::L1NormalizeBackward(*axis);
                vec![(ins[0], g.gradient(op, &[ins[0], gy], vec![shape(&g, ins[0])])[0])]
            }
            Op::SgaTrain => {
                let mask = g.extras(v)[0];
                let shapes = vec![shape(&g, ins[0]), shape(&g, ins[1])];
                let gs = g.gradient(Op::SgaBackward, &[ins[0], ins[1], mask, gy], shapes);
                ins.iter().copied().zip(gs).collect()
            }
            Op::Lga => {
                let shapes = vec![shape(&g, ins[0]), shape(&g, ins[1])];
                ins.iter().copied().zip(g.gradient(Op::LgaBackward, &[ins[0], ins[1], gy], shapes)).collect()
            }
            Op::Softmin => vec![(ins[0], g.gradient(Op::SoftminBackward, &[v, gy], vec![shape(&g, ins[0])])[0])],
            Op::DisparityRegression(None) => {
                vec![(ins[0], g.gradient(Op::DisparityRegressionBackward, &[gy], vec![shape(&g, ins[0])])[0])]
            }
            Op::Reshape(_) => vec![(ins[0], g.reshape(gy, &shape(&g, ins[0]))?)],
            // No inputs to differentiate; the loss's own gradient is seeded above.
            Op::Input(_) | Op::Param(_) | Op::Output(_) | Op::SmoothL1 { .. } => vec![],
            // Refused by `differentiable` before any gradient is made.
            Op::BatchNorm(_)
            | Op::Sga
            | Op::DisparityRegression(Some(_))
            | Op::ConvBackwardInput(_)
            | Op::ConvBackwardWeight(_)
            | Op::ConvTransposeBackwardInput(_)
            | Op::ConvTransposeBackwardWeight(_)
            | Op::BatchNormTrainBackward(_)
            | Op::ReluBackward
            | Op::ConcatBackward
            | Op::ResizeBackward
            | Op::CostVolumeBackward
            | Op::L1NormalizeBackward(_)
            | Op::SgaBackward
            | Op::LgaBackward
            | Op::SoftminBackward
            | Op::DisparityRegressionBackward
            | Op::SmoothL1Backward { .. }
            | Op::Fused(_) => unreachable!("differentiable() refuses {}", node.op.family()),
        };
        for (u, gu) in made {
            if needs[u] {
                accumulate(&mut g, &mut grads, u, gu)?;
            }
        }
    }
    let mut outputs = Vec::new();
    let mut output = |v: Value| {
        outputs.push(v);
        outputs.len() - 1
    };
    let heads: Vec<Head> = t
        .heads
        .iter()
        .zip(&losses)
        .map(|(&(disp, weight), &loss)| Head { weight, loss: output(loss), disparity: output(disp) })
        .collect();
    let mut named_grads = Vec::new();
    for (name, _) in g.params() {
        let param = (0..forward).find(|&v| matches!(&g.node(v).op, Op::Param(n) if n == name)).expect("a param");
        if let Some(&gv) = grads.get(&param) {
            named_grads.push((name.to_string(), gv));
        }
    }
    let grads = named_grads.into_iter().map(|(n, v)| (n, output(v))).collect();
    let running = t.running.into_iter().map(|(n, v)| (n, output(v))).collect();
    g.set_outputs(&outputs);
    Ok(TrainGraph { graph: g, heads, grads, running })
}
