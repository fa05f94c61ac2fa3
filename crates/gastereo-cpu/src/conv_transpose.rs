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
    let g = ConvGeometry::conv_transpose(x.shape(), w.shape(), p)?;
    same_shape("conv_transpose_backward", "output gradient", gy.shape(), &g.out_shape(x.shape().len()))?;
    let rel = Relation::of_conv_transpose(&g);
    // The input gradient is the convolution of the output gradient, the weight (Ci, Co, k) read as
    // a convolution's (out, in, k).
    let gx = im2col::down(&Source::Dense(gy), w.data(), g.in_channels, &rel, x.shape(), None)?;
    let gw = im2col::weight_grad(x, &Source::Dense(gy), &rel);
    Ok((gx, Tensor::from_vec(w.shape(), gw)))
}
