//! The weighted median of a disparity map guided by the left image: each pixel takes the median of
//! the disparities around it, each weighed by how alike its colour is to the pixel's. Where the
//! network's map is noisy or spills across a depth edge (the 1/4-resolution cost volume spreads
//! the foreground a few pixels over the background), the pixels of the pixel's own surface outvote
//! the others; on held-out synthetic scenes it lowers bad-2.0 by about a point
//! (docs/model-card.md). Weighed by the network's confidence too, the pixels it is sure of outvote
//! the ones it is not: in textureless stretches and halos beside depth edges the unsure pixels take
//! their sure neighbours' disparities (another 0.25 points on held-out scenes). Models record the
//! radius and the confidence's exponent they were chosen with in their metadata; the official
//! checkpoints have none and get no filter.

use gastereo_core::{Error, Result, Tensor};
use gastereo_io::images::RgbImage;
use gastereo_models::weights::Checkpoint;
use rayon::prelude::*;

/// The metadata key of the radius, in pixels of the pair.
pub const RADIUS_KEY: &str = "median_radius";
/// Samples lie this far apart in the window: a ninth of the samples of a dense window of the same
/// reach, and nearly as good on held-out scenes (radius 6: 25 samples instead of 169).
pub const STRIDE: usize = 3;
/// A neighbour's weight is `e^(−Σ|ΔRGB| / SIGMA)`, colours in 0…255.
pub const SIGMA: f32 = 60.0;
/// The metadata key of the confidence's exponent: a neighbour's weight is also multiplied by
/// `(c + CONFIDENCE_FLOOR)^exponent` for its confidence c.
pub const CONFIDENCE_KEY: &str = "median_confidence";
/// Keeps a neighbour the network is not sure of in the vote, with a small say.
pub const CONFIDENCE_FLOOR: f32 = 0.05;

/// The filter: its radius in pixels of the pair, and the exponent of the confidence that weighs
/// each neighbour too, if any.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Median {
    pub radius: usize,
    pub by_confidence: Option<f32>,
}

/// The radius `flag` asks for (0: none), else the one `ckpt` records, else none.
pub fn radius(ckpt: &Checkpoint, flag: Option<usize>) -> Result<Option<usize>> {
    crate::metadata::pixels(ckpt, RADIUS_KEY, flag)
}

/// The filter the flags ask for, else as `ckpt` records it: `radius_flag` as [`radius`], and the
/// confidence's exponent `by_confidence` (0: unweighted) else the one `ckpt` records, else none.
pub fn settings(ckpt: &Checkpoint, radius_flag: Option<usize>, by_confidence: Option<f32>) -> Result<Option<Median>> {
    let Some(radius) = radius(ckpt, radius_flag)? else { return Ok(None) };
    let exponent = match (by_confidence, ckpt.meta.get(CONFIDENCE_KEY)) {
        (Some(e), _) => e,
        (None, None) => 0.0,
        (None, Some(s)) => s.parse::<f32>().ok().filter(|e| e.is_finite() && *e >= 0.0).ok_or_else(|| {
            Error::weights(&ckpt.path, format!("metadata {CONFIDENCE_KEY} {s:?} is not an exponent of at least 0"))
        })?,
    };
    Ok(Some(Median { radius, by_confidence: (exponent > 0.0).then_some(exponent) }))
}

/// ", weighted median r 8" (", weighted median r 8 by confidence^1") for a summary, or nothing.
pub fn describe(median: Option<Median>) -> String {
    median.map_or(String::new(), |m| {
        let by = m.by_confidence.map_or(String::new(), |e| format!(" by confidence^{e}"));
        format!(", weighted median r {}{by}", m.radius)
    })
}

/// The filtered `disp` (H × W) of `image` (the same size): for each pixel, over the samples at
/// offsets −r, −r + STRIDE, …, r in each direction (clamped to the image), the smallest disparity
/// whose samples at or below it carry at least half the weight.
pub fn weighted_median(disp: &Tensor<f32>, image: &RgbImage, radius: usize) -> Result<Tensor<f32>> {
    Ok(filter(disp, None, image, radius, None)?.0)
}

/// [`weighted_median`], each neighbour also weighed by its confidence `conf` to the power
/// `by_confidence` (if any), and the confidence of the sample each pixel took (the confidence of
/// the disparity it now has).
pub fn weighted_median_confident(
    disp: &Tensor<f32>,
    conf: &Tensor<f32>,
    image: &RgbImage,
    radius: usize,
    by_confidence: Option<f32>,
) -> Result<(Tensor<f32>, Tensor<f32>)> {
    let (disp, conf) = filter(disp, Some(conf), image, radius, by_confidence)?;
    Ok((disp, conf.expect("a confidence was given")))
}

fn filter(
    disp: &Tensor<f32>,
    conf: Option<&Tensor<f32>>,
    image: &RgbImage,
    radius: usize,
    by_confidence: Option<f32>,
) -> Result<(Tensor<f32>, Option<Tensor<f32>>)> {
    let (h, w) = (image.height, image.width);
    for (what, t) in [("disparity", Some(disp)), ("confidence", conf)] {
        if let Some(t) = t.filter(|t| t.shape() != [h, w]) {
            return Err(Error::Invalid(format!("a {:?} {what} map for a {w}×{h} image", t.shape())));
        }
    }
    // Colours as integers 0…255, so that a weight is a table look-up.
    let plane = |c: usize| &image.planes[c * h * w..(c + 1) * h * w];
    let rgb: Vec<[i16; 3]> =
        (0..h * w).map(|i| [0, 1, 2].map(|c| (plane(c)[i].clamp(0.0, 1.0) * 255.0).round() as i16)).collect();
    let weight: Vec<f32> = (0..=3 * 255).map(|d| (-(d as f32) / SIGMA).exp()).collect();
    let steps: Vec<isize> = (-(radius as isize)..=radius as isize).step_by(STRIDE).collect();
    let confidence = |q: usize| conf.map_or(0.0, |c| c.data()[q]);
    let say: Option<Vec<f32>> = by_confidence.zip(conf).map(|(e, c)| {
        c.data().iter().map(|&c| (finite_or_zero(c).clamp(0.0, 1.0) + CONFIDENCE_FLOOR).powf(e)).collect()
    });
    // Each pixel's disparity and the confidence of the sample it took.
    let mut out = vec![(0.0f32, 0.0f32); h * w];
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let mut samples = Vec::with_capacity(steps.len() * steps.len());
        for (x, o) in row.iter_mut().enumerate() {
            let centre = rgb[y * w + x];
            samples.clear();
            for &dy in &steps {
                let sy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                for &dx in &steps {
                    let q = sy * w + (x as isize + dx).clamp(0, w as isize - 1) as usize;
                    let dist: i16 = (0..3).map(|c| (rgb[q][c] - centre[c]).abs()).sum();
                    let weight = weight[dist as usize] * say.as_ref().map_or(1.0, |s| s[q]);
                    samples.push(Sample { value: disp.data()[q], weight, conf: confidence(q) });
                }
            }
            let half = 0.5 * samples.iter().map(|s| s.weight).sum::<f32>();
            let chosen = select(&mut samples, half);
            *o = (chosen.value, chosen.conf);
        }
    });
    let (values, confs): (Vec<f32>, Vec<f32>) = out.into_iter().unzip();
    Ok((Tensor::from_vec(&[h, w], values), conf.map(|_| Tensor::from_vec(&[h, w], confs))))
}

fn finite_or_zero(c: f32) -> f32 {
    if c.is_finite() {
        c
    } else {
        0.0
    }
}

/// A neighbour's disparity, its weight and its confidence.
#[derive(Clone, Copy, Debug)]
struct Sample {
    value: f32,
    weight: f32,
    conf: f32,
}

/// The smallest value of `s` whose samples at or below it weigh at least `half` (the first such
/// sample in `s`'s final order, of those with that value): quickselect with three-way partitions,
/// on average a few passes over the samples.
fn select(s: &mut [Sample], half: f32) -> Sample {
    let (mut lo, mut hi, mut below) = (0, s.len(), 0.0f32);
    loop {
        let part = &mut s[lo..hi];
        let n = part.len();
        let pivot = median_of_three(part[0].value, part[n / 2].value, part[n - 1].value);
        // [less | equal | greater] by a Dutch-flag pass.
        let (mut lt, mut i, mut gt) = (0, 0, n);
        while i < gt {
            if part[i].value < pivot {
                part.swap(lt, i);
                lt += 1;
                i += 1;
            } else if part[i].value > pivot {
                gt -= 1;
                part.swap(i, gt);
            } else {
                i += 1;
            }
        }
        let less: f32 = part[..lt].iter().map(|s| s.weight).sum();
        let equal: f32 = part[lt..gt].iter().map(|s| s.weight).sum();
        if lt > 0 && below + less >= half {
            hi = lo + lt;
        } else if below + less + equal >= half || gt == n {
            return part[lt];
        } else {
            below += less + equal;
            lo += gt;
        }
    }
}

fn median_of_three(a: f32, b: f32, c: f32) -> f32 {
    a.max(b).min(a.min(b).max(c))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The definition, by sorting: the first value whose running weight reaches half the total.
    fn by_sorting(s: &[(f32, f32)]) -> f32 {
        let mut s = s.to_vec();
        s.sort_by(|a, b| a.0.total_cmp(&b.0));
        let half = 0.5 * s.iter().map(|s| s.1).sum::<f32>();
        let mut run = 0.0;
        s.iter()
            .find(|v| {
                run += v.1;
                run >= half
            })
            .map_or(f32::NAN, |v| v.0)
    }

    /// A dark left half at disparity 10 and a bright right half at 30, the step blurred over 4
    /// pixels as the network's maps blur depth edges: the filter puts each side back on its
    /// value, while an unguided median of the same window leaves pixels beside the step wrong.
    #[test]
    fn weighted_median_follows_the_image_across_a_depth_edge() {
        let (w, h) = (40, 9);
        let bright = |x: usize| x >= 20;
        let planes = (0..3 * h * w).map(|i| if bright(i % w) { 0.9 } else { 0.1 }).collect();
        let image = RgbImage { width: w, height: h, planes };
        let blurred = |x: usize| 10.0 + 20.0 * ((x as f32 - 17.5) / 4.0).clamp(0.0, 1.0);
        let disp = Tensor::from_vec(&[h, w], (0..h * w).map(|i| blurred(i % w)).collect());
        let out = weighted_median(&disp, &image, 6).unwrap();
        for (i, &d) in out.data().iter().enumerate() {
            let want = if bright(i % w) { 30.0 } else { 10.0 };
            assert_eq!(d, want, "pixel ({}, {}): {d}", i % w, i / w);
        }
        // Each pixel's confidence names it: the filter hands on the confidence of the pixel whose
        // disparity it took.
        let named = Tensor::from_vec(&[h, w], (0..h * w).map(|i| i as f32).collect());
        let (same, conf) = weighted_median_confident(&disp, &named, &image, 6, None).unwrap();
        assert_eq!(same, out);
        for (&c, &d) in conf.data().iter().zip(out.data()) {
            assert_eq!(disp.data()[c as usize], d, "the confidence of pixel {c}, whose disparity is not {d}");
        }
        let alike = RgbImage { width: w, height: h, planes: vec![0.5; 3 * h * w] };
        let unguided = weighted_median(&disp, &alike, 6).unwrap();
        assert!((unguided.data()[18] - 10.0).abs() > 2.0 && (unguided.data()[21] - 30.0).abs() > 2.0);
        let wrong = Tensor::from_vec(&[h, w - 1], vec![0.0; h * (w - 1)]);
        let err = weighted_median(&wrong, &image, 6).unwrap_err().to_string();
        assert!(err.contains("40×9"), "{err}");
    }

    /// One colour, disparity 10 left of column 20 where the network is unsure (confidence 0) and 30
    /// from it where it is sure (1): unweighted, each side keeps its value; weighed by confidence,
    /// every unsure pixel with a sure sample in its window (3 px apart, to 6 px away) takes 30.
    #[test]
    fn weighted_median_by_confidence_hands_unsure_pixels_their_sure_neighbours_disparity() {
        let (w, h) = (40, 5);
        let image = RgbImage { width: w, height: h, planes: vec![0.5; 3 * h * w] };
        let disp = Tensor::from_vec(&[h, w], (0..h * w).map(|i| if i % w < 20 { 10.0 } else { 30.0 }).collect());
        let conf = Tensor::from_vec(&[h, w], (0..h * w).map(|i| if i % w < 20 { 0.0 } else { 1.0 }).collect());
        let (plain, _) = weighted_median_confident(&disp, &conf, &image, 6, None).unwrap();
        assert_eq!(plain.data()[17], 10.0, "three samples of 10 against two of 30");
        let (sure, took) = weighted_median_confident(&disp, &conf, &image, 6, Some(1.0)).unwrap();
        for x in 0..w {
            let want = if x >= 14 { 30.0 } else { 10.0 };
            assert_eq!(sure.data()[x], want, "column {x}");
            assert_eq!(took.data()[x], if x >= 14 { 1.0 } else { 0.0 }, "the confidence column {x} took");
        }
    }

    #[test]
    fn select_is_the_sorted_definition() {
        let mut rng = fastrand::Rng::with_seed(5);
        for n in [1, 2, 3, 7, 81, 200] {
            for round in 0..200 {
                // Repeated values too (rounded to quarters), and weights from 0 to 1.
                let s: Vec<(f32, f32)> =
                    (0..n).map(|_| (((rng.f32() * 40.0) * 4.0).round() / 4.0, rng.f32())).collect();
                let half = 0.5 * s.iter().map(|s| s.1).sum::<f32>();
                // Each sample's confidence says which it was.
                let mut samples: Vec<Sample> = s
                    .iter()
                    .enumerate()
                    .map(|(i, &(value, weight))| Sample { value, weight, conf: i as f32 })
                    .collect();
                let got = select(&mut samples, half);
                assert_eq!(got.value, by_sorting(&s), "n {n}, round {round}: {s:?}");
                assert_eq!(s[got.conf as usize].0, got.value, "the sample taken carries the value");
            }
        }
    }
}
