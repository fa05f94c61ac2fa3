//! What real cameras do to a pair that a rendered one lacks ([`through_cameras`]): rectification
//! that is not quite right (the right view shifted vertically by a sub-pixel amount that varies
//! across the image), defocus and motion blur, vignetting, signal-dependent sensor noise and JPEG
//! compression, each drawn for each view on its own. The ground truth stays exact: no effect
//! moves anything horizontally.

use gastereo_core::SeededRng;
use std::io::Cursor;

/// The largest vertical offset of the right view, in pixels, at the image's centre and (added to
/// it) at its left and right edges: rectification residuals of real rigs are a pixel or two.
const MAX_SHIFT: f32 = 1.0;
const MAX_TILT: f32 = 0.8;

/// Applies the effects to both views (RGB planes of `height × width`, values in [0, 1]).
pub fn through_cameras(left: &mut [f32], right: &mut [f32], height: usize, width: usize, rng: &mut SeededRng) {
    let shift = rng.between(-MAX_SHIFT, MAX_SHIFT);
    let tilt = rng.between(-MAX_TILT, MAX_TILT);
    shift_rows(right, height, width, |x| shift + tilt * (2.0 * x as f32 / width.max(1) as f32 - 1.0));
    for img in [&mut *left, &mut *right] {
        if rng.chance(0.5) {
            let sigma = rng.between(0.3, 1.2);
            for plane in img.chunks_mut(height * width) {
                gaussian_blur(plane, height, width, sigma);
            }
        }
        if rng.chance(0.15) {
            let (length, angle) = (rng.between(1.0, 4.0), rng.between(0.0, std::f32::consts::PI));
            for plane in img.chunks_mut(height * width) {
                motion_blur(plane, height, width, length, angle);
            }
        }
        if rng.chance(0.5) {
            vignette(img, height, width, rng.between(0.1, 0.4));
        }
        if rng.chance(0.5) {
            shot_noise(img, rng.between(0.0002, 0.002), rng);
        }
        if rng.chance(0.5) {
            jpeg(img, height, width, rng.usize(40..=95) as u8);
        }
    }
}

/// Each column `x` resampled (linearly) at rows `y + dy(x)`, clamped to the image.
fn shift_rows(img: &mut [f32], height: usize, width: usize, dy: impl Fn(usize) -> f32) {
    let hw = height * width;
    let offsets: Vec<f32> = (0..width).map(dy).collect();
    for plane in img.chunks_mut(hw) {
        let src = plane.to_vec();
        for (x, &d) in offsets.iter().enumerate() {
            for y in 0..height {
                let s = (y as f32 + d).clamp(0.0, (height - 1) as f32);
                let y0 = s.floor() as usize;
                let (y1, t) = ((y0 + 1).min(height - 1), s - y0 as f32);
                plane[y * width + x] = (1.0 - t) * src[y0 * width + x] + t * src[y1 * width + x];
            }
        }
    }
}

/// A separable Gaussian of standard deviation `sigma`, edges replicated.
fn gaussian_blur(plane: &mut [f32], height: usize, width: usize, sigma: f32) {
    let r = (3.0 * sigma).ceil() as isize;
    let taps: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp()).collect();
    let total: f32 = taps.iter().sum();
    let taps: Vec<f32> = taps.iter().map(|t| t / total).collect();
    let tmp = plane.to_vec();
    let at = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    for y in 0..height {
        for x in 0..width {
            plane[y * width + x] =
                taps.iter().enumerate().map(|(k, t)| t * tmp[y * width + at(x as isize + k as isize - r, width)]).sum();
        }
    }
    let tmp = plane.to_vec();
    for y in 0..height {
        for x in 0..width {
            plane[y * width + x] = taps
                .iter()
                .enumerate()
                .map(|(k, t)| t * tmp[at(y as isize + k as isize - r, height) * width + x])
                .sum();
        }
    }
}

/// The mean along a segment of `length` pixels at `angle`, centred on each pixel (samples every
/// half pixel, bilinear, clamped to the image): a camera that moved during the exposure.
fn motion_blur(plane: &mut [f32], height: usize, width: usize, length: f32, angle: f32) {
    let src = plane.to_vec();
    let samples = (2.0 * length).ceil() as usize + 1;
    let (dx, dy) = (angle.cos(), angle.sin());
    let sample = |x: f32, y: f32| {
        let (x, y) = (x.clamp(0.0, (width - 1) as f32), y.clamp(0.0, (height - 1) as f32));
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        let (x1, y1) = ((x0 + 1).min(width - 1), (y0 + 1).min(height - 1));
        let (tx, ty) = (x - x0 as f32, y - y0 as f32);
        let row = |yy: usize| (1.0 - tx) * src[yy * width + x0] + tx * src[yy * width + x1];
        (1.0 - ty) * row(y0) + ty * row(y1)
    };
    for y in 0..height {
        for x in 0..width {
            let mut sum = 0.0;
            for k in 0..samples {
                let t = length * (k as f32 / (samples - 1) as f32 - 0.5);
                sum += sample(x as f32 + t * dx, y as f32 + t * dy);
            }
            plane[y * width + x] = sum / samples as f32;
        }
    }
}

/// Brightness falling off as `1 − strength·r²`, r the distance from the centre over the half
/// diagonal.
fn vignette(img: &mut [f32], height: usize, width: usize, strength: f32) {
    let (cx, cy) = ((width as f32 - 1.0) / 2.0, (height as f32 - 1.0) / 2.0);
    let half_diagonal2 = (cx * cx + cy * cy).max(1.0);
    for plane in img.chunks_mut(height * width) {
        for (i, v) in plane.iter_mut().enumerate() {
            let (x, y) = ((i % width) as f32 - cx, (i / width) as f32 - cy);
            *v *= 1.0 - strength * (x * x + y * y) / half_diagonal2;
        }
    }
}

/// Photon noise: variance proportional to the signal (`gain · v`), as a sensor's shot noise.
fn shot_noise(img: &mut [f32], gain: f32, rng: &mut SeededRng) {
    let unit = rng.normal(&[img.len()], 1.0);
    for (v, e) in img.iter_mut().zip(unit.data()) {
        *v = (*v + e * (gain * v.max(0.0)).sqrt()).clamp(0.0, 1.0);
    }
}

/// The view written as a JPEG of `quality` and read back.
fn jpeg(img: &mut [f32], height: usize, width: usize, quality: u8) {
    let hw = height * width;
    let mut pixels = vec![0u8; 3 * hw];
    for (i, px) in pixels.chunks_mut(3).enumerate() {
        for (c, v) in px.iter_mut().enumerate() {
            *v = (img[c * hw + i] * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    let mut bytes = Vec::new();
    let encoder = image::codecs::jpeg::JpegEncoder::new_with_quality(Cursor::new(&mut bytes), quality);
    let encoded =
        image::ImageEncoder::write_image(encoder, &pixels, width as u32, height as u32, image::ExtendedColorType::Rgb8);
    // An encoder that fails (it does not for RGB8 of any size) leaves the view as it was.
    let Ok(()) = encoded else { return };
    let Ok(decoded) = image::load_from_memory(&bytes) else { return };
    for (i, px) in decoded.to_rgb8().pixels().enumerate() {
        for c in 0..3 {
            img[c * hw + i] = px[c] as f32 / 255.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp(height: usize, width: usize) -> Vec<f32> {
        (0..3 * height * width).map(|i| ((i / width) % height) as f32 / height as f32).collect()
    }

    #[test]
    fn a_vertical_shift_moves_rows_and_never_columns() {
        let (h, w) = (9, 7);
        // Each row its own value, each column the same: a pure vertical ramp.
        let mut img = ramp(h, w);
        shift_rows(&mut img, h, w, |_| 0.5);
        // Row 3 now shows what lay half way between rows 3 and 4.
        assert!((img[3 * w + 2] - 3.5 / h as f32).abs() < 1e-6);
        // Columns (the matching direction) are untouched: every row is still constant.
        for y in 0..h {
            assert!(img[y * w..(y + 1) * w].iter().all(|&v| (v - img[y * w]).abs() < 1e-6));
        }
    }

    #[test]
    fn blurs_keep_a_flat_image_flat_and_smooth_an_edge() {
        let (h, w) = (12, 16);
        let mut flat = vec![0.4; h * w];
        gaussian_blur(&mut flat, h, w, 1.0);
        motion_blur(&mut flat, h, w, 3.0, 0.7);
        assert!(flat.iter().all(|&v| (v - 0.4).abs() < 1e-5));
        let mut edge: Vec<f32> = (0..h * w).map(|i| if i % w < w / 2 { 0.0 } else { 1.0 }).collect();
        gaussian_blur(&mut edge, h, w, 1.0);
        let (a, b) = (edge[5 * w + w / 2 - 1], edge[5 * w + w / 2]);
        assert!(a > 0.1 && a < 0.5 && b > 0.5 && b < 0.9, "{a} {b}");
    }

    #[test]
    fn the_effects_change_both_views_their_own_way_and_stay_in_range() {
        let (h, w) = (24, 40);
        let (mut left, mut right) = (ramp(h, w), ramp(h, w));
        let (l0, r0) = (left.clone(), right.clone());
        through_cameras(&mut left, &mut right, h, w, &mut SeededRng::new(11));
        assert!(left.iter().chain(&right).all(|v| (0.0..=1.0).contains(v)));
        assert_ne!(left, l0);
        assert_ne!(right, r0);
        assert_ne!(left, right);
        let (mut again_l, mut again_r) = (l0, r0);
        through_cameras(&mut again_l, &mut again_r, h, w, &mut SeededRng::new(11));
        assert_eq!((again_l, again_r), (left, right), "the same seed, the same effects");
    }

    #[test]
    fn jpeg_keeps_the_picture_close() {
        let (h, w) = (16, 16);
        let mut img = ramp(h, w);
        let before = img.clone();
        jpeg(&mut img, h, w, 90);
        let worst = img.iter().zip(&before).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst > 0.0 && worst < 0.08, "{worst}");
    }
}
