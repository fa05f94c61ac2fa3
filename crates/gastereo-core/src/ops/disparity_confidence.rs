//! The confidence of a disparity: the probability mass (N, D, H, W) on the planes within a radius
//! of each pixel's disparity (N, H, W), rounded to its nearest plane. Inference only.

use super::{numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    /// See [`Op::DisparityConfidence`].
    pub fn disparity_confidence(&mut self, p: Value, disp: Value, radius: usize) -> Result<Value> {
        let [n, _, h, w] = shapes::disparity_confidence(self.shape(p), self.shape(disp))?;
        Ok(self.push(Op::DisparityConfidence(radius), &[p, disp], vec![n, h, w]))
    }
}

pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    let [_, d, ..] = *g.shape(g.node(v).inputs[0]) else { unreachable!("probabilities are 4D") };
    let radius = match g.node(v).op {
        Op::DisparityConfidence(r) => r,
        _ => unreachable!("a confidence node"),
    };
    numel(g, v) * (2 * radius + 1).min(d) as f64
}
