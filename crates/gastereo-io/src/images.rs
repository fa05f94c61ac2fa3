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
