use crate::common::{gradcheck, uniform};
use gastereo_ref::lga::*;

#[test]
fn lga_gradcheck() {
    // W = 1 and D = 1 exercise the centre fallback on every side.
    for shape in [[1, 3, 4, 5], [2, 1, 3, 1], [1, 2, 6, 6]] {
        let x = uniform(24, &shape, -1.0, 1.0);
        let f = uniform(25, &[shape[0], 75, shape[2], shape[3]], -0.1, 0.1);
        gradcheck(
            &format!("lga {shape:?}"),
            &[x.clone(), f.clone()],
            |t| lga(&t[0], &t[1]).unwrap(),
            |t, g| {
                let (gx, gf) = lga_backward(&t[0], &t[1], g).unwrap();
                vec![gx, gf]
            },
            1e-8,
        );
        gradcheck(
            &format!("lga2 {shape:?}"),
            &[x, f],
            |t| lga2(&t[0], &t[1]).unwrap(),
            |t, g| {
                let (gx, gf) = lga2_backward(&t[0], &t[1], g).unwrap();
                vec![gx, gf]
            },
            1e-8,
        );
    }
}
