//! Reverse mode over a forward graph in training mode. The backward nodes are appended to the same
//! graph, so an executor runs forward, loss and backward as one graph and frees every activation
//! after its last use, forward or backward (the liveness of the whole graph). Built once per
//! input shape.

use gastereo_core::graph::{Graph, Value};
use gastereo_core::ops::{self, Op};
use gastereo_core::Result;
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

/// A training graph whose inference head's disparity gradient is given, for losses computed
/// outside the graph (`gastereo adapt`'s): input "disparity_gradient" (N, H, W) besides "left" and
/// "right". `forward` is the forward graph alone (its last output the inference head's
/// disparity), run first to compute that gradient from.
pub struct GivenGradient {
    pub forward: Graph,
    pub graph: Graph,
    /// Every trainable parameter's name and the output index of its gradient.
    pub grads: Vec<(String, usize)>,
    /// Every running statistic's name and the output index of its value after the batch.
    pub running: Vec<(String, usize)>,
}

/// The name of [`GivenGradient`]'s input.
pub const DISPARITY_GRADIENT: &str = "disparity_gradient";

/// Running statistics are parameters the loss does not differentiate.
pub fn trainable(name: &str) -> bool {
    !name.ends_with("running_mean") && !name.ends_with("running_var")
}

/// Which of the first `forward` values depend on a trainable parameter (running statistics are not).
fn needs_gradient(g: &Graph, forward: usize) -> Vec<bool> {
    let mut needs = vec![false; forward];
    for v in 0..forward {
        needs[v] = match &g.node(v).op {
            Op::Param(name) => trainable(name),
            // Extra values (running statistics, SGA's winners) are not differentiated.
            Op::Output(_) => false,
            _ => g.node(v).inputs.iter().any(|&u| needs[u]),
        };
    }
    needs
}

/// Adds gradient `gv` of value `v` to the ones `v` already has.
fn accumulate(g: &mut Graph, grads: &mut HashMap<Value, Value>, v: Value, gv: Value) -> Result<()> {
    let sum = match grads.get(&v) {
        Some(&old) => g.add(old, gv)?,
        None => gv,
    };
    grads.insert(v, sum);
    Ok(())
}

/// Appends to `g` the backward of its first `forward` nodes from the gradients seeded in `grads`,
/// and returns every trainable parameter's name and gradient value.
fn sweep(
    g: &mut Graph,
    forward: usize,
    needs: &[bool],
    mut grads: HashMap<Value, Value>,
) -> Result<Vec<(String, Value)>> {
    for v in (0..forward).rev() {
        let Some(&gy) = grads.get(&v).filter(|_| needs[v]) else { continue };
        // Each (input, its gradient) of this node, by its family's rule.
        let made = ops::backward(g, v, gy, needs)?;
        for (u, gu) in made {
            if needs[u] {
                accumulate(g, &mut grads, u, gu)?;
            }
        }
    }
    let mut named = Vec::new();
    for (name, _) in g.params() {
        let param = (0..forward).find(|&v| matches!(&g.node(v).op, Op::Param(n) if n == name)).expect("a param");
        if let Some(&gv) = grads.get(&param) {
            named.push((name.to_string(), gv));
        }
    }
    Ok(named)
}

/// Appends the official loss (smooth L1 over `0 < target < max_disp`, weighted per head) and the
/// gradients of every trainable parameter to the forward graph `t`.
pub fn with_backward(t: Training, max_disp: f64) -> Result<TrainGraph> {
    let mut g = t.graph;
    let forward = g.nodes().len();
    let shape = |g: &Graph, v: Value| g.shape(v).to_vec();
    let needs = needs_gradient(&g, forward);
    let target_shape = shape(&g, t.heads.last().expect("a model has a head").0);
    let target = g.input("target", &target_shape);
    let mut grads: HashMap<Value, Value> = HashMap::new();
    let mut losses = Vec::new();
    for &(head, weight) in &t.heads {
        let loss = g.smooth_l1(head, target, max_disp)?;
        let op = Op::SmoothL1Backward { max_disp, weight };
        let gy = g.gradient(op, &[head, target, loss], vec![shape(&g, head)])[0];
        accumulate(&mut g, &mut grads, head, gy)?;
        losses.push(loss);
    }
    let named_grads = sweep(&mut g, forward, &needs, grads)?;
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
    let grads = named_grads.into_iter().map(|(n, v)| (n, output(v))).collect();
    let running = t.running.into_iter().map(|(n, v)| (n, output(v))).collect();
    g.set_outputs(&outputs);
    Ok(TrainGraph { graph: g, heads, grads, running })
}

/// [`GivenGradient`] of the forward graph `t`: the other heads get no gradient.
pub fn with_given_gradient(t: Training) -> Result<GivenGradient> {
    let mut g = t.graph;
    let head = t.heads.last().expect("a model has a head").0;
    let mut forward = g.clone();
    forward.set_outputs(&[head]);
    let n = g.nodes().len();
    let needs = needs_gradient(&g, n);
    let shape = g.shape(head).to_vec();
    let gy = g.input(DISPARITY_GRADIENT, &shape);
    let named = sweep(&mut g, n, &needs, HashMap::from([(head, gy)]))?;
    let outputs: Vec<Value> = named.iter().map(|(_, v)| *v).chain(t.running.iter().map(|(_, v)| *v)).collect();
    let grads = named.into_iter().enumerate().map(|(k, (name, _))| (name, k)).collect::<Vec<_>>();
    let running = t.running.into_iter().enumerate().map(|(k, (name, _))| (name, grads.len() + k)).collect();
    g.set_outputs(&outputs);
    Ok(GivenGradient { forward, graph: g, grads, running })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A training graph whose loss reaches an inference-only op is refused, naming the op.
    #[test]
    fn an_inference_op_on_the_loss_path_is_refused_by_name() {
        let mut g = Graph::default();
        let x = g.input("left", &[1, 2, 4, 5]);
        let w = g.param("conv.weight", &[2, 2, 3, 3]);
        let y = g.conv(x, w, gastereo_core::ConvParams::conv2d(1, 1)).unwrap();
        let disp = g.disparity_regression(y, Some(1)).unwrap();
        let t = Training { graph: g, heads: vec![(disp, 1.0)], running: vec![] };
        let err = with_backward(t, 8.0).err().expect("refused").to_string();
        assert!(err.contains("disparity_regression in inference mode"), "{err}");
    }
}
