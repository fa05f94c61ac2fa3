use crate::common::{gradcheck, uniform};
use gastereo_ref::disparity_regression::*;

#[test]
fn disparity_regression_gradcheck() {
    let p = uniform(21, &[2, 6, 2, 3], 0.0, 1.0);
    gradcheck(
        "disparity_regression",
        &[p],
        |t| disparity_regression(&t[0]).unwrap(),
        |t, g| vec![disparity_regression_backward(t[0].shape(), g).unwrap()],
        1e-8,
    );
}
