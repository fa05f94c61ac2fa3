//! `Conv2d` / `Conv3d` without bias (weight (Co, Ci, k…)), as `gastereo-ref/src/conv.rs`: the
//! forward and the input gradient as gathers into GEMMs, the weight gradient as a GEMM reduction
//! (see [`crate::im2col`]).

use crate::im2col::{self, Epilogue, Relation, Source};
use gastereo_core::shapes::same_shape;
use gastereo_core::{ConvGeometry, ConvParams, Result, Tensor};

/// The convolution of a source that may be a fused concatenation or cost volume, gathered by
/// im2col (`cost_volume_conv::conv_of_cost_volume` computes the first layer of a cost volume's
/// aggregation without it).
pub fn conv_of(src: &Source, w: &Tensor, p: ConvParams) -> Result<Tensor> {
    conv_with(src, w, p, None)
}

/// [`conv_of`], with an epilogue applied to each tile as it is written.
pub fn conv_with(src: &Source, w: &Tensor, p: ConvParams, epilogue: Option<&Epilogue>) -> Result<Tensor> {
    let shape = src.shape();
    let g = ConvGeometry::conv(&shape, w.shape(), p)?;
    im2col::down(src, w.data(), g.out_channels, &Relation::of_conv(&g), &g.out_shape(shape.len()), epilogue)
}

pub fn conv(x: &Tensor, w: &Tensor, p: ConvParams) -> Result<Tensor> {
    conv_of(&Source::Dense(x), w, p)
}

/// Gradients of [`conv`] for its input and its weight.
pub fn conv_backward(x: &Tensor, w: &Tensor, gy: &Tensor, p: ConvParams) -> Result<(Tensor, Tensor)> {
    Ok((conv_backward_input(x.shape(), w, gy, p)?, conv_backward_weight(x, w.shape(), gy, p)?))
}

fn backward_relation(x: &[usize], w: &[usize], gy: &Tensor, p: ConvParams) -> Result<(ConvGeometry, Relation)> {
    let g = ConvGeometry::conv(x, w, p)?;
    same_shape("conv_backward", "output gradient", gy.shape(), &g.out_shape(x.len()))?;
    let rel = Relation::of_conv(&g);
    Ok((g, rel))
}

/// The gradient of [`conv`] for its input: the transposed convolution of the output gradient by the
/// same weight, whose (Co, Ci, k) layout is a transposed convolution's (in, out, k).
pub fn conv_backward_input(x_shape: &[usize], w: &Tensor, gy: &Tensor, p: ConvParams) -> Result<Tensor> {
    let (g, rel) = backward_relation(x_shape, w.shape(), gy, p)?;
    im2col::up(gy, w.data(), g.in_channels, &rel, x_shape, None)
}

/// The gradient of [`conv`] for its weight.
pub fn conv_backward_weight(x: &Tensor, w_shape: &[usize], gy: &Tensor, p: ConvParams) -> Result<Tensor> {
    let (_, rel) = backward_relation(x.shape(), w_shape, gy, p)?;
    Ok(Tensor::from_vec(w_shape, im2col::weight_grad(gy, &Source::Dense(x), &rel)))
}
