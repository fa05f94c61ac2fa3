//! The convolution of a concatenation cost volume, the fused op `Source::CostVolume` of
//! `gastereo_core::fusion`: by definition the convolution of the volume built whole. The native CPU
//! and GPU modules of this name compute it without building the volume; this is what they must equal.

use crate::{conv::conv, cost_volume::cost_volume};
use gastereo_core::{ConvParams, Real, Result, Tensor};

pub fn conv_of_cost_volume<T: Real>(
    left: &Tensor<T>,
    right: &Tensor<T>,
    planes: usize,
    w: &Tensor<T>,
    p: ConvParams,
) -> Result<Tensor<T>> {
    conv(&cost_volume(left, right, planes)?, w, p)
}
