//! The KITTI devkit's `disp_to_color` colormap, for pictures of disparity maps.

use gastereo_core::{Error, Result, Tensor};
use std::path::Path;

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

/// The colour of `d / max_disp` (clamped to [0, 1]); non-finite disparities are black.
pub fn color(d: f32, max_disp: f32) -> [u8; 3] {
    if !d.is_finite() {
        return [0, 0, 0];
    }
    let v = (d / max_disp).clamp(0.0, 1.0);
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
