//! The concatenation cost volume: left and right features (N, C, H, W) → (N, 2C, planes, H, W).

use super::{gradients_of_all, Op};
use crate::graph::{Graph, Value};
use crate::{shapes, Result};

impl Graph {
    pub fn cost_volume(&mut self, left: Value, right: Value, planes: usize) -> Result<Value> {
        let [n, c, h, w] = shapes::cost_volume(self.shape(left), self.shape(right))?;
        Ok(self.push(Op::CostVolume(planes), &[left, right], vec![n, 2 * c, planes, h, w]))
    }
}

/// The gradients of both features (copies: no FLOPs counted).
pub(super) fn backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    gradients_of_all(g, v, Op::CostVolumeBackward, &[gy])
}
