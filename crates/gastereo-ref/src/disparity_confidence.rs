//! `DisparityConfidence`: the probability mass (N, D, H, W) on the planes within `radius` of each
//! pixel's disparity (N, H, W), rounded to its nearest plane and clamped to the planes there are.

use gastereo_core::shapes;
use gastereo_core::{Real, Result, Tensor};

pub fn disparity_confidence<T: Real>(p: &Tensor<T>, disp: &Tensor<T>, radius: usize) -> Result<Tensor<T>> {
    let [n, d, h, w] = shapes::disparity_confidence(p.shape(), disp.shape())?;
    let mut conf = Tensor::zeros(&[n, h, w]);
    for b in 0..n {
        for i in 0..h * w {
            let v = (disp.data()[b * h * w + i] + T::of(0.5)).floor();
            let centre = v.max(T::zero()).min(T::of((d - 1) as f64)).to_usize().unwrap_or(0);
            let mut mass = T::zero();
            for z in centre.saturating_sub(radius)..(centre + radius + 1).min(d) {
                mass = mass + p.data()[(b * d + z) * h * w + i];
            }
            conf.data_mut()[b * h * w + i] = mass;
        }
    }
    Ok(conf)
}
