//! Finding a pair's disparity range without being told. A model's planes cover a fixed range (192
//! for the built-in model): a pair whose disparities use little of it is better run up-sampled, so
//! that the planes sample its range finely (see [`crate::scale`]), and a pair whose disparities
//! exceed it must be shrunk, or its near surfaces are clipped. Without `--max-disp` or `--scale`,
//! the engine first runs the model on the pair shrunk to [`FIRST_PASS_SCALE`], once for each view
//! (together a fifth of the work of a pass at the pair's size, and a sixteenth of one up-sampled
//! 1.75×), takes a high percentile of the disparities it can trust (textured pixels whose match
//! lies inside the right image and agrees with the right view's disparity there), adds a margin,
//! and runs the pair again at the factor that fits that range into the model's planes. A pair with too little texture to trust falls back to the model's full range at
//! its size. The percentile, the margin and the first pass's size were chosen on held-out synthetic
//! scenes (docs/model-card.md).

use crate::scale::Range;
use gastereo_core::Tensor;
use gastereo_io::images::RgbImage;

/// The first pass's factor: the pair at 0.3× covers disparities up to 640 px with 192 planes.
pub const FIRST_PASS_SCALE: f32 = 0.3;
/// The first pass runs on at least this many columns (small pairs are shrunk less).
pub const FIRST_PASS_MIN_WIDTH: usize = 96;
/// The share of the trusted disparities below the estimate.
pub const PERCENTILE: f64 = 0.99;
/// The range is the percentile times this, plus [`MARGIN_PX`] pixels of the first pass: its
/// planes lie 4 px of its size apart.
pub const MARGIN: f32 = 1.1;
pub const MARGIN_PX: f32 = 4.0;
/// On held-out scenes with disparities to 320 px, a pair run at its size with more planes than the
/// model was trained with came out better than one shrunk into them (bad-2 16.2 against 19.0 %):
/// up to this many times the model's planes, a large range gets more planes instead.
pub const MAX_PLANES: f32 = 2.0;
/// A pixel is trusted where the left image's gray level changes by more than this (in 0…1) to its
/// right or lower neighbour: on a flat surface any disparity matches as well as another.
pub const TEXTURE: f32 = 2.0 / 255.0;
/// The two views' disparities agree within this many pixels of the first pass.
pub const AGREE: f32 = 2.0;
/// Below this share of trusted pixels, the first pass says nothing about the range.
pub const MIN_TRUSTED: f64 = 0.02;
/// A pass whose estimate reaches this share of its own range may have been clipped: it is run
/// again at half the factor.
pub const SATURATED: f32 = 0.9;

/// How a pair's range was set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Found {
    /// By `--max-disp` or `--scale`, or the weights' own range (no first pass).
    Given,
    /// By a first pass at `first_scale`: `percentile` is its high percentile of trusted
    /// disparities, in pixels of the pair; `widened` when the range it gave clipped the map, and
    /// the pair ran again with a wider one.
    Estimated { percentile: f32, first_scale: f32, widened: bool },
    /// The first pass found too little texture (`trusted` is the share of trusted pixels): the
    /// model's full range at the pair's size.
    Untrusted { trusted: f64 },
}

impl Found {
    /// ", range found 0–118 px (99th percentile 103 px at 0.3×)", or what the fallback was.
    pub fn describe(&self, range: &Range) -> String {
        match *self {
            Found::Given => String::new(),
            Found::Estimated { percentile, first_scale, widened } => format!(
                "range found 0–{} px (99th percentile {percentile:.0} px in a first pass at {}×{})",
                range.max_disp,
                trim(first_scale),
                if widened {
                    format!(", widened {}× when the map reached its ceiling", trim(WIDEN))
                } else {
                    String::new()
                }
            ),
            Found::Untrusted { trusted } => format!(
                "no range found (only {:.1} % of the pixels textured enough to trust), the model's full range",
                100.0 * trusted
            ),
        }
    }
}

/// "1.75", "0.3", "2".
pub fn trim(factor: f32) -> String {
    let s = format!("{factor:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The first pass's factor for a `width`-wide pair: [`FIRST_PASS_SCALE`], but at least
/// [`FIRST_PASS_MIN_WIDTH`] columns, and never above 1.
pub fn first_pass_scale(width: usize) -> f32 {
    FIRST_PASS_SCALE.max(FIRST_PASS_MIN_WIDTH as f32 / width.max(1) as f32).min(1.0)
}

/// Where the left image has texture enough to trust a match: the gray level changes by more than
/// [`TEXTURE`] to the right or below.
pub fn trusted_mask(left: &RgbImage) -> Vec<bool> {
    let (w, h) = (left.width, left.height);
    let n = w * h;
    let gray: Vec<f32> = (0..n).map(|i| (left.planes[i] + left.planes[n + i] + left.planes[2 * n + i]) / 3.0).collect();
    (0..n)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let dx = if x + 1 < w { (gray[i + 1] - gray[i]).abs() } else { 0.0 };
            let dy = if y + 1 < h { (gray[i + w] - gray[i]).abs() } else { 0.0 };
            dx.max(dy) > TEXTURE
        })
        .collect()
}

/// `image` mirrored left to right: the right view of a mirrored pair is the left view mirrored,
/// so the model gives the right view's disparity of (mirrored right, mirrored left).
pub fn mirrored(image: &RgbImage) -> RgbImage {
    let w = image.width;
    let planes = image.planes.chunks(w).flat_map(|row| row.iter().rev().copied()).collect();
    RgbImage { planes, ..image.clone() }
}

/// A map (H × W) mirrored left to right.
pub fn mirrored_map(map: &Tensor<f32>) -> Tensor<f32> {
    let w = map.dim(1);
    Tensor::from_vec(map.shape(), map.data().chunks(w).flat_map(|row| row.iter().rev().copied()).collect())
}

/// What a first pass at `first_scale` says of the range: the [`PERCENTILE`] of `left` (the left
/// view's disparity, at the pair's size, in its pixels) over the `trusted` pixels whose match lies
/// inside the right image and whose `right` view disparity there agrees, or the share of such
/// pixels when there are too few.
pub fn percentile(left: &Tensor<f32>, right: &Tensor<f32>, trusted: &[bool], first_scale: f32) -> Result<f32, f64> {
    let w = left.dim(1);
    let agree = AGREE / first_scale;
    let mut values: Vec<f32> = left
        .data()
        .iter()
        .zip(trusted)
        .enumerate()
        .filter(|&(i, (&d, &t))| {
            let x = (i % w) as f32 - d;
            t && d.is_finite() && x >= 0.0 && (right.data()[i - i % w + x.round() as usize] - d).abs() <= agree
        })
        .map(|(_, (&d, _))| d)
        .collect();
    let share = values.len() as f64 / left.numel().max(1) as f64;
    if share < MIN_TRUSTED {
        return Err(share);
    }
    let k = ((values.len() - 1) as f64 * PERCENTILE).round() as usize;
    let (_, v, _) = values.select_nth_unstable_by(k, f32::total_cmp);
    Ok(*v)
}

/// A map reaching its ceiling (at least [`CEILING`] of it) at more than this share of its pixels
/// was clipped by a range found too small.
pub const CLIPPED: f64 = 0.01;
/// The share of the planes' ceiling a pixel must reach to count as at it.
pub const CEILING: f32 = 0.97;
/// A clipped pair runs again with its percentile taken this much larger.
pub const WIDEN: f32 = 1.5;

/// Whether `disp` (the model's map at the pair's size, before the filters) presses against the
/// ceiling of the planes `range` ran with.
pub fn clipped(disp: &Tensor<f32>, range: &Range) -> bool {
    let ceiling = CEILING * range.planes as f32 / range.scale;
    let at = disp.data().iter().filter(|&&d| d >= ceiling).count();
    at as f64 > CLIPPED * disp.numel() as f64
}

/// Whether a first pass at `first_scale`, whose percentile is `percentile` pixels of the pair, may
/// have been clipped by the model's `planes`.
pub fn saturated(percentile: f32, first_scale: f32, planes: usize) -> bool {
    percentile * first_scale >= SATURATED * planes as f32
}

/// The range of a pair whose first pass at `first_scale` gave `percentile`: the estimate with its
/// margin, fitted into the model's `planes` by up-sampling (by at most `max_scale`); a larger range
/// runs at the pair's size with more planes, up to [`MAX_PLANES`] times the model's, and beyond
/// that shrunk (by at most 10×); planes at the multiple `multiple` the architecture needs.
pub fn plan(percentile: f32, first_scale: f32, planes: usize, max_scale: f32, multiple: usize) -> Range {
    let max_disp = (MARGIN * percentile + MARGIN_PX / first_scale).ceil().max(1.0);
    let scale = if max_disp <= planes as f32 {
        (planes as f32 / max_disp).min(max_scale)
    } else {
        (MAX_PLANES * planes as f32 / max_disp).clamp(0.1, 1.0)
    };
    let planes = ((max_disp * scale).ceil() as usize).max(planes).div_ceil(multiple) * multiple;
    Range { max_disp: max_disp as usize, scale, planes }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_range_fits_the_estimate_into_the_planes() {
        // 99th percentile 100 px at 0.3×: 110 + 13.3 → 124 px, up-sampled by 1.55 into 192 planes.
        let r = plan(100.0, 0.3, 192, 1.75, 4);
        assert_eq!(r.max_disp, 124);
        assert!((r.scale - 192.0 / 124.0).abs() < 1e-6 && r.planes == 192, "{r:?}");
        // Small ranges stop at the weights' limit; large ones get more planes at the pair's size,
        // up to twice the model's, and beyond that are shrunk.
        assert_eq!(plan(20.0, 0.3, 192, 1.75, 4).scale, 1.75);
        assert_eq!(plan(200.0, 0.3, 192, 1.75, 4), Range { max_disp: 234, scale: 1.0, planes: 236 });
        let big = plan(400.0, 0.3, 192, 1.75, 4);
        assert!((big.scale - 384.0 / 454.0).abs() < 1e-6 && big.planes == 384 && big.max_disp == 454, "{big:?}");
        // Official weights (max_scale 1) never up-sample.
        assert_eq!(plan(50.0, 0.3, 192, 1.0, 12), Range { max_disp: 69, scale: 1.0, planes: 192 });
    }

    #[test]
    fn the_percentile_keeps_to_textured_matchable_consistent_pixels() {
        let (w, h) = (50, 4);
        // Disparity 10 everywhere in both views, 40 at one textured pixel with x ≥ 40, 45 at one
        // that cannot be matched (x < 45), 90 on untextured ones.
        let mut d = vec![10.0f32; w * h];
        let mut trusted = vec![true; w * h];
        d[45] = 40.0;
        d[3] = 45.0;
        for i in [60, 61, 62, 63] {
            d[i] = 90.0;
            trusted[i] = false;
        }
        let right = Tensor::from_vec(&[h, w], vec![10.0; w * h]);
        let disp = Tensor::from_vec(&[h, w], d);
        assert_eq!(percentile(&disp, &right, &trusted, 1.0), Ok(10.0));
        // 40 at the last ten pixels of two rows: in the right view too, at x − 40, or not.
        let mut many = disp.data().to_vec();
        let mut right_many = right.data().to_vec();
        for x in 40..50 {
            many[x] = 40.0;
            many[w + x] = 40.0;
            right_many[x - 40] = 40.0;
            right_many[w + x - 40] = 40.0;
        }
        let many = Tensor::from_vec(&[h, w], many);
        assert_eq!(percentile(&many, &Tensor::from_vec(&[h, w], right_many), &trusted, 1.0), Ok(40.0));
        // Where the right view disagrees by more than 2 px of the first pass, the pixels are dropped.
        assert_eq!(percentile(&many, &right, &trusted, 1.0), Ok(10.0));
        // At 0.1× the views may disagree by 20 px of the pair: 10 against 40 still does not pass.
        let near = Tensor::from_vec(&[h, w], vec![25.0; w * h]);
        assert_eq!(percentile(&many, &near, &trusted, 0.1), Ok(40.0));
        // Too few trusted pixels: their share.
        let none = vec![false; w * h];
        assert_eq!(percentile(&disp, &right, &none, 1.0), Err(0.0));
    }

    #[test]
    fn mirroring_twice_is_the_identity() {
        let img = RgbImage { width: 3, height: 2, planes: (0..18).map(|v| v as f32).collect() };
        assert_eq!(mirrored(&img).planes[..3], [2.0, 1.0, 0.0]);
        assert_eq!(mirrored(&mirrored(&img)), img);
        let map = Tensor::from_vec(&[2, 3], (0..6).map(|v| v as f32).collect());
        assert_eq!(mirrored_map(&map).data(), [2.0, 1.0, 0.0, 5.0, 4.0, 3.0]);
    }

    #[test]
    fn flat_images_have_no_trusted_pixels() {
        let (w, h) = (8, 6);
        let flat = RgbImage { width: w, height: h, planes: vec![0.5; 3 * w * h] };
        assert!(trusted_mask(&flat).iter().all(|t| !t));
        let stripes: Vec<f32> = (0..3 * w * h).map(|i| if i % 2 == 0 { 0.2 } else { 0.8 }).collect();
        let mask = trusted_mask(&RgbImage { width: w, height: h, planes: stripes });
        // Vertical stripes: every pixel but the last column's changes to its right.
        assert_eq!(mask.iter().filter(|&&t| t).count(), w * h - h);
    }

    #[test]
    fn a_map_at_its_ceiling_is_clipped() {
        // 192 planes at 1.5×: the map's ceiling is 128 px of the pair.
        let range = Range { max_disp: 100, scale: 1.5, planes: 192 };
        let map =
            |at: usize| Tensor::from_vec(&[10, 10], (0..100).map(|i| if i < at { 127.0 } else { 60.0 }).collect());
        assert!(!clipped(&map(1), &range));
        assert!(clipped(&map(2), &range));
        // Values at the range's own maximum are not the planes' ceiling.
        let at_max = Tensor::from_vec(&[10, 10], vec![100.0; 100]);
        assert!(!clipped(&at_max, &range));
    }

    #[test]
    fn the_first_pass_is_small_but_not_tiny() {
        assert_eq!(first_pass_scale(1000), 0.3);
        assert_eq!(first_pass_scale(200), 0.48);
        assert_eq!(first_pass_scale(50), 1.0);
        assert!(saturated(580.0, 0.3, 192) && !saturated(500.0, 0.3, 192));
    }
}
