use crate::common::{gradcheck, uniform};
use gastereo_ref::resize::*;

#[test]
fn resize_gradcheck_bilinear() {
    let x = uniform(12, &[2, 2, 3, 4], -1.0, 1.0);
    gradcheck(
        "bilinear 3x4 -> 9x12",
        std::slice::from_ref(&x),
        |t| resize(&t[0], &[9, 12]).unwrap(),
        |t, g| vec![resize_backward(t[0].shape(), g).unwrap()],
        1e-8,
    );
    gradcheck(
        "bilinear 3x4 -> 2x7",
        &[x],
        |t| resize(&t[0], &[2, 7]).unwrap(),
        |t, g| vec![resize_backward(t[0].shape(), g).unwrap()],
        1e-8,
    );
}

#[test]
fn resize_gradcheck_trilinear() {
    let x = uniform(13, &[1, 2, 5, 2, 3], -1.0, 1.0);
    gradcheck(
        "trilinear 5x2x3 -> 13x6x9",
        &[x],
        |t| resize(&t[0], &[13, 6, 9]).unwrap(),
        |t, g| vec![resize_backward(t[0].shape(), g).unwrap()],
        1e-8,
    );
}

#[test]
fn resize_disparity_axis_65_to_193() {
    // bin 3i samples source ≈ 1.0104·i − 0.33, not i: the network learned with this misalignment.
    let taps = axis_taps::<f32>(65, 193);
    let (i0, i1, lambda) = taps[30];
    let src = (30.0f64 + 0.5) * 65.0 / 193.0 - 0.5;
    assert_eq!((i0, i1), (src.floor() as usize, src.floor() as usize + 1));
    assert!((lambda as f64 - src.fract()).abs() < 1e-6);
    assert_eq!(taps[0], (0, 1, 0.0));
    assert_eq!(taps[192], (64, 64, 0.0), "past the last position, an exact copy of it");
}

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::resize as g;
    use gastereo_ref::resize as r;

    /// Tolerance 1e-5 abs + 1e-5 rel (the source coordinate is computed in f32 on both sides).
    fn check(shape: &[usize], size: &[usize], seed: u64) {
        let x = uniform32(seed, shape, -1.0, 1.0);
        let y = r::resize(&x, size).unwrap();
        let gy = uniform32(seed + 1, y.shape(), -1.0, 1.0);
        let gx = r::resize_backward(shape, &gy).unwrap();
        for gpu in gpus() {
            let yd = g::resize(gpu, &gpu.upload(&x).unwrap(), size).unwrap();
            assert_close(&format!("resize {shape:?} -> {size:?}"), gpu, &gpu.download(&yd).unwrap(), &y, 1e-5, 1e-5);
            let gxd = g::resize_backward(gpu, shape, &gpu.upload(&gy).unwrap()).unwrap();
            assert_close(
                &format!("resize_backward {shape:?} -> {size:?}"),
                gpu,
                &gpu.download(&gxd).unwrap(),
                &gx,
                1e-5,
                1e-5,
            );
        }
    }

    #[test]
    fn resize_gpu_bilinear_matches_ref() {
        check(&[2, 3, 4, 5], &[12, 15], 90);
        check(&[1, 2, 5, 7], &[3, 4], 91);
        check(&[1, 1, 1, 4], &[3, 11], 92);
    }

    #[test]
    fn resize_gpu_trilinear_matches_ref() {
        // The disparity axis of GA-Net's heads: 65 → 193 (here with small H, W).
        check(&[1, 1, 65, 2, 3], &[193, 6, 9], 93);
        check(&[2, 2, 3, 4, 5], &[5, 8, 10], 94);
    }
}

#[test]
fn resize_matches_pytorch() {
    use crate::common::{assert_close64, torch_cases};
    for case in torch_cases("resize") {
        let x = case.get("x");
        let y = resize(x, &case.size()).unwrap();
        assert_close64(&case.name, &y, case.get("out"), 1e-12, 1e-12);
        let gx = resize_backward(x.shape(), case.get("grad_out")).unwrap();
        assert_close64(&format!("{} grad", case.name), &gx, case.get("grad_x"), 1e-12, 1e-12);
    }
}

/// Bilinear and trilinear, forward and backward, on the native CPU backend; 1e-5 abs + 1e-5 rel
/// (products of the three axes' weights in another order).
#[test]
fn resize_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_cpu::resize as c;
    use gastereo_ref::resize as r;
    let cases: [(&[usize], &[usize], u64); 5] = [
        (&[2, 3, 5, 7], &[15, 21], 60),
        (&[1, 2, 4, 6], &[7, 5], 61),
        (&[1, 1, 65, 4, 5], &[193, 12, 15], 62),
        (&[2, 2, 3, 4, 1], &[5, 9, 3], 63),
        (&[1, 1, 1, 1, 3], &[3, 3, 9], 64),
    ];
    for (shape, size, seed) in cases {
        let x = uniform32(seed, shape, -1.0, 1.0);
        let y = r::resize(&x, size).unwrap();
        let gy = uniform32(seed + 1, y.shape(), -1.0, 1.0);
        let name = format!("resize {shape:?} to {size:?}");
        assert_close_cpu(&name, &on_cpu(&name, || c::resize(&x, size).unwrap()), &y, 1e-5, 1e-5);
        let gx = on_cpu(&name, || c::resize_backward(shape, &gy).unwrap());
        assert_close_cpu(&format!("{name} backward"), &gx, &r::resize_backward(shape, &gy).unwrap(), 1e-5, 1e-5);
    }
}
