//! Semi-global aggregation: cost (N, C, D, H, W), normalized guidance (N, 20C, H, W); four
//! directions, the maximum over them.

use super::{gradients_of_all, numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    pub fn sga(&mut self, cost: Value, guidance: Value) -> Result<Value> {
        shapes::sga(self.shape(cost), self.shape(guidance))?;
        let shape = self.shape(cost).to_vec();
        Ok(self.push(Op::Sga, &[cost, guidance], shape))
    }

    /// Training-mode SGA: the output and the winning direction of each element.
    pub fn sga_train(&mut self, cost: Value, guidance: Value) -> Result<[Value; 2]> {
        shapes::sga(self.shape(cost), self.shape(guidance))?;
        let shape = self.shape(cost).to_vec();
        let values = self.push_multi(Op::SgaTrain, &[cost, guidance], vec![shape.clone(), shape]);
        Ok([values[0], values[1]])
    }
}

/// Four directions of ten per element.
pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    40.0 * numel(g, v)
}

pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    120.0 * numel(g, v)
}

/// The gradients of the cost and the guidance, through the winning directions.
pub(super) fn backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    let ins = g.node(v).inputs.clone();
    let winners = g.extras(v)[0];
    gradients_of_all(g, v, Op::SgaBackward, &[ins[0], ins[1], winners, gy])
}
