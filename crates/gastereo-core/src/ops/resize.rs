//! Bilinear (NCHW) and trilinear (NCDHW) resizing with `align_corners=True`.

use super::{gradient_of, numel, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    pub fn resize(&mut self, x: Value, size: &[usize]) -> Result<Value> {
        shapes::resize(self.shape(x), size)?;
        let mut shape = self.shape(x)[..2].to_vec();
        shape.extend_from_slice(size);
        Ok(self.push(Op::Resize(size.to_vec()), &[x], shape))
    }
}

/// Eight taps of two per output element.
pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    16.0 * numel(g, v)
}

/// The same taps, counted on the gradient read.
pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    16.0 * numel(g, g.node(v).inputs[0])
}

pub(super) fn backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    vec![gradient_of(g, v, 0, Op::ResizeBackward, &[gy])]
}
