//! Batch norm over (N, C, …): with the running statistics (inference) or the batch's (training,
//! biased variance, the running ones updated with the momentum).

use super::{numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, BatchNormParams, Result};

impl Graph {
    /// `stats` are weight, bias, running mean and running var.
    pub fn batch_norm(&mut self, x: Value, stats: [Value; 4], p: BatchNormParams) -> Result<Value> {
        let inputs = self.checked(x, stats)?;
        let shape = self.shape(x).to_vec();
        Ok(self.push(Op::BatchNorm(p), &inputs, shape))
    }

    /// Training-mode batch norm: the output, and the updated running mean and variance.
    pub fn batch_norm_train(&mut self, x: Value, stats: [Value; 4], p: BatchNormParams) -> Result<[Value; 3]> {
        let inputs = self.checked(x, stats)?;
        let (shape, c) = (self.shape(x).to_vec(), vec![self.shape(x)[1]]);
        let values = self.push_multi(Op::BatchNormTrain(p), &inputs, vec![shape, c.clone(), c]);
        Ok([values[0], values[1], values[2]])
    }

    fn checked(&self, x: Value, stats: [Value; 4]) -> Result<[Value; 5]> {
        let names = ["weight", "bias", "running_mean", "running_var"];
        let per_channel: Vec<(&str, &[usize])> = names.iter().zip(stats).map(|(n, v)| (*n, self.shape(v))).collect();
        shapes::batch_norm(self.shape(x), &per_channel)?;
        Ok([x, stats[0], stats[1], stats[2], stats[3]])
    }
}

pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    4.0 * numel(g, g.node(v).inputs[0])
}

/// The batch's statistics, then the normalization: twice the inference pass, forward or backward.
pub(super) fn train_flops(g: &Graph, v: Value) -> f64 {
    8.0 * numel(g, g.node(v).inputs[0])
}

/// The gradients of x, γ and β (the running statistics take none).
pub(super) fn backward(g: &mut Graph, v: Value, p: BatchNormParams, gy: Value) -> Vec<(Value, Value)> {
    let ins = g.node(v).inputs.clone();
    let shapes = ins[..3].iter().map(|&u| g.shape(u).to_vec()).collect();
    let inputs: Vec<Value> = ins.iter().copied().chain([gy]).collect();
    ins[..3].iter().copied().zip(g.gradient(Op::BatchNormTrainBackward(p), &inputs, shapes)).collect()
}

/// Frozen (inference-mode) batch norm in a training graph: `y = γ (x − μ) / √(σ² + ε) + β` with
/// constant statistics, so `∂x = γ gy / √(σ² + ε)`: itself a batch norm of `gy`, with zero mean
/// and bias (each 0 × its own). γ and β take no gradient: frozen batch norms stay as they are.
pub(super) fn frozen_backward(g: &mut Graph, v: Value, p: BatchNormParams, gy: Value) -> Vec<(Value, Value)> {
    let [x, weight, bias, mean, var] = g.node(v).inputs[..] else { unreachable!("a batch norm has five inputs") };
    let (zero_bias, zero_mean) = (g.scale(bias, 0.0), g.scale(mean, 0.0));
    let gx = g.batch_norm(gy, [weight, zero_bias, zero_mean, var], p).expect("the forward's shapes");
    vec![(x, gx)]
}
