//! Reading stereo images: PNG (8 or 16 bit, gray, RGB or RGBA) and JPEG, as RGB planes.

use gastereo_core::{Error, Result};
use std::path::Path;

/// An image as three planes (R, G, B) of `height × width` values in [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    pub planes: Vec<f32>,
}

/// Reads an image; gray ones are replicated to RGB and alpha is dropped, as the official code
/// uses channels 0..2.
pub fn read_rgb(path: &Path) -> Result<RgbImage> {
    if !path.exists() {
        return Err(Error::file(path, "no such file"));
    }
    let img = image::open(path).map_err(|e| Error::file(path, format!("not a readable image: {e}")))?;
    let rgb = img.to_rgb32f();
    let (width, height) = (rgb.width() as usize, rgb.height() as usize);
    let mut planes = vec![0.0; 3 * width * height];
    for (i, px) in rgb.pixels().enumerate() {
        for c in 0..3 {
            planes[c * width * height + i] = px[c];
        }
    }
    Ok(RgbImage { width, height, planes })
}

impl RgbImage {
    /// Resized bicubically (Catmull-Rom, PIL's bicubic filter), values clamped to [0, 1].
    pub fn resized(&self, width: usize, height: usize) -> RgbImage {
        let hw = self.width * self.height;
        let img = image::Rgb32FImage::from_fn(self.width as u32, self.height as u32, |x, y| {
            let i = y as usize * self.width + x as usize;
            image::Rgb([self.planes[i], self.planes[hw + i], self.planes[2 * hw + i]])
        });
        let big = image::imageops::resize(&img, width as u32, height as u32, image::imageops::FilterType::CatmullRom);
        let n = width * height;
        let mut planes = vec![0.0; 3 * n];
        for (i, px) in big.pixels().enumerate() {
            for k in 0..3 {
                planes[k * n + i] = px.0[k].clamp(0.0, 1.0);
            }
        }
        RgbImage { width, height, planes }
    }
}
