use crate::common::{gradcheck, uniform};
use gastereo_core::Tensor;
use gastereo_ref::disparity_regression::*;

/// Two modes, at planes 2 and 10: the full regression lands between them, the window on the more
/// probable one; ties go to the first plane; a window of all-zero probabilities gives its plane.
#[test]
fn disparity_regression_window_keeps_to_the_mode() {
    let mut p = vec![0.0f64; 12 * 3];
    for (pixel, z, v) in [(0, 2, 0.5), (0, 3, 0.1), (0, 10, 0.4), (1, 4, 0.5), (1, 5, 0.25), (1, 9, 0.5)] {
        p[z * 3 + pixel] = v;
    }
    let p = Tensor::from_vec(&[1, 12, 1, 3], p);
    let full = disparity_regression(&p).unwrap();
    assert!((full.data()[0] - 5.3).abs() < 1e-12, "{:?}", full.data());
    let near = disparity_regression_window(&p, 1).unwrap();
    let want = [(2.0 * 0.5 + 3.0 * 0.1) / 0.6, (4.0 * 0.5 + 5.0 * 0.25) / 0.75, 0.0];
    for (got, want) in near.data().iter().zip(want) {
        assert!((got - want).abs() < 1e-12, "{:?} against {want:?}", near.data());
    }
    let wide = disparity_regression_window(&p, 11).unwrap();
    assert!((wide.data()[0] - 5.3).abs() < 1e-12, "a window over every plane is the full regression");
}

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
                for k in [0, 2, 6] {
                    let dd = g::disparity_regression_window(gpu, &gpu.upload(&p).unwrap(), k).unwrap();
                    assert_close(
                        &format!("disparity_regression_window {shape:?}, ±{k}"),
                        gpu,
                        &gpu.download(&dd).unwrap(),
                        &r::disparity_regression_window(&p, k).unwrap(),
                        1e-5,
                        1e-5,
                    );
                }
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
        for k in [0, 2, 6] {
            let got = on_cpu(&name, || c::disparity_regression_window(&p, k).unwrap());
            let want = r::disparity_regression_window(&p, k).unwrap();
            assert_close_cpu(&format!("{name}, window ±{k}"), &got, &want, 1e-5, 1e-5);
        }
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

/// The regression of a softmin (and of a trilinear up-sampling first), over every plane and over
/// windows, computed in one pass on the native CPU backend, against the reference's ops one after
/// another; 1e-4 abs + 1e-5 rel.
#[test]
fn disparity_regression_cpu_soft_argmin_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_cpu::disparity_regression::soft_argmin;
    use gastereo_ref::{disparity_regression as r, resize::resize, softmin::softmin};
    let regress = |p: &Tensor<f32>, window: Option<usize>| match window {
        None => r::disparity_regression(p).unwrap(),
        Some(k) => r::disparity_regression_window(p, k).unwrap(),
    };
    for window in [None, Some(0), Some(3)] {
        for shape in [vec![2, 13, 37, 41], vec![1, 1, 3, 5]] {
            let x = uniform32(76, &shape, -3.0, 3.0);
            let want = regress(&softmin(&x).unwrap(), window);
            let got = on_cpu("soft_argmin", || soft_argmin(&x, None, window).unwrap());
            assert_close_cpu(&format!("soft_argmin {shape:?}, window {window:?}"), &got, &want, 1e-4, 1e-5);
        }
        let (x, size) = (uniform32(77, &[1, 1, 5, 7, 9], -3.0, 3.0), [13, 21, 27]);
        let up = resize(&x, &size).unwrap().reshape(&[1, 13, 21, 27]);
        let want = regress(&softmin(&up).unwrap(), window);
        let got = on_cpu("soft_argmin of an up-sampling", || {
            let (planes, map) = gastereo_cpu::resize::resize_but_depth(&x, &size).unwrap();
            soft_argmin(&planes.reshape(&[1, 5, 21, 27]), Some(&map), window).unwrap()
        });
        let name = format!("soft_argmin of [1,1,5,7,9] up-sampled to [13,21,27], window {window:?}");
        assert_close_cpu(&name, &got, &want, 1e-4, 1e-5);
    }
}
