//! The left border: pixels whose match would lie left of the right image's edge (x − d < 0), which
//! the right view never shows. The network has nothing to match there and guesses; on held-out
//! synthetic scenes half to three quarters of its border pixels were off by more than 2 px, and on
//! the Aloe pair 75 %, a quarter of all its bad pixels. What a stereo method can assume instead is
//! that the surface seen beside the border goes on into it: each row's border takes the line
//! fitted to the first `fit` matchable pixels to its right. The fit is Theil–Sen (the median of
//! the slopes between every two samples, then the median intercept), so a few wrong disparities
//! among the samples (a thin object's edge) do not tilt it. On held-out scenes this lowered bad-2
//! on six sets of seven (docs/model-card.md).

use gastereo_core::{Result, Tensor};
use gastereo_models::weights::Checkpoint;
use rayon::prelude::*;

/// The metadata key of the fit's length, in pixels of the pair.
pub const FIT_KEY: &str = "border_fit";

/// The fit's length `flag` asks for (0: none), else the one `ckpt` records, else none.
pub fn fit(ckpt: &Checkpoint, flag: Option<usize>) -> Result<Option<usize>> {
    crate::metadata::pixels(ckpt, FIT_KEY, flag)
}

/// ", left border fitted to 48 px" for a summary, or nothing.
pub fn describe(fit: Option<usize>) -> String {
    fit.map_or(String::new(), |n| format!(", left border fitted to {n} px"))
}

/// `disp` (H × W) with each row's left border extrapolated from the line through its first `fit`
/// matchable pixels: at x, the line's value, but at least x (nearer and the pixel would be
/// matchable, so the network would have seen its match) and at most `max_disp`. Rows with fewer
/// than 4 samples take their first matchable pixel's disparity.
pub fn extrapolate(disp: &Tensor<f32>, fit: usize, max_disp: f32) -> Tensor<f32> {
    let [h, w] = *disp.shape() else { unreachable!("a disparity map is (H, W)") };
    let mut out = disp.data().to_vec();
    out.par_chunks_mut(w).for_each(|row| {
        let Some(x0) = first_matchable(row).filter(|&x0| x0 > 0) else { return };
        let samples: Vec<(f64, f64)> =
            row[x0..(x0 + fit).min(w)].iter().enumerate().map(|(i, &d)| ((x0 + i) as f64, f64::from(d))).collect();
        let line = theil_sen(&samples).unwrap_or((f64::from(row[x0]), 0.0));
        for (x, d) in row[..x0].iter_mut().enumerate() {
            let x = x as f64;
            *d = (line.0 + line.1 * x).max(x).clamp(0.0, f64::from(max_disp)) as f32;
        }
    });
    Tensor::from_vec(&[h, w], out)
}

/// The confidence `conf` of `disp` (both H × W) with the pixels [`extrapolate`] replaces at 0:
/// their match lies outside the right view, so their disparity is a guess.
pub fn unconfident(disp: &Tensor<f32>, conf: &Tensor<f32>) -> Tensor<f32> {
    let [h, w] = *disp.shape() else { unreachable!("a disparity map is (H, W)") };
    let mut out = conf.data().to_vec();
    for (row, c) in disp.data().chunks_exact(w).zip(out.chunks_exact_mut(w)) {
        if let Some(x0) = first_matchable(row) {
            c[..x0].fill(0.0);
        }
    }
    Tensor::from_vec(&[h, w], out)
}

/// The first pixel of a row whose match `x − d` lies in the right view.
fn first_matchable(row: &[f32]) -> Option<usize> {
    row.iter().enumerate().position(|(x, &d)| x as f32 - d >= 0.0)
}

/// (intercept, slope) of the Theil–Sen line through `samples` (x, y), or `None` below 4 samples.
fn theil_sen(samples: &[(f64, f64)]) -> Option<(f64, f64)> {
    if samples.len() < 4 {
        return None;
    }
    let mut slopes = Vec::with_capacity(samples.len() * (samples.len() - 1) / 2);
    for (i, a) in samples.iter().enumerate() {
        slopes.extend(samples[i + 1..].iter().map(|b| (b.1 - a.1) / (b.0 - a.0)));
    }
    let slope = median(&mut slopes);
    let mut intercepts: Vec<f64> = samples.iter().map(|s| s.1 - slope * s.0).collect();
    Some((median(&mut intercepts), slope))
}

/// The median, the mean of the middle two for an even count.
fn median(v: &mut [f64]) -> f64 {
    let n = v.len();
    let (_, &mut upper, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return upper;
    }
    let lower = v[..n / 2].iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x));
    0.5 * (lower + upper)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row on the slanted plane d = 30 + 0.2·x, its border (x < d) replaced by guesses: the
    /// fit puts the plane back there and leaves the matchable pixels as they were.
    #[test]
    fn the_border_continues_the_surface_beside_it() {
        let (h, w) = (3, 120);
        let plane = |x: usize| 30.0 + 0.2 * x as f32;
        let truth: Vec<f32> = (0..h * w).map(|i| plane(i % w)).collect();
        let mut guessed = truth.clone();
        for (i, d) in guessed.iter_mut().enumerate() {
            if ((i % w) as f32) < *d {
                *d = if i % 2 == 0 { 70.0 } else { 60.0 - (i % 7) as f32 };
            }
        }
        let out = extrapolate(&Tensor::from_vec(&[h, w], guessed.clone()), 48, 192.0);
        for (i, (&o, &t)) in out.data().iter().zip(&truth).enumerate() {
            let x = (i % w) as f32;
            if x >= t {
                assert_eq!(o, guessed[i], "a matchable pixel at x {x} changed");
            } else {
                assert!((o - t).abs() < 1e-3, "border pixel x {x}: {o} against the plane's {t}");
            }
        }
        let half = Tensor::from_vec(&[h, w], vec![0.5; h * w]);
        let conf = unconfident(&Tensor::from_vec(&[h, w], guessed), &half);
        for (i, (&c, &t)) in conf.data().iter().zip(&truth).enumerate() {
            let x = (i % w) as f32;
            assert_eq!(c, if x >= t { 0.5 } else { 0.0 }, "confidence at x {x}");
        }
    }

    /// Wrong disparities among a quarter of the samples do not tilt the line.
    #[test]
    fn a_few_wrong_samples_do_not_tilt_the_fit() {
        let w = 100;
        let mut row: Vec<f32> = (0..w).map(|x| 20.0 - 0.1 * x as f32).collect();
        let x0 = (0..w).position(|x| x as f32 >= row[x]).unwrap();
        for k in (0..48).step_by(4) {
            row[x0 + k] = 60.0f32.min(x0 as f32 + k as f32);
        }
        let out = extrapolate(&Tensor::from_vec(&[1, w], row), 48, 192.0);
        for x in 0..x0 {
            let want = 20.0 - 0.1 * x as f32;
            assert!((out.data()[x] - want).abs() < 0.05, "x {x}: {} against {want}", out.data()[x]);
        }
    }

    /// The extrapolation keeps each border pixel unmatchable (d ≥ x) and within the range, and
    /// leaves a map without a border alone.
    #[test]
    fn the_fill_stays_unmatchable_and_in_range() {
        let w = 64;
        // Steeply nearer to the left: the line would pass the range.
        let falling: Vec<f32> = (0..w).map(|x| if x < 50 { 60.0 } else { 50.0 - 3.0 * (x as f32 - 50.0) }).collect();
        let out = extrapolate(&Tensor::from_vec(&[1, w], falling.clone()), 16, 192.0);
        let x0 = (0..w).position(|x| x as f32 >= falling[x]).unwrap();
        assert!((0..x0).all(|x| out.data()[x] <= 192.0 && out.data()[x] >= x as f32));
        assert!((0..x0).any(|x| out.data()[x] == 192.0), "the steep line is capped at the range");
        // Gently farther to the left: the line would fall below x.
        let rising: Vec<f32> = (0..w).map(|x| if x < 30 { 50.0 } else { 20.0 + 0.5 * (x as f32 - 30.0) }).collect();
        let out = extrapolate(&Tensor::from_vec(&[1, w], rising), 20, 192.0);
        assert!((0..30).all(|x| out.data()[x] >= x as f32), "{:?}", &out.data()[..30]);
        let flat = Tensor::from_vec(&[2, w], vec![0.0; 2 * w]);
        assert_eq!(extrapolate(&flat, 48, 192.0).data(), flat.data());
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
    }
}
