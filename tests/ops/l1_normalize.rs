use crate::common::{gradcheck, uniform};
use gastereo_ref::l1_normalize::*;

#[test]
fn l1_normalize_gradcheck() {
    for (shape, axis) in [(vec![2, 4, 5, 2, 3], 2), (vec![1, 7, 3, 2], 1), (vec![3, 5], 1)] {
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

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::l1_normalize as g;
    use gastereo_ref::l1_normalize as r;

    /// Tolerance 1e-6 abs + 1e-5 rel: the same sums in the same order.
    #[test]
    fn l1_normalize_gpu_matches_ref() {
        // SGA's 5 weights (axis 2), LGA's 75 taps and the disparities (axis 1, slices over one binding).
        for (shape, axis) in [(vec![2, 8, 5, 3, 7], 2), (vec![1, 75, 3, 5], 1), (vec![2, 9, 7, 11], 1)] {
            let x = uniform32(70, &shape, -1.0, 1.0);
            let gy = uniform32(71, &shape, -1.0, 1.0);
            let (y, gx) = (r::l1_normalize(&x, axis).unwrap(), r::l1_normalize_backward(&x, &gy, axis).unwrap());
            for gpu in gpus() {
                let (xd, gyd) = (gpu.upload(&x).unwrap(), gpu.upload(&gy).unwrap());
                let yd = gpu.download(&g::l1_normalize(gpu, &xd, axis).unwrap()).unwrap();
                assert_close(&format!("l1_normalize {shape:?} axis {axis}"), gpu, &yd, &y, 1e-6, 1e-5);
                let gxd = gpu.download(&g::l1_normalize_backward(gpu, &xd, &gyd, axis).unwrap()).unwrap();
                assert_close(&format!("l1_normalize_backward {shape:?} axis {axis}"), gpu, &gxd, &gx, 1e-5, 1e-5);
            }
        }
    }
}

#[test]
fn l1_normalize_matches_pytorch() {
    use crate::common::{assert_close64, torch_cases};
    for case in torch_cases("l1_normalize") {
        let (x, axis) = (case.get("x"), case.param("axis"));
        assert_close64(&case.name, &l1_normalize(x, axis).unwrap(), case.get("out"), 1e-12, 1e-12);
        let gx = l1_normalize_backward(x, case.get("grad_out"), axis).unwrap();
        assert_close64(&format!("{} grad", case.name), &gx, case.get("grad_x"), 1e-12, 1e-12);
    }
}

/// Forward and backward on the native CPU backend; 1e-5 abs + 1e-5 rel.
#[test]
fn l1_normalize_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    for (shape, axis) in [(vec![2, 8, 5, 3, 7], 2), (vec![1, 75, 3, 5], 1), (vec![2, 9, 37, 41], 1)] {
        let x = uniform32(70, &shape, -1.0, 1.0);
        let gy = uniform32(71, &shape, -1.0, 1.0);
        let name = format!("l1_normalize {shape:?} axis {axis}");
        let y = gastereo_ref::l1_normalize::l1_normalize(&x, axis).unwrap();
        let got = on_cpu(&name, || gastereo_cpu::l1_normalize::l1_normalize(&x, axis).unwrap());
        assert_close_cpu(&name, &got, &y, 1e-5, 1e-5);
        let gx = gastereo_ref::l1_normalize::l1_normalize_backward(&x, &gy, axis).unwrap();
        let got = on_cpu(&name, || gastereo_cpu::l1_normalize::l1_normalize_backward(&x, &gy, axis).unwrap());
        assert_close_cpu(&format!("{name} backward"), &got, &gx, 1e-5, 1e-5);
    }
}
