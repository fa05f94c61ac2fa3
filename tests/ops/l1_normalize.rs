use crate::common::{gradcheck, uniform};
use gastereo_ref::l1_normalize::*;

#[test]
fn l1_normalize_gradcheck() {
    for (shape, axis) in [
        (vec![2, 4, 5, 2, 3], 2),
        (vec![1, 7, 3, 2], 1),
        (vec![3, 5], 1),
    ] {
        let x = uniform(18, &shape, -1.0, 1.0);
        gradcheck(
            &format!("l1_normalize {shape:?} axis {axis}"),
            &[x],
            |t| l1_normalize(&t[0], axis).unwrap(),
            |t, g| vec![l1_normalize_backward(&t[0], g, axis).unwrap()],
            1e-7,
        );
    }
}

#[test]
fn l1_normalize_keeps_sign_and_sums_abs_to_one() {
    let x = uniform(19, &[1, 5, 2, 2], -1.0, 1.0);
    let y = l1_normalize(&x, 1).unwrap();
    for p in 0..4 {
        let s: f64 = (0..5).map(|k| y.data()[k * 4 + p].abs()).sum();
        assert!((s - 1.0).abs() < 1e-12);
        assert!((0..5).all(|k| y.data()[k * 4 + p].signum() == x.data()[k * 4 + p].signum()));
    }
}
