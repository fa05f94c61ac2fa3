//! The official preprocessing: per image and channel, subtract the mean and divide by the
//! population standard deviation (computed in f64 over the whole image), then zero-pad at the top
//! and the left to the architecture's multiple; the output is cropped back.

use gastereo_core::{Error, Result, Tensor};

/// A standardized, padded image (1, 3, H', W') and where the original sits in it.
#[derive(Clone, Debug)]
pub struct Prepared {
    pub tensor: Tensor<f32>,
    pub height: usize,
    pub width: usize,
    pub top: usize,
    pub left: usize,
}

/// `planes` holds R, G and B planes of `height × width` values. A constant channel (standard
/// deviation 0, where the official code would divide by zero) becomes all zeros.
pub fn prepare(planes: &[f32], height: usize, width: usize, multiple: usize) -> Result<Prepared> {
    let hw = height * width;
    if planes.len() != 3 * hw || hw == 0 {
        return Err(Error::Invalid(format!(
            "an RGB image of {width}×{height} needs {} values, got {}",
            3 * hw,
            planes.len()
        )));
    }
    let (ph, pw) = (height.div_ceil(multiple) * multiple, width.div_ceil(multiple) * multiple);
    let (top, left) = (ph - height, pw - width);
    let mut out = vec![0.0f32; 3 * ph * pw];
    for c in 0..3 {
        let plane = &planes[c * hw..(c + 1) * hw];
        let mean = plane.iter().map(|&v| v as f64).sum::<f64>() / hw as f64;
        let var = plane.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / hw as f64;
        let std = if var > 0.0 { var.sqrt() } else { 1.0 };
        for y in 0..height {
            for x in 0..width {
                out[(c * ph + top + y) * pw + left + x] = ((plane[y * width + x] as f64 - mean) / std) as f32;
            }
        }
    }
    Ok(Prepared { tensor: Tensor::from_vec(&[1, 3, ph, pw], out), height, width, top, left })
}

impl Prepared {
    /// The original region of a padded disparity map (1, H', W') or (H', W'), as (H, W).
    pub fn crop(&self, disp: &Tensor<f32>) -> Tensor<f32> {
        let pw = *disp.shape().last().unwrap();
        let mut out = Vec::with_capacity(self.height * self.width);
        for y in 0..self.height {
            let row = (self.top + y) * pw + self.left;
            out.extend_from_slice(&disp.data()[row..row + self.width]);
        }
        Tensor::from_vec(&[self.height, self.width], out)
    }
}
