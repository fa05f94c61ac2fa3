//! `ConvTranspose2d` / `ConvTranspose3d` without bias (weight (Ci, Co, k…)), as
//! `gastereo-ref/src/conv_transpose.rs`: the forward gathers per parity class of the output
//! (stride-2 taps without zero insertion), the input gradient is a convolution (see [`crate::im2col`]).

use crate::im2col::{self, Epilogue, Relation, Source};
use gastereo_core::shapes::same_shape;
use gastereo_core::{ConvGeometry, ConvParams, Result, Tensor};

pub fn conv_transpose(x: &Tensor, w: &Tensor, p: ConvParams) -> Result<Tensor> {
    conv_transpose_with(x, w, p, None)
}

/// [`conv_transpose`], with an epilogue applied to each output row as it is written.
pub fn conv_transpose_with(x: &Tensor, w: &Tensor, p: ConvParams, epilogue: Option<&Epilogue>) -> Result<Tensor> {
    let g = ConvGeometry::conv_transpose(x.shape(), w.shape(), p)?;
    let rel = Relation::of_conv_transpose(&g);
    im2col::up(x, w.data(), g.out_channels, &rel, &g.out_shape(x.shape().len()), epilogue)
}

/// Gradients of [`conv_transpose`] for its input and its weight.
pub fn conv_transpose_backward(x: &Tensor, w: &Tensor, gy: &Tensor, p: ConvParams) -> Result<(Tensor, Tensor)> {
    Ok((conv_transpose_backward_input(x.shape(), w, gy, p)?, conv_transpose_backward_weight(x, w.shape(), gy, p)?))
}

fn backward_relation(x: &[usize], w: &[usize], gy: &Tensor, p: ConvParams) -> Result<(ConvGeometry, Relation)> {
    let g = ConvGeometry::conv_transpose(x, w, p)?;
    same_shape("conv_transpose_backward", "output gradient", gy.shape(), &g.out_shape(x.len()))?;
    let rel = Relation::of_conv_transpose(&g);
    Ok((g, rel))
}

/// The gradient of [`conv_transpose`] for its input: the convolution of the output gradient, the
/// weight (Ci, Co, k) read as a convolution's (out, in, k).
pub fn conv_transpose_backward_input(x_shape: &[usize], w: &Tensor, gy: &Tensor, p: ConvParams) -> Result<Tensor> {
    let (g, rel) = backward_relation(x_shape, w.shape(), gy, p)?;
    im2col::down(&Source::Dense(gy), w.data(), g.in_channels, &rel, x_shape, None)
}

/// The gradient of [`conv_transpose`] for its weight.
pub fn conv_transpose_backward_weight(x: &Tensor, w_shape: &[usize], gy: &Tensor, p: ConvParams) -> Result<Tensor> {
    let (_, rel) = backward_relation(x.shape(), w_shape, gy, p)?;
    Ok(Tensor::from_vec(w_shape, im2col::weight_grad(x, &Source::Dense(gy), &rel)))
}
