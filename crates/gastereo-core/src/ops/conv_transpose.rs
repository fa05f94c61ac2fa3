//! Transposed convolutions 2D / 3D without bias (PyTorch's `conv_transpose2d` / `3d`): x, weight
//! (Ci, Co, k…).

use super::conv::{taps, weighted_backward};
use super::{numel, Op};
use crate::graph::{Graph, Value};
use crate::{ConvGeometry, ConvParams, Result};

impl Graph {
    pub fn conv_transpose(&mut self, x: Value, w: Value, p: ConvParams) -> Result<Value> {
        let g = ConvGeometry::conv_transpose(self.shape(x), self.shape(w), p)?;
        let shape = g.out_shape(self.shape(x).len());
        Ok(self.push(Op::ConvTranspose(p), &[x, w], shape))
    }
}

/// 2 per multiply-add: every input element spreads over the weight's Co·k… taps.
pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    let n = g.node(v);
    2.0 * numel(g, n.inputs[0]) * taps(g, n.inputs[1])
}

/// What the forward costs, counted on the small side: the input gradient itself, or x.
pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    let n = g.node(v);
    let small = if matches!(n.op, Op::ConvTransposeBackwardInput(_)) { v } else { n.inputs[0] };
    2.0 * numel(g, small) * taps(g, n.inputs[n.inputs.len() - 2])
}

pub(super) fn backward(g: &mut Graph, v: Value, p: ConvParams, gy: Value, needs: &[bool]) -> Vec<(Value, Value)> {
    weighted_backward(g, v, gy, needs, (Op::ConvTransposeBackwardInput(p), Op::ConvTransposeBackwardWeight(p)))
}
