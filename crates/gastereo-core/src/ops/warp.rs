//! Warping along x by a disparity: x (N, C, H, W) sampled in each row at `w − d(n, h, w)`, linearly
//! between its two nearest columns, zero outside the row (the right view's features moved to the
//! left view's pixels, as `F.grid_sample(x, grid, mode="bilinear", padding_mode="zeros",
//! align_corners=True)` with the grid's x at that column and its y at the row). A sample position
//! that is not finite reads nothing (0).

use super::{gradients_of_all, numel, Op};
use crate::graph::{Graph, Value};
use crate::shapes::same_shape;
use crate::{Error, Result};

/// The shape rule: x (N, C, H, W) and disparities (N, H, W); returns [N, C, H, W].
pub fn shape(x: &[usize], disp: &[usize]) -> Result<[usize; 4]> {
    let &[n, c, h, w] = x else {
        return Err(Error::shape("warp", format!("input must be N, C, H, W; got {x:?}")));
    };
    same_shape("warp", "disparities (N, H, W)", disp, &[n, h, w])?;
    Ok([n, c, h, w])
}

impl Graph {
    /// See [`Op::Warp`].
    pub fn warp(&mut self, x: Value, disp: Value) -> Result<Value> {
        let out = shape(self.shape(x), self.shape(disp))?;
        Ok(self.push(Op::Warp, &[x, disp], out.to_vec()))
    }
}

/// Two taps: two products and a sum, and the sample position.
pub(super) fn flops(g: &Graph, v: Value) -> f64 {
    4.0 * numel(g, v)
}

/// The taps' gradients (two products, two sums) and the disparity's (a difference, a product, a
/// sum) per element of the output gradient.
pub(super) fn backward_flops(g: &Graph, v: Value) -> f64 {
    7.0 * numel(g, g.node(v).inputs[2])
}

pub(super) fn backward(g: &mut Graph, v: Value, gy: Value) -> Vec<(Value, Value)> {
    let ins = g.node(v).inputs.clone();
    gradients_of_all(g, v, Op::WarpBackward, &[ins[0], ins[1], gy])
}
