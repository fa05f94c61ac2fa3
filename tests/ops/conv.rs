use crate::common::{gradcheck, uniform};
use gastereo_core::ConvParams;
use gastereo_ref::conv::{conv, conv_backward};

fn check(name: &str, x: &[usize], w: &[usize], p: ConvParams) {
    let inputs = [uniform(1, x, -1.0, 1.0), uniform(2, w, -1.0, 1.0)];
    gradcheck(
        name,
        &inputs,
        |t| conv(&t[0], &t[1], p).unwrap(),
        |t, g| {
            let (gx, gw) = conv_backward(&t[0], &t[1], g, p).unwrap();
            vec![gx, gw]
        },
        1e-7,
    );
}

#[test]
fn conv_gradcheck_2d() {
    check(
        "conv2d k3 s1 p1",
        &[2, 3, 5, 4],
        &[2, 3, 3, 3],
        ConvParams::conv2d(1, 1),
    );
    check(
        "conv2d k3 s2 p1",
        &[1, 2, 7, 6],
        &[3, 2, 3, 3],
        ConvParams::conv2d(2, 1),
    );
    check(
        "conv2d k5 s3 p2",
        &[1, 2, 8, 7],
        &[2, 2, 5, 5],
        ConvParams::conv2d(3, 2),
    );
}

#[test]
fn conv_gradcheck_3d() {
    check(
        "conv3d k3 s1 p1",
        &[1, 2, 3, 4, 5],
        &[2, 2, 3, 3, 3],
        ConvParams::conv3d(1, 1),
    );
    check(
        "conv3d k3 s2 p1",
        &[2, 2, 3, 5, 4],
        &[3, 2, 3, 3, 3],
        ConvParams::conv3d(2, 1),
    );
}
