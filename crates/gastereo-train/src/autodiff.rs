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

/// Running statistics are parameters the loss does not differentiate.
pub fn trainable(name: &str) -> bool {
    !name.ends_with("running_mean") && !name.ends_with("running_var")
}

/// Appends the official loss (smooth L1 over `0 < target < max_disp`, weighted per head) and the
/// gradients of every trainable parameter to the forward graph `t`.
pub fn with_backward(t: Training, max_disp: f64) -> Result<TrainGraph> {
    let mut g = t.graph;
    let forward = g.nodes().len();
    let shape = |g: &Graph, v: Value| g.shape(v).to_vec();
    // Which values depend on a trainable parameter (running statistics are not).
    let mut needs = vec![false; forward];
    for v in 0..forward {
        needs[v] = match &g.node(v).op {
            Op::Param(name) => trainable(name),
            // Extra values (running statistics, SGA's winners) are not differentiated.
            Op::Output(_) => false,
            _ => g.node(v).inputs.iter().any(|&u| needs[u]),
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
        // Each (input, its gradient) of this node, by its family's rule.
        let made = ops::backward(&mut g, v, gy, &needs)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use gastereo_core::BatchNormParams;

    /// A training graph whose loss reaches an inference-mode op is refused, naming the op.
    #[test]
    fn an_inference_op_on_the_loss_path_is_refused_by_name() {
        let mut g = Graph::default();
        let x = g.input("left", &[1, 1, 4, 5]);
        let w = g.param("conv.weight", &[1, 1, 3, 3]);
        let y = g.conv(x, w, gastereo_core::ConvParams::conv2d(1, 1)).unwrap();
        let stats = ["weight", "bias", "running_mean", "running_var"].map(|n| g.param(&format!("bn.{n}"), &[1]));
        let z = g.batch_norm(y, stats, BatchNormParams::default()).unwrap();
        let disp = g.reshape(z, &[1, 4, 5]).unwrap();
        let t = Training { graph: g, heads: vec![(disp, 1.0)], running: vec![] };
        let err = with_backward(t, 8.0).err().expect("refused").to_string();
        assert!(err.contains("batch_norm in inference mode"), "{err}");
    }
}
