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

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::disparity_regression as g;
    use gastereo_ref::disparity_regression as r;

    /// Tolerance 1e-5 abs + 1e-5 rel.
    #[test]
    fn disparity_regression_gpu_matches_ref() {
        for shape in [vec![3, 5, 4, 9], vec![2, 13, 7, 11], vec![1, 1, 3, 1]] {
            let p = uniform32(74, &shape, 0.0, 1.0);
            let gy = uniform32(75, &[shape[0], shape[2], shape[3]], -1.0, 1.0);
            let (disp, gp) =
                (r::disparity_regression(&p).unwrap(), r::disparity_regression_backward(&shape, &gy).unwrap());
            for gpu in gpus() {
                let dd = g::disparity_regression(gpu, &gpu.upload(&p).unwrap()).unwrap();
                assert_close(
                    &format!("disparity_regression {shape:?}"),
                    gpu,
                    &gpu.download(&dd).unwrap(),
                    &disp,
                    1e-5,
                    1e-5,
                );
                let gpd = g::disparity_regression_backward(gpu, &shape, &gpu.upload(&gy).unwrap()).unwrap();
                assert_close(
                    &format!("disparity_regression_backward {shape:?}"),
                    gpu,
                    &gpu.download(&gpd).unwrap(),
                    &gp,
                    1e-5,
                    1e-5,
                );
            }
        }
    }
}

/// Forward and backward on the native CPU backend; 1e-5 abs + 1e-5 rel.
#[test]
fn disparity_regression_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_cpu::disparity_regression as c;
    use gastereo_ref::disparity_regression as r;
    for shape in [vec![3, 5, 4, 9], vec![2, 13, 37, 41], vec![1, 1, 3, 1]] {
        let p = uniform32(74, &shape, 0.0, 1.0);
        let gy = uniform32(75, &[shape[0], shape[2], shape[3]], -1.0, 1.0);
        let name = format!("disparity_regression {shape:?}");
        let got = on_cpu(&name, || c::disparity_regression(&p).unwrap());
        assert_close_cpu(&name, &got, &r::disparity_regression(&p).unwrap(), 1e-5, 1e-5);
        let got = on_cpu(&name, || c::disparity_regression_backward(&shape, &gy).unwrap());
        assert_close_cpu(
            &format!("{name} backward"),
            &got,
            &r::disparity_regression_backward(&shape, &gy).unwrap(),
            1e-5,
            1e-5,
        );
    }
}

/// The regression of a softmin (and of a trilinear up-sampling first) computed in one pass on the
/// native CPU backend, against the reference's ops one after another; 1e-4 abs + 1e-5 rel.
#[test]
fn disparity_regression_cpu_soft_argmin_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_ref::{disparity_regression::disparity_regression, resize::resize, softmin::softmin};
    for shape in [vec![2, 13, 37, 41], vec![1, 1, 3, 5]] {
        let x = uniform32(76, &shape, -3.0, 3.0);
        let want = disparity_regression(&softmin(&x).unwrap()).unwrap();
        let got = on_cpu("soft_argmin", || gastereo_cpu::disparity_regression::soft_argmin(&x, None).unwrap());
        assert_close_cpu(&format!("soft_argmin {shape:?}"), &got, &want, 1e-4, 1e-5);
    }
    let (x, size) = (uniform32(77, &[1, 1, 5, 7, 9], -3.0, 3.0), [13, 21, 27]);
    let up = resize(&x, &size).unwrap().reshape(&[1, 13, 21, 27]);
    let want = disparity_regression(&softmin(&up).unwrap()).unwrap();
    let got = on_cpu("soft_argmin of an up-sampling", || {
        let (planes, map) = gastereo_cpu::resize::resize_but_depth(&x, &size).unwrap();
        gastereo_cpu::disparity_regression::soft_argmin(&planes.reshape(&[1, 5, 21, 27]), Some(&map)).unwrap()
    });
    assert_close_cpu("soft_argmin of [1,1,5,7,9] up-sampled to [13,21,27]", &got, &want, 1e-4, 1e-5);
}
