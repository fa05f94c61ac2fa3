//! Local guided aggregation: x (N, D, H, W), normalized filters (N, 75, H, W).

use super::{gradients_of_all, numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    pub fn lga(&mut self, x: Value, filters: Value) -> Result<Value> {
        shapes::lga(self.shape(x), self.shape(filters))?;
        let shape = self.shape(x).to_vec();
        Ok(self.push(Op::Lga, &[x, filters], shape))
    }
}

/// 75 taps of two per element.
pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    150.0 * numel(g, v)
}

pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    300.0 * numel(g, v)
}

pub(super) fn backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    let ins = g.node(v).inputs.clone();
    gradients_of_all(g, v, Op::LgaBackward, &[ins[0], ins[1], gy])
}
