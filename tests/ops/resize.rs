use crate::common::{gradcheck, uniform};
use gastereo_ref::resize::*;

#[test]
fn resize_gradcheck_bilinear() {
    let x = uniform(12, &[2, 2, 3, 4], -1.0, 1.0);
    gradcheck(
        "bilinear 3x4 -> 9x12",
        &[x.clone()],
        |t| resize(&t[0], &[9, 12]).unwrap(),
        |t, g| vec![resize_backward(t[0].shape(), g).unwrap()],
        1e-8,
    );
    gradcheck(
        "bilinear 3x4 -> 2x7",
        &[x],
        |t| resize(&t[0], &[2, 7]).unwrap(),
        |t, g| vec![resize_backward(t[0].shape(), g).unwrap()],
        1e-8,
    );
}

#[test]
fn resize_gradcheck_trilinear() {
    let x = uniform(13, &[1, 2, 5, 2, 3], -1.0, 1.0);
    gradcheck(
        "trilinear 5x2x3 -> 13x6x9",
        &[x],
        |t| resize(&t[0], &[13, 6, 9]).unwrap(),
        |t, g| vec![resize_backward(t[0].shape(), g).unwrap()],
        1e-8,
    );
}

#[test]
fn resize_disparity_axis_65_to_193() {
    // bin 3i samples source ≈ 1.0104·i − 0.33, not i: the network learned with this misalignment.
    let taps = axis_taps(65, 193);
    let (i0, i1, lambda) = taps[30];
    let src = (30.0f64 + 0.5) * 65.0 / 193.0 - 0.5;
    assert_eq!((i0, i1), (src.floor() as usize, src.floor() as usize + 1));
    assert!((lambda - src.fract()).abs() < 1e-6);
    assert_eq!(taps[0], (0, 1, 0.0));
    assert_eq!((taps[192].0, taps[192].1), (64, 64));
}
