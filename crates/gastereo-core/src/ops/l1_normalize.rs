//! L1 normalization along one axis (the guidance weights of SGA and the filters of LGA).

use super::{gradient_of, numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    pub fn l1_normalize(&mut self, x: Value, axis: usize) -> Result<Value> {
        shapes::around_axis("l1_normalize", self.shape(x), axis)?;
        let shape = self.shape(x).to_vec();
        Ok(self.push(Op::L1Normalize(axis), &[x], shape))
    }
}

pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    4.0 * numel(g, g.node(v).inputs[0])
}

pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    4.0 * numel(g, v)
}

pub(super) fn backward(g: &mut Graph, v: Value, axis: usize, gy: Value) -> Vec<(Value, Value)> {
    let x = g.node(v).inputs[0];
    vec![gradient_of(g, v, 0, Op::L1NormalizeBackward(axis), &[x, gy])]
}
