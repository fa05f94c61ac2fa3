//! One stereo pair with its ground truth, and the official preparation for training: standardize
//! each whole image per channel, then take a crop.

use gastereo_core::{Error, Result, SeededRng};
use gastereo_models::preprocess::prepare;

/// RGB planes (3 × H × W) of both images and the left disparity (H × W; unknown pixels are 0,
/// +inf or NaN).
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub height: usize,
    pub width: usize,
    pub left: Vec<f32>,
    pub right: Vec<f32>,
    pub disp: Vec<f32>,
}

impl Sample {
    /// Both images standardized per channel over the whole image (the official loader's rule,
    /// before any crop).
    pub fn standardized(mut self) -> Result<Sample> {
        self.left = prepare(&self.left, self.height, self.width, 1)?.tensor.data().to_vec();
        self.right = prepare(&self.right, self.height, self.width, 1)?.tensor.data().to_vec();
        Ok(self)
    }

    /// A random `h × w` window (the official `train_transform`): an image smaller than the crop sits
    /// at the bottom right of a zero-padded one whose padding has unknown ground truth (0).
    pub fn crop(&self, h: usize, w: usize, rng: &mut SeededRng) -> Sample {
        let (ph, pw) = (self.height.max(h), self.width.max(w));
        let (top, left) = (ph - self.height, pw - self.width);
        let y0 = rng.usize(0..=ph - h);
        let x0 = rng.usize(0..=pw - w);
        let take = |src: &[f32], planes: usize| {
            let mut out = vec![0.0f32; planes * h * w];
            for p in 0..planes {
                for y in 0..h {
                    let sy = (y0 + y) as isize - top as isize;
                    if sy < 0 {
                        continue;
                    }
                    for x in 0..w {
                        let sx = (x0 + x) as isize - left as isize;
                        if sx >= 0 {
                            out[(p * h + y) * w + x] = src[(p * self.height + sy as usize) * self.width + sx as usize];
                        }
                    }
                }
            }
            out
        };
        Sample {
            height: h,
            width: w,
            left: take(&self.left, 3),
            right: take(&self.right, 3),
            disp: take(&self.disp, 1),
        }
    }

    pub fn check(&self, what: &str) -> Result<()> {
        let hw = self.height * self.width;
        if self.left.len() != 3 * hw || self.right.len() != 3 * hw || self.disp.len() != hw {
            return Err(Error::Invalid(format!("{what}: images and ground truth of different sizes")));
        }
        Ok(())
    }
}
