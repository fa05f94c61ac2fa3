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

/// Writes a colorized PNG of `disp` (H × W).
pub fn write_png(path: &Path, disp: &Tensor<f32>, max_disp: f32) -> Result<()> {
    let [h, w] = *disp.shape() else { panic!("a disparity map is H × W") };
    let mut img = image::RgbImage::new(w as u32, h as u32);
    for (i, px) in img.pixels_mut().enumerate() {
        *px = image::Rgb(color(disp.data()[i], max_disp));
    }
    crate::disparity::atomically(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png).map_err(|e| Error::file(path, e))
    })
}
