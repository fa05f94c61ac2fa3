//! A pair ready to adapt on: its views at the size the starting model runs them (the factor its
//! range finding chose for the pair, as `infer` resizes it), standardized for the network and in
//! [0, 1] for the loss, with the starting model's disparity there and where it was confident.

use crate::pairs::PairFiles;
use gastereo_core::{Error, Result};
use gastereo_infer::scale::{restore, restore_values, scaled_size};
use gastereo_infer::Model;
use gastereo_io::images::RgbImage;
use gastereo_models::preprocess::prepare;

pub struct Prepared {
    pub name: String,
    pub height: usize,
    pub width: usize,
    /// The factor the pair was resized by.
    pub scale: f32,
    /// RGB planes (3 × H × W) in [0, 1], left and right.
    pub views: [Vec<f32>; 2],
    /// The same, standardized per channel over the whole image (the network's input).
    pub standardized: [Vec<f32>; 2],
    /// The starting model's disparity (H × W, in pixels of the resized pair).
    pub anchor: Vec<f32>,
    /// 1 where the starting model's confidence reaches the threshold, else 0.
    pub trusted: Vec<f32>,
}

impl Prepared {
    /// The share of pixels the anchor holds.
    pub fn trusted_share(&self) -> f64 {
        self.trusted.iter().map(|&t| t as f64).sum::<f64>() / self.trusted.len().max(1) as f64
    }

    /// "NAME: run at 1.75× (1122×971), the starting model confident on 94 % of it".
    pub fn describe(&self) -> String {
        format!(
            "{}: run at {:.2}× ({}×{}), the starting model confident on {:.0} % of it",
            self.name,
            self.scale,
            self.width,
            self.height,
            100.0 * self.trusted_share()
        )
    }
}

/// `pair`'s views (`left`, `right`) prepared with `model` (opened with its confidence on), its
/// disparity trusted where the confidence is at least `threshold`.
pub fn prepare_pair(
    model: &mut Model,
    pair: &PairFiles,
    left: &RgbImage,
    right: &RgbImage,
    threshold: f32,
) -> Result<Prepared> {
    let inferred = model.infer(left, right).map_err(|e| Error::Invalid(format!("{}: {e}", pair.name)))?;
    let confidence = inferred.confidence.as_ref().expect("the model computes its confidence");
    let scale = inferred.range.scale;
    let (width, height) = scaled_size(left.width, left.height, scale);
    let resize = |img: &RgbImage| match (width, height) == (img.width, img.height) {
        true => img.planes.clone(),
        false => img.resized(width, height).planes,
    };
    let views = [resize(left), resize(right)];
    let standardize = |planes: &[f32]| prepare(planes, height, width, 1).map(|p| p.tensor.into_data());
    let standardized = [standardize(&views[0])?, standardize(&views[1])?];
    let anchor = restore(&inferred.disparity, width, height).into_data();
    let trusted =
        restore_values(confidence, width, height).data().iter().map(|&c| (c >= threshold) as u8 as f32).collect();
    Ok(Prepared { name: pair.name.clone(), height, width, scale, views, standardized, anchor, trusted })
}
