//! How sure the model is of each pixel's disparity: the mass of the disparity head's own
//! distribution on the planes within [`RADIUS`] of the disparity it gave (`Op::DisparityConfidence`,
//! in [0, 1]). The post-filters keep it consistent: a refinement (GA-Net-1r) is scored by how much
//! of the distribution lies at the refined disparity; the left border's fit
//! ([`crate::border`]) replaces guesses the right view cannot confirm, so those pixels get 0; the
//! weighted median ([`crate::weighted_median`]) hands each pixel the confidence of the neighbour
//! whose disparity it took. A pair resized for the model gets its confidence resized back with
//! the map (values unchanged). GA-Net's LGA filters its distribution after the softmin with
//! weights of either sign, so there the mass may leave [0, 1]; it is clamped.

use gastereo_core::Tensor;

/// Planes on either side of the disparity's nearest plane: 5 planes, ±2 px at the run's scale.
pub const RADIUS: usize = 2;

/// `conf` with each value clamped to [0, 1].
pub fn clamped(mut conf: Tensor<f32>) -> Tensor<f32> {
    conf.data_mut().iter_mut().for_each(|c| *c = c.clamp(0.0, 1.0));
    conf
}
