//! The disparity regression `Σ d·p_d` of probabilities (N, D, H, W), over every plane or a window.

use super::{gradient_of, numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    /// See [`Op::DisparityRegression`] for `window`.
    pub fn disparity_regression(&mut self, p: Value, window: Option<usize>) -> Result<Value> {
        let [n, _, h, w] = shapes::disparity_regression(self.shape(p))?;
        Ok(self.push(Op::DisparityRegression(window), &[p], vec![n, h, w]))
    }
}

pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    4.0 * numel(g, g.node(v).inputs[0])
}

pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    4.0 * numel(g, v)
}

/// Over every plane only (a window is inference's).
pub(super) fn backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    vec![gradient_of(g, v, 0, Op::DisparityRegressionBackward, &[gy])]
}
