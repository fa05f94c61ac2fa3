use crate::common::{gradcheck, uniform};
use gastereo_core::ConvParams;
use gastereo_ref::conv_transpose::{conv_transpose, conv_transpose_backward};

fn check(name: &str, x: &[usize], w: &[usize], p: ConvParams) {
    let inputs = [uniform(3, x, -1.0, 1.0), uniform(4, w, -1.0, 1.0)];
    gradcheck(
        name,
        &inputs,
        |t| conv_transpose(&t[0], &t[1], p).unwrap(),
        |t, g| {
            let (gx, gw) = conv_transpose_backward(&t[0], &t[1], g, p).unwrap();
            vec![gx, gw]
        },
        1e-7,
    );
}

#[test]
fn conv_transpose_gradcheck_2d() {
    check(
        "conv_transpose2d k4 s2 p1",
        &[2, 3, 3, 4],
        &[3, 2, 4, 4],
        ConvParams::conv2d(2, 1),
    );
}

#[test]
fn conv_transpose_gradcheck_3d() {
    check(
        "conv_transpose3d k(3,4,4) s2 p1",
        &[1, 2, 2, 3, 2],
        &[2, 3, 3, 4, 4],
        ConvParams::conv3d(2, 1),
    );
}
