use crate::common::{gradcheck, uniform};
use gastereo_ref::elementwise::*;

#[test]
fn elementwise_gradcheck_relu() {
    // Keep values away from the kink at 0, where the derivative is not defined.
    let x = uniform(7, &[2, 3, 4, 5], -1.0, 1.0).map(|v| if v.abs() < 0.01 { 0.5 } else { v });
    gradcheck(
        "relu",
        &[x],
        |t| relu(&t[0]),
        |t, g| vec![relu_backward(&t[0], g).unwrap()],
        1e-8,
    );
}

#[test]
fn elementwise_gradcheck_add() {
    let inputs = [
        uniform(8, &[2, 3, 2, 3, 1], -1.0, 1.0),
        uniform(9, &[2, 3, 2, 3, 1], -1.0, 1.0),
    ];
    gradcheck(
        "add",
        &inputs,
        |t| add(&t[0], &t[1]).unwrap(),
        |_, g| vec![g.clone(), g.clone()],
        1e-8,
    );
}

#[test]
fn elementwise_gradcheck_concat() {
    let inputs = [
        uniform(10, &[2, 3, 2, 3], -1.0, 1.0),
        uniform(11, &[2, 1, 2, 3], -1.0, 1.0),
    ];
    gradcheck(
        "concat",
        &inputs,
        |t| concat(&[&t[0], &t[1]]).unwrap(),
        |_, g| concat_backward(g, &[3, 1]).unwrap(),
        1e-8,
    );
}
