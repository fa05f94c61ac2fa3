use crate::common::{gradcheck, uniform};
use gastereo_ref::softmin::*;

#[test]
fn softmin_gradcheck() {
    let x = uniform(20, &[2, 7, 2, 3], -2.0, 2.0);
    gradcheck(
        "softmin",
        &[x],
        |t| softmin(&t[0]).unwrap(),
        |t, g| vec![softmin_backward(&softmin(&t[0]).unwrap(), g).unwrap()],
        1e-8,
    );
}
