//! The official loss: smooth L1 over the pixels with `0 < target < max_disp`.

use super::Op;
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    /// The official loss of `pred` against `target` (same shape): [mean, count of valid pixels].
    /// Its gradient is seeded by training ([`Op::SmoothL1Backward`]), not derived.
    pub fn smooth_l1(&mut self, pred: Value, target: Value, max_disp: f64) -> Result<Value> {
        shapes::same_shape("smooth_l1", "prediction and target", self.shape(pred), self.shape(target))?;
        Ok(self.push(Op::SmoothL1 { max_disp }, &[pred, target], vec![2]))
    }
}
