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
        return Err(Error::missing(path));
    }
    let img = image::open(path).map_err(|e| Error::file(path, format!("not a readable image: {e}")))?;
    Ok(planar(&img))
}

/// An image file's bytes (PNG or JPEG) decoded as [`read_rgb`] decodes the file; `name` says which
/// image an error is about.
pub fn decode_rgb(name: &str, bytes: &[u8]) -> Result<RgbImage> {
    let img =
        image::load_from_memory(bytes).map_err(|e| Error::Invalid(format!("{name}: not a readable image: {e}")))?;
    Ok(planar(&img))
}

/// The RGB planes of a decoded image, by the same conversion for files and for pixels in memory.
fn planar(img: &image::DynamicImage) -> RgbImage {
    let rgb = img.to_rgb32f();
    let (width, height) = (rgb.width() as usize, rgb.height() as usize);
    let mut planes = vec![0.0; 3 * width * height];
    for (i, px) in rgb.pixels().enumerate() {
        for c in 0..3 {
            planes[c * width * height + i] = px[c];
        }
    }
    RgbImage { width, height, planes }
}

/// Pixels in memory, row-major and interleaved (`height × width × channels`): 8 or 16 bit over
/// their full range, or floats in [0, 1].
pub enum Pixels {
    U8(Vec<u8>),
    U16(Vec<u16>),
    F32(Vec<f32>),
}

impl RgbImage {
    /// An image from pixels in memory with 1 (gray), 2 (gray, alpha), 3 (RGB) or 4 (RGBA)
    /// channels, converted as [`read_rgb`] converts a file of the same pixels: `name` says which
    /// image a bad size or value is in.
    pub fn from_pixels(name: &str, width: usize, height: usize, channels: usize, pixels: Pixels) -> Result<RgbImage> {
        let bad = |why: String| Error::Invalid(format!("{name}: {why}"));
        if width == 0 || height == 0 {
            return Err(bad(format!("an image of {width}×{height} pixels is empty")));
        }
        let len = match &pixels {
            Pixels::U8(v) => v.len(),
            Pixels::U16(v) => v.len(),
            Pixels::F32(v) => v.len(),
        };
        if !(1..=4).contains(&channels) || len != width * height * channels {
            return Err(bad(format!("{len} values are not {height}×{width}×{channels} pixels of 1 to 4 channels")));
        }
        let (w, h) = (width as u32, height as u32);
        let size = || bad("too large".into());
        use image::DynamicImage as D;
        let img = match pixels {
            Pixels::U8(v) => match channels {
                1 => D::ImageLuma8(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size)?),
                2 => D::ImageLumaA8(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size)?),
                3 => D::ImageRgb8(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size)?),
                _ => D::ImageRgba8(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size)?),
            },
            Pixels::U16(v) => match channels {
                1 => D::ImageLuma16(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size)?),
                2 => D::ImageLumaA16(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size)?),
                3 => D::ImageRgb16(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size)?),
                _ => D::ImageRgba16(image::ImageBuffer::from_raw(w, h, v).ok_or_else(size)?),
            },
            Pixels::F32(v) => {
                if let Some(x) = v.iter().find(|x| !(0.0..=1.0).contains(*x)) {
                    return Err(bad(format!("the value {x} is outside [0, 1]")));
                }
                // Gray floats as RGB (the image crate has no gray float image); alpha dropped.
                let rgb: Vec<f32> = match channels {
                    1 | 2 => v.chunks(channels).flat_map(|p| [p[0]; 3]).collect(),
                    3 => v,
                    _ => v.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
                };
                D::ImageRgb32F(image::ImageBuffer::from_raw(w, h, rgb).ok_or_else(size)?)
            }
        };
        Ok(planar(&img))
    }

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
