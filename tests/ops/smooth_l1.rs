use crate::common::{gradcheck, uniform};
use gastereo_core::Tensor;
use gastereo_ref::smooth_l1::*;

#[test]
fn smooth_l1_gradcheck() {
    // Errors in (−3, 3) cover both branches; targets above max_disp 4 are masked out.
    let pred = uniform(22, &[2, 3, 5], 0.0, 5.0);
    let target = uniform(23, &[2, 3, 5], 0.0, 5.0);
    gradcheck(
        "smooth_l1",
        &[pred],
        |t| Tensor::from_vec(&[1], vec![smooth_l1(&t[0], &target, 4.0).unwrap()]),
        |t, g| vec![smooth_l1_backward(&t[0], &target, 4.0, g.data()[0]).unwrap()],
        1e-8,
    );
}

#[test]
fn smooth_l1_means_over_valid_pixels_only() {
    let pred = Tensor::from_vec(&[4], vec![0.0f64, 3.0, 1.0, 100.0]);
    let target = Tensor::from_vec(&[4], vec![0.5, 1.0, 1.0, 300.0]);
    // 0.5·0.25 + (2 − 0.5) + 0 over 3 valid pixels; the last (target ≥ 192) is masked.
    let loss = smooth_l1(&pred, &target, 192.0).unwrap();
    assert!((loss - (0.125 + 1.5) / 3.0).abs() < 1e-12);
}
