//! Running a pair at another size. A pair whose disparities leave much of the model's range unused
//! is up-sampled, so that the model's disparity planes sample its range more finely (GA-Net-1's
//! cost volume has a quarter of the resolution: at 1.5× its planes lie 2.7 px of the pair apart,
//! not 4) and its thin structures are wider; `--scale` below 1 shrinks a large pair. The disparity
//! comes back at the pair's size and in its pixels.

use gastereo_core::{Error, Result, Tensor};
use gastereo_models::weights::Checkpoint;
use gastereo_models::Arch;

/// The metadata key of the largest up-sampling a model chooses by itself (1 where absent: the
/// official checkpoints run every pair at its size).
pub const MAX_SCALE_KEY: &str = "max_scale";

/// How a pair's disparity range meets the model's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    /// The pair's largest disparity, in its pixels (`--max-disp`).
    pub max_disp: usize,
    /// The factor the pair is resized by before the model.
    pub scale: f32,
    /// The model's maximum disparity at that size.
    pub planes: usize,
}

impl Range {
    /// `max_disp` defaults to the model's own (recorded in the weights, else 192). Without
    /// `scale`, a pair whose `max_disp` is below the model's is up-sampled by their ratio, at most
    /// by the model's `max_scale`. Resized, the model keeps at least its own range.
    pub fn plan(ckpt: &Checkpoint, arch: Arch, max_disp: Option<usize>, scale: Option<f32>) -> Result<Range> {
        let model = model_planes(ckpt);
        let max_disp = max_disp.unwrap_or(model);
        if max_disp == 0 {
            return Err(Error::Invalid("--max-disp 0: the pair needs a positive maximum disparity".into()));
        }
        let allowed = max_scale(ckpt)?;
        let scale = match scale {
            Some(s) if !(0.1..=8.0).contains(&s) => {
                return Err(Error::Invalid(format!("--scale {s}: the factor must lie between 0.1 and 8")))
            }
            Some(s) => s,
            None => (model as f32 / max_disp as f32).clamp(1.0, allowed),
        };
        let planes = if scale == 1.0 {
            max_disp
        } else {
            let k = arch.max_disp_multiple();
            ((max_disp as f32 * scale).ceil() as usize).max(model).div_ceil(k) * k
        };
        Ok(Range { max_disp, scale, planes })
    }

    /// "max disparity 192", or with resizing "max disparity 112, run at 1.71× (192 there)".
    pub fn describe(&self) -> String {
        if self.scale == 1.0 {
            return format!("max disparity {}", self.max_disp);
        }
        format!("max disparity {}, {}", self.max_disp, self.describe_factor())
    }

    /// "run at 1.71× (192 there)", or "run at its size with 192 planes".
    pub fn describe_factor(&self) -> String {
        if self.scale == 1.0 {
            return format!("run at its size with {} planes", self.planes);
        }
        format!("run at {}× ({} there)", crate::auto_range::trim(self.scale), self.planes)
    }
}

/// The model's own planes: its recorded maximum disparity, else 192.
pub fn model_planes(ckpt: &Checkpoint) -> usize {
    ckpt.max_disp.unwrap_or(192)
}

/// The largest up-sampling the weights choose by themselves (1 where their metadata says none).
pub fn max_scale(ckpt: &Checkpoint) -> Result<f32> {
    match ckpt.meta.get(MAX_SCALE_KEY) {
        None => Ok(1.0),
        Some(s) => s.parse::<f32>().ok().filter(|s| s.is_finite() && *s >= 1.0).ok_or_else(|| {
            Error::weights(&ckpt.path, format!("metadata {MAX_SCALE_KEY} {s:?} is not a number of at least 1"))
        }),
    }
}

/// The size (width, height) a `width × height` pair has at `scale`.
pub fn scaled_size(width: usize, height: usize, scale: f32) -> (usize, usize) {
    let at = |n: usize| ((n as f32 * scale).round() as usize).max(1);
    (at(width), at(height))
}

/// A disparity map (H × W) of the resized pair brought back to `height × width`: area-averaged
/// where it shrinks, linearly interpolated where it grows, and scaled into the pair's pixels.
pub fn restore(disp: &Tensor<f32>, width: usize, height: usize) -> Tensor<f32> {
    resample(disp, width, height, width as f32 / disp.dim(1) as f32)
}

/// A map (H × W) of the resized pair brought back to `height × width` as [`restore`] does, its
/// values kept as they are (a confidence).
pub fn restore_values(map: &Tensor<f32>, width: usize, height: usize) -> Tensor<f32> {
    resample(map, width, height, 1.0)
}

fn resample(disp: &Tensor<f32>, width: usize, height: usize, unit: f32) -> Tensor<f32> {
    let (h, w) = (disp.dim(0), disp.dim(1));
    let (wx, wy) = (axis_weights(w, width), axis_weights(h, height));
    let mut rows = vec![0.0f32; h * width];
    for y in 0..h {
        let src = &disp.data()[y * w..(y + 1) * w];
        for (x, taps) in wx.iter().enumerate() {
            rows[y * width + x] = taps.iter().map(|&(i, t)| t * src[i]).sum::<f32>() * unit;
        }
    }
    let mut out = vec![0.0f32; height * width];
    for (y, taps) in wy.iter().enumerate() {
        for &(i, t) in taps {
            for (o, &v) in out[y * width..(y + 1) * width].iter_mut().zip(&rows[i * width..(i + 1) * width]) {
                *o += t * v;
            }
        }
    }
    Tensor::from_vec(&[height, width], out)
}

/// For each of `dst` positions, the source positions and weights (summing to 1) over `src`, with
/// pixel centres aligned as PIL and `align_corners=False` align them.
fn axis_weights(src: usize, dst: usize) -> Vec<Vec<(usize, f32)>> {
    let r = src as f64 / dst as f64;
    (0..dst)
        .map(|o| {
            if r > 1.0 {
                // Area: the overlap of [o·r, (o + 1)·r) with each source pixel.
                let (a, b) = (o as f64 * r, (o + 1) as f64 * r);
                (a.floor() as usize..(b.ceil() as usize).min(src))
                    .map(|i| (i, ((b.min(i as f64 + 1.0) - a.max(i as f64)) / r) as f32))
                    .collect()
            } else {
                let c = ((o as f64 + 0.5) * r - 0.5).clamp(0.0, (src - 1) as f64);
                let (i, f) = (c.floor() as usize, c.fract());
                let j = (i + 1).min(src - 1);
                vec![(i, (1.0 - f) as f32), (j, f as f32)]
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use std::path::PathBuf;

    fn ckpt(max_disp: Option<usize>, max_scale: Option<&str>) -> Checkpoint {
        let meta: BTreeMap<String, String> =
            max_scale.map(|s| (MAX_SCALE_KEY.to_string(), s.to_string())).into_iter().collect();
        Checkpoint { path: PathBuf::from("w.safetensors"), tensors: Default::default(), arch: None, max_disp, meta }
    }

    #[test]
    fn a_small_range_is_up_sampled_as_far_as_the_model_allows() {
        let plan = |c: &Checkpoint, m, s| Range::plan(c, Arch::Ganet1Refined, m, s).unwrap();
        let built_in = ckpt(Some(192), Some("1.5"));
        assert_eq!(plan(&built_in, None, None), Range { max_disp: 192, scale: 1.0, planes: 192 });
        assert_eq!(plan(&built_in, Some(112), None), Range { max_disp: 112, scale: 1.5, planes: 192 });
        assert_eq!(plan(&built_in, Some(160), None), Range { max_disp: 160, scale: 1.2, planes: 192 });
        assert_eq!(plan(&built_in, Some(256), None), Range { max_disp: 256, scale: 1.0, planes: 256 });
        assert_eq!(plan(&built_in, Some(150), Some(2.0)), Range { max_disp: 150, scale: 2.0, planes: 300 });
        assert_eq!(plan(&built_in, Some(100), Some(1.0)), Range { max_disp: 100, scale: 1.0, planes: 100 });
        // Weights that say nothing (the official checkpoints) run every pair at its size.
        assert_eq!(plan(&ckpt(Some(192), None), Some(96), None), Range { max_disp: 96, scale: 1.0, planes: 96 });
        assert!(Range::plan(&ckpt(None, Some("x")), Arch::Ganet1, None, None).is_err());
        assert!(Range::plan(&built_in, Arch::Ganet1, None, Some(0.0)).is_err());
        assert_eq!(
            plan(&ckpt(Some(192), Some("1.75")), Some(112), None).describe(),
            "max disparity 112, run at 1.71× (192 there)"
        );
        assert_eq!(plan(&built_in, Some(112), None).describe(), "max disparity 112, run at 1.5× (192 there)");
    }

    #[test]
    fn restoring_averages_areas_and_scales_disparities() {
        // A 6-wide map shrunk to 4: each output pixel covers 1.5 source pixels.
        let d = Tensor::from_vec(&[1, 6], vec![0.0, 3.0, 6.0, 6.0, 9.0, 12.0]);
        let r = restore(&d, 4, 1);
        let want = [1.0f32, 5.0, 7.0, 11.0].map(|v| v * 4.0 / 6.0);
        for (a, b) in r.data().iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{:?} against {want:?}", r.data());
        }
        // A plane d = x / 2 + 2 at 2× and 11/7×, restored, is the plane at the pair's size: exactly
        // at 2×, within the box filter's shift of point samples otherwise.
        for (big_w, big_h, tolerance) in [(14, 10, 1e-5), (11, 8, 0.05)] {
            let (w, h) = (7, 5);
            let unit = big_w as f32 / w as f32;
            let plane: Vec<f32> =
                (0..big_h * big_w).map(|i| unit * (0.5 * ((i % big_w) as f32 + 0.5) / unit + 2.0)).collect();
            let r = restore(&Tensor::from_vec(&[big_h, big_w], plane), w, h);
            for (i, v) in r.data().iter().enumerate() {
                let want = 0.5 * ((i % w) as f32 + 0.5) + 2.0;
                assert!((v - want).abs() < tolerance, "{big_w}: pixel {i}: {v} against {want}");
            }
        }
        // Shrunk to half (--scale 0.5) and restored: linear interpolation, exact inside.
        let small: Vec<f32> = (0..4).map(|x| 0.5 * (0.5 * (x as f32 + 0.5) * 2.0 + 2.0)).collect();
        let r = restore(&Tensor::from_vec(&[1, 4], small), 8, 1);
        for x in 1..7 {
            let want = 0.5 * (x as f32 + 0.5) + 2.0;
            assert!((r.data()[x] - want).abs() < 1e-5, "pixel {x}: {} against {want}", r.data()[x]);
        }
    }
}
