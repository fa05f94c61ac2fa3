use crate::common::{gradcheck, uniform};
use gastereo_core::Tensor;
use gastereo_ref::warp::*;

/// A row sampled by hand: whole and half columns, a sample half outside on each side, and one
/// wholly outside.
#[test]
fn warp_samples_each_row_at_its_column_minus_the_disparity() {
    let x = Tensor::from_vec(&[1, 1, 1, 4], vec![1.0, 2.0, 4.0, 8.0]);
    let disp = Tensor::from_vec(&[1, 1, 4], vec![0.0, 0.5, 2.5, -3.5]);
    // columns 0, 0.5, -0.5 and 6.5
    let y = warp(&x, &disp).unwrap();
    assert_eq!(y.data(), &[1.0, 1.5, 0.5, 0.0]);
    let wrong = Tensor::from_vec(&[1, 2, 4], vec![0.0; 8]);
    assert!(warp(&x, &wrong).unwrap_err().to_string().contains("disparities"));
}

#[test]
fn warp_gradcheck() {
    for (shape, seed) in [([2, 3, 4, 7], 40), ([1, 2, 3, 1], 42)] {
        let x = uniform(seed, &shape, -1.0, 1.0);
        let disp = uniform(seed + 1, &[shape[0], shape[2], shape[3]], -2.5, shape[3] as f32 + 1.0);
        gradcheck(
            &format!("warp {shape:?}"),
            &[x, disp],
            |t| warp(&t[0], &t[1]).unwrap(),
            |t, g| {
                let (gx, gd) = warp_backward(&t[0], &t[1], g).unwrap();
                vec![gx, gd]
            },
            1e-7,
        );
    }
}

#[test]
fn warp_matches_pytorch() {
    use crate::common::{assert_close64, torch_cases};
    for case in torch_cases("warp") {
        let (x, disp) = (case.get("x"), case.get("disp"));
        assert_close64(&case.name, &warp(x, disp).unwrap(), case.get("out"), 1e-12, 1e-12);
        let (gx, gd) = warp_backward(x, disp, case.get("grad_out")).unwrap();
        assert_close64(&format!("{} grad x", case.name), &gx, case.get("grad_x"), 1e-12, 1e-12);
        assert_close64(&format!("{} grad disp", case.name), &gd, case.get("grad_disp"), 1e-12, 1e-12);
    }
}

/// Non-finite and huge disparities read nothing and get no gradient, on the reference and the
/// native CPU backend alike.
#[test]
fn warp_of_non_finite_disparities_is_zero() {
    use gastereo_cpu::warp as c;
    let x = Tensor::from_vec(&[1, 1, 1, 4], vec![1.0f32, 2.0, 4.0, 8.0]);
    let disp = Tensor::from_vec(&[1, 1, 4], vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30]);
    let gy = Tensor::from_vec(&[1, 1, 1, 4], vec![1.0f32; 4]);
    let zeros = [0.0f32; 4];
    for (y, (gx, gd)) in [
        (warp(&x, &disp).unwrap(), warp_backward(&x, &disp, &gy).unwrap()),
        (c::warp(&x, &disp).unwrap(), c::warp_backward(&x, &disp, &gy).unwrap()),
    ] {
        assert_eq!((y.data(), gx.data(), gd.data()), (&zeros[..], &zeros[..], &zeros[..]));
    }
}

/// The native CPU backend and the GPU (whole, and split by rows over 2 KiB bindings) against the
/// reference, forward and backward: 1e-5 abs + 1e-5 rel (the disparity's gradient sums the
/// channels in another order).
#[test]
fn warp_backends_match_ref() {
    use crate::common::{assert_close, assert_close_cpu, gpus, on_cpu, uniform32};
    use gastereo_cpu::warp as c;
    use gastereo_gpu::warp as g;
    for (shape, seed) in [([2, 3, 5, 7], 50), ([1, 4, 9, 61], 52), ([1, 2, 3, 1], 54)] {
        let (n, h, w) = (shape[0], shape[2], shape[3]);
        let x = uniform32(seed, &shape, -1.0, 1.0);
        let disp = uniform32(seed + 1, &[n, h, w], -2.5, w as f32 / 2.0);
        let gy = uniform32(seed + 2, &shape, -1.0, 1.0);
        let y = warp(&x, &disp).unwrap();
        let (gx, gd) = warp_backward(&x, &disp, &gy).unwrap();
        let name = format!("warp {shape:?}");
        assert_close_cpu(&name, &on_cpu(&name, || c::warp(&x, &disp).unwrap()), &y, 1e-5, 1e-5);
        let (cgx, cgd) = on_cpu(&name, || c::warp_backward(&x, &disp, &gy).unwrap());
        assert_close_cpu(&format!("{name} grad x"), &cgx, &gx, 1e-5, 1e-5);
        assert_close_cpu(&format!("{name} grad disp"), &cgd, &gd, 1e-5, 1e-5);
        for gpu in gpus() {
            let (xd, dd, gyd) = (gpu.upload(&x).unwrap(), gpu.upload(&disp).unwrap(), gpu.upload(&gy).unwrap());
            let yd = g::warp(gpu, &xd, &dd).unwrap();
            assert_close(&name, gpu, &gpu.download(&yd).unwrap(), &y, 1e-5, 1e-5);
            let (ggx, ggd) = g::warp_backward(gpu, &xd, &dd, &gyd).unwrap();
            assert_close(&format!("{name} grad x"), gpu, &gpu.download(&ggx).unwrap(), &gx, 1e-5, 1e-5);
            assert_close(&format!("{name} grad disp"), gpu, &gpu.download(&ggd).unwrap(), &gd, 1e-5, 1e-5);
        }
    }
}
