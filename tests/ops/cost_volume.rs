use crate::common::{gradcheck, uniform};
use gastereo_ref::cost_volume::*;

#[test]
fn cost_volume_gradcheck() {
    let inputs = [
        uniform(14, &[2, 3, 2, 5], -1.0, 1.0),
        uniform(15, &[2, 3, 2, 5], -1.0, 1.0),
    ];
    gradcheck(
        "cost_volume 4 planes",
        &inputs,
        |t| cost_volume(&t[0], &t[1], 4).unwrap(),
        |t, g| {
            let (gl, gr) = cost_volume_backward(t[0].shape(), g).unwrap();
            vec![gl, gr]
        },
        1e-8,
    );
}

#[test]
fn cost_volume_zero_where_x_below_disparity() {
    let (l, r) = (
        uniform(16, &[1, 1, 1, 4], 1.0, 2.0),
        uniform(17, &[1, 1, 1, 4], 1.0, 2.0),
    );
    let cv = cost_volume(&l, &r, 3).unwrap();
    let at = |c: usize, i: usize, x: usize| cv.data()[(c * 3 + i) * 4 + x];
    assert_eq!(at(0, 2, 1), 0.0);
    assert_eq!(at(1, 2, 1), 0.0);
    assert_eq!(at(0, 2, 2), l.data()[2]);
    assert_eq!(at(1, 2, 3), r.data()[1]);
}
