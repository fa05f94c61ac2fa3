//! Colour maps for pictures of disparity maps: the KITTI devkit's `disp_to_color` (the default),
//! turbo, magma and gray, over a range of values; and the KITTI devkit's error colours.

use gastereo_core::{Error, Result, Tensor};
use std::path::Path;
use std::str::FromStr;

/// The colour maps of `--colormap`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Colormap {
    /// The KITTI devkit's `disp_to_color`: black, blue, red, magenta, green, cyan, yellow, white.
    #[default]
    Kitti,
    /// Google's turbo (perceptual, a rainbow without its flaws).
    Turbo,
    /// Matplotlib's magma (perceptually uniform, prints in gray).
    Magma,
    /// Black to white.
    Gray,
}

impl Colormap {
    pub const NAMES: [&str; 4] = ["kitti", "turbo", "magma", "gray"];

    pub fn name(self) -> &'static str {
        Colormap::NAMES[self as usize]
    }

    /// The colour of `t` in [0, 1] (clamped); black for a value that is not finite.
    pub fn at(self, t: f32) -> [u8; 3] {
        if !t.is_finite() {
            return [0, 0, 0];
        }
        let t = t.clamp(0.0, 1.0);
        let of = |c: colorous::Color| [c.r, c.g, c.b];
        match self {
            Colormap::Kitti => kitti(t),
            Colormap::Turbo => of(colorous::TURBO.eval_continuous(t as f64)),
            Colormap::Magma => of(colorous::MAGMA.eval_continuous(t as f64)),
            Colormap::Gray => [(t * 255.0).round() as u8; 3],
        }
    }
}

impl FromStr for Colormap {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Colormap, String> {
        let all = [Colormap::Kitti, Colormap::Turbo, Colormap::Magma, Colormap::Gray];
        let found = Colormap::NAMES.iter().position(|n| *n == s);
        found.map(|i| all[i]).ok_or_else(|| format!("{s:?}: one of {}", Colormap::NAMES.join(", ")))
    }
}

/// The values the colour map's ends stand for (`--range LO:HI`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span {
    pub lo: f32,
    pub hi: f32,
}

impl FromStr for Span {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Span, String> {
        let bad = || format!("{s:?}: expected LO:HI with LO < HI, such as 0:128");
        let (lo, hi) = s.split_once(':').ok_or_else(bad)?;
        let (lo, hi): (f32, f32) = (lo.trim().parse().map_err(|_| bad())?, hi.trim().parse().map_err(|_| bad())?);
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(bad());
        }
        Ok(Span { lo, hi })
    }
}

impl Span {
    /// 0 to the 99th percentile of the map's finite values: the nearest percent of the pixels
    /// (often a few spurious ones) would otherwise squeeze the colours of the rest.
    pub fn of(disp: &Tensor<f32>) -> Span {
        let mut finite: Vec<f32> = disp.data().iter().copied().filter(|v| v.is_finite()).collect();
        let top = if finite.is_empty() {
            0.0
        } else {
            let k = ((finite.len() - 1) as f64 * 0.99).round() as usize;
            *finite.select_nth_unstable_by(k, f32::total_cmp).1
        };
        Span { lo: 0.0, hi: top.max(f32::MIN_POSITIVE) }
    }

    /// `v` as a fraction of the span (not clamped).
    pub fn unit(&self, v: f32) -> f32 {
        (v - self.lo) / (self.hi - self.lo)
    }

    /// "0–62.4 px" in `unit`: px for disparities, the baseline's for depth, "" for confidence.
    pub fn describe(&self, unit: &str) -> String {
        let step = self.hi - self.lo;
        with_unit(format!("{}–{}", tick(self.lo, step), tick(self.hi, step)), unit)
    }
}

/// `text` followed by `unit`, where there is one.
pub fn with_unit(text: String, unit: &str) -> String {
    if unit.is_empty() {
        text
    } else {
        format!("{text} {unit}")
    }
}

/// A number `v` on a scale with ticks (or ends) `step` apart: one decimal, more where they are
/// closer than 1 (0.25, not 0.3, on a 0–1 scale), trailing zeros dropped.
pub fn tick(v: f32, step: f32) -> String {
    let decimals = if step >= 1.0 { 1 } else { (1 - step.log10().floor() as i32).min(4) as usize };
    let text = format!("{v:.decimals$}");
    let text = text.trim_end_matches('0').trim_end_matches('.');
    if text == "-0" {
        "0".into()
    } else {
        text.into()
    }
}

/// The colours of `disp` in `map` over `span` as RGB bytes, row by row; values that are not
/// finite (unknown) are black.
pub fn paint(disp: &Tensor<f32>, map: Colormap, span: Span) -> Vec<u8> {
    disp.data().iter().flat_map(|&d| map.at(span.unit(d))).collect()
}

/// (r, g, b, weight) knots of `disp_to_color`.
const KNOTS: [[f32; 4]; 8] = [
    [0.0, 0.0, 0.0, 114.0],
    [0.0, 0.0, 1.0, 185.0],
    [1.0, 0.0, 0.0, 114.0],
    [1.0, 0.0, 1.0, 174.0],
    [0.0, 1.0, 0.0, 114.0],
    [0.0, 1.0, 1.0, 185.0],
    [1.0, 1.0, 0.0, 114.0],
    [1.0, 1.0, 1.0, 0.0],
];

/// The KITTI colour of `d / max_disp` (clamped to [0, 1]); non-finite disparities are black.
pub fn color(d: f32, max_disp: f32) -> [u8; 3] {
    Colormap::Kitti.at(d / max_disp)
}

/// `disp_to_color` at `v` in [0, 1].
fn kitti(v: f32) -> [u8; 3] {
    let total: f32 = KNOTS[..7].iter().map(|k| k[3]).sum();
    let mut start = 0.0;
    for i in 0..7 {
        let width = KNOTS[i][3] / total;
        if v <= start + width || i == 6 {
            let t = ((v - start) / width).clamp(0.0, 1.0);
            let (a, b) = (KNOTS[i], KNOTS[i + 1]);
            return [0, 1, 2].map(|c| (((1.0 - t) * a[c] + t * b[c]) * 255.0).round() as u8);
        }
        start += width;
    }
    unreachable!("the last bin takes the rest")
}

/// The colour scale's top: `max_disp`, else the largest finite disparity of `disp` (above 0).
pub fn top(max_disp: Option<f32>, disp: &Tensor<f32>) -> f32 {
    let largest = || disp.data().iter().filter(|v| v.is_finite()).fold(0.0f32, |m, &v| m.max(v));
    max_disp.unwrap_or_else(largest).max(f32::MIN_POSITIVE)
}

/// The colours of `disp` as RGB bytes, row by row.
pub fn colorize(disp: &Tensor<f32>, max_disp: f32) -> Vec<u8> {
    disp.data().iter().flat_map(|&d| color(d, max_disp)).collect()
}

/// Writes a colorized PNG of `disp` (H × W).
pub fn write_png(path: &Path, disp: &Tensor<f32>, max_disp: f32) -> Result<()> {
    let [h, w] = *disp.shape() else { panic!("a disparity map is H × W") };
    save(path, h, w, |i| color(disp.data()[i], max_disp))
}

/// The KITTI devkit's error colours (`disp_error_image`): upper bounds of each bin, in units of
/// the threshold, and their colours. Blues lie within the threshold, reds beyond it.
const ERROR_BINS: [(f32, [u8; 3]); 10] = [
    (0.0625, [49, 54, 149]),
    (0.125, [69, 117, 180]),
    (0.25, [116, 173, 209]),
    (0.5, [171, 217, 233]),
    (1.0, [224, 243, 248]),
    (2.0, [254, 224, 144]),
    (4.0, [253, 174, 97]),
    (8.0, [244, 109, 67]),
    (16.0, [215, 48, 39]),
    (f32::INFINITY, [165, 0, 38]),
];

/// The colour of the error |d − gt| in units of `threshold` pixels; unknown ground truth (0,
/// +inf, NaN) is black.
pub fn error_color(d: f32, gt: f32, threshold: f32) -> [u8; 3] {
    if !(gt > 0.0 && gt.is_finite()) {
        return [0, 0, 0];
    }
    let e = (d - gt).abs() / threshold;
    ERROR_BINS.iter().find(|(bound, _)| e < *bound).map_or([165, 0, 38], |(_, c)| *c)
}

/// Writes `pixel(i)` for every pixel of an `h × w` picture as a PNG.
fn save(path: &Path, h: usize, w: usize, pixel: impl Fn(usize) -> [u8; 3]) -> Result<()> {
    let mut img = image::RgbImage::new(w as u32, h as u32);
    for (i, px) in img.pixels_mut().enumerate() {
        *px = image::Rgb(pixel(i));
    }
    gastereo_core::files::atomically(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png).map_err(|e| Error::file(path, e))
    })
}

/// Writes a PNG of the errors of `disp` against `gt` (both H × W), colour-coded by
/// [`error_color`].
pub fn write_error_png(path: &Path, disp: &Tensor<f32>, gt: &Tensor<f32>, threshold: f32) -> Result<()> {
    let [h, w] = *disp.shape() else { panic!("a disparity map is H × W") };
    if gt.shape() != disp.shape() {
        return Err(Error::Invalid(format!("the disparity map is {w}×{h} but its ground truth is {:?}", gt.shape())));
    }
    save(path, h, w, |i| error_color(disp.data()[i], gt.data()[i], threshold))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_maps_have_their_published_ends() {
        assert_eq!(Colormap::Kitti.at(0.0), [0, 0, 0]);
        assert_eq!(Colormap::Kitti.at(1.0), [255, 255, 255]);
        // Magma's first and last entries (matplotlib's table); turbo is colorous's polynomial fit
        // of Google's table: dark at both ends, bright green-yellow in the middle.
        assert_eq!(Colormap::Magma.at(0.0), [0, 0, 4]);
        assert_eq!(Colormap::Magma.at(1.0), [252, 253, 191]);
        let light = |c: [u8; 3]| c.iter().map(|&v| v as u32).sum::<u32>();
        let turbo = [0.0, 0.5, 1.0].map(|t| Colormap::Turbo.at(t));
        assert!(light(turbo[1]) > 2 * light(turbo[0]).max(light(turbo[2])), "{turbo:?}");
        assert!(turbo[2][0] > 2 * turbo[2][2], "turbo ends in red: {turbo:?}");
        let magma: Vec<u32> = (0..=10).map(|k| light(Colormap::Magma.at(k as f32 / 10.0))).collect();
        assert!(magma.windows(2).all(|w| w[0] < w[1]), "magma brightens steadily: {magma:?}");
        assert_eq!(Colormap::Gray.at(0.5), [128; 3]);
        assert_eq!(Colormap::Turbo.at(f32::NAN), [0, 0, 0]);
        assert_eq!(Colormap::Gray.at(7.0), [255; 3]);
        assert_eq!("magma".parse::<Colormap>(), Ok(Colormap::Magma));
        assert!("jet".parse::<Colormap>().unwrap_err().contains("kitti, turbo, magma, gray"));
    }

    #[test]
    fn spans_parse_and_default_to_the_99th_percentile() {
        assert_eq!("2:64.5".parse::<Span>(), Ok(Span { lo: 2.0, hi: 64.5 }));
        for bad in ["64", "64:2", "a:b", "1:1", "0:inf"] {
            assert!(bad.parse::<Span>().is_err(), "{bad}");
        }
        // 0..=99 and one far outlier: the 99th percentile of 101 values is the 100th smallest.
        let mut v: Vec<f32> = (0..100).map(|i| i as f32).collect();
        v.push(1000.0);
        v.push(f32::INFINITY);
        let span = Span::of(&Tensor::from_vec(&[1, 102], v));
        assert_eq!(span, Span { lo: 0.0, hi: 99.0 });
        assert_eq!(span.describe("px"), "0–99 px");
        assert_eq!(Span { lo: 0.0, hi: 1.0 }.describe(""), "0–1");
        assert_eq!(Span { lo: 0.0, hi: 62.44 }.describe("px"), "0–62.4 px");
        assert_eq!(Span { lo: 0.0, hi: 0.025 }.describe(""), "0–0.025");
    }

    #[test]
    fn ticks_have_the_decimals_their_spacing_needs() {
        let five = |span: Span| -> Vec<String> {
            let step = (span.hi - span.lo) / 4.0;
            (0..5).map(|k| tick(span.lo + k as f32 * step, step)).collect()
        };
        assert_eq!(five(Span { lo: 0.0, hi: 62.4 }), ["0", "15.6", "31.2", "46.8", "62.4"]);
        assert_eq!(five(Span { lo: 0.0, hi: 1.0 }), ["0", "0.25", "0.5", "0.75", "1"]);
        assert_eq!(five(Span { lo: 0.0, hi: 0.1 }), ["0", "0.025", "0.05", "0.075", "0.1"]);
        assert_eq!(five(Span { lo: 0.0, hi: 192.0 }), ["0", "48", "96", "144", "192"]);
    }
}
