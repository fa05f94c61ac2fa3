//! Softmin over the disparity planes (axis 1).

use super::{gradient_of, numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    pub fn softmin(&mut self, x: Value) -> Result<Value> {
        shapes::around_axis("softmin", self.shape(x), 1)?;
        let shape = self.shape(x).to_vec();
        Ok(self.push(Op::Softmin, &[x], shape))
    }
}

pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    4.0 * numel(g, g.node(v).inputs[0])
}

pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    4.0 * numel(g, v)
}

/// From the softmin's own output (the probabilities) and gy.
pub(super) fn backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    vec![gradient_of(g, v, 0, Op::SoftminBackward, &[v, gy])]
}
