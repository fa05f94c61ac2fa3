//! Convolutions 2D / 3D without bias (PyTorch's `conv2d` / `conv3d`): x, weight (Co, Ci, k…).

use super::{numel, Op};
use crate::graph::{Graph, Value};
use crate::{ConvGeometry, ConvParams, Result};

impl Graph {
    pub fn conv(&mut self, x: Value, w: Value, p: ConvParams) -> Result<Value> {
        let g = ConvGeometry::conv(self.shape(x), self.shape(w), p)?;
        let shape = g.out_shape(self.shape(x).len());
        Ok(self.push(Op::Conv(p), &[x, w], shape))
    }
}

/// 2 per multiply-add: every output element sums over the weight's Ci·k… taps.
pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    2.0 * numel(g, v) * taps(g, g.node(v).inputs[1])
}

/// A gradient costs what the forward does: 2 per tap of every element of the output gradient
/// (the last input; the weight is the one before it).
pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    let ins = &g.node(v).inputs;
    2.0 * numel(g, ins[ins.len() - 1]) * taps(g, ins[ins.len() - 2])
}

/// The taps a weight (C₀, C₁, k…) gives each element of its small side.
pub(super) fn taps(g: &Graph, w: Value) -> f64 {
    g.shape(w)[1..].iter().product::<usize>() as f64
}

pub(super) fn backward(g: &mut Graph, v: Value, p: ConvParams, gy: Value, needs: &[bool]) -> Vec<(Value, Value)> {
    weighted_backward(g, v, gy, needs, (Op::ConvBackwardInput(p), Op::ConvBackwardWeight(p)))
}

/// The gradients of x (from the weight and gy) and of the weight (from x, the weight and gy) of a
/// (transposed) convolution, each where it is needed.
pub(super) fn weighted_backward(
    g: &mut Graph,
    v: Value,
    gy: Value,
    needs: &[bool],
    (input, weight): (Op, Op),
) -> Vec<(Value, Value)> {
    let &[x, w] = g.node(v).inputs.as_slice() else { unreachable!("a convolution reads x and a weight") };
    let mut made = Vec::new();
    if needs[x] {
        made.push(super::gradient_of(g, v, 0, input, &[w, gy]));
    }
    if needs[w] {
        made.push(super::gradient_of(g, v, 1, weight, &[x, w, gy]));
    }
    made
}
