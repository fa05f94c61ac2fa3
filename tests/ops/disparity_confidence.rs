use crate::common::{assert_close, assert_close_cpu, gpus, on_cpu, uniform32};
use gastereo_core::Tensor;
use gastereo_ref::disparity_confidence::disparity_confidence;

/// The mass on the planes within the radius of the disparity's nearest plane, clipped at both
/// ends: 12 planes, the disparities 2.4 (planes 1–3), 2.6 (2–4), −3 (0–1) and 40 (10–11).
#[test]
fn disparity_confidence_sums_the_planes_around_the_disparity() {
    let p: Vec<f64> = (0..12 * 4).map(|i| (i / 4) as f64 / 66.0).collect();
    let p = Tensor::from_vec(&[1, 12, 1, 4], p);
    let disp = Tensor::from_vec(&[1, 1, 4], vec![2.4, 2.6, -3.0, 40.0]);
    let got = disparity_confidence(&p, &disp, 1).unwrap();
    let want = [1.0 + 2.0 + 3.0, 2.0 + 3.0 + 4.0, 0.0 + 1.0, 10.0 + 11.0].map(|s| s / 66.0);
    for (g, w) in got.data().iter().zip(want) {
        assert!((g - w).abs() < 1e-12, "{:?} against {want:?}", got.data());
    }
    let all = disparity_confidence(&p, &disp, 11).unwrap();
    assert!(all.data()[..2].iter().all(|&c| (c - 1.0).abs() < 1e-12), "every plane: all the mass");
    let wrong = Tensor::from_vec(&[1, 1, 3], vec![0.0; 3]);
    assert!(disparity_confidence(&p, &wrong, 1).unwrap_err().to_string().contains("disparities"));
}

/// The GPU (whole and split over bindings) and the native CPU backend against the reference, and
/// the native CPU backend's confidence of a softmin (and of an up-sampling first) in one pass;
/// 1e-5 abs + 1e-5 rel (1e-4 for the fused passes).
#[test]
fn disparity_confidence_backends_match_ref() {
    use gastereo_cpu::disparity_confidence as c;
    use gastereo_gpu::disparity_confidence as g;
    use gastereo_ref::{disparity_confidence as r, resize::resize, softmin::softmin};
    for shape in [vec![3, 5, 4, 9], vec![2, 13, 37, 41], vec![1, 1, 3, 1]] {
        let x = uniform32(80, &shape, -3.0, 3.0);
        let p = softmin(&x).unwrap();
        let disp = uniform32(81, &[shape[0], shape[2], shape[3]], -1.0, shape[1] as f32 + 1.0);
        for radius in [0, 2] {
            let name = format!("disparity_confidence {shape:?}, radius {radius}");
            let want = r::disparity_confidence(&p, &disp, radius).unwrap();
            let got = on_cpu(&name, || c::disparity_confidence(&p, &disp, radius).unwrap());
            assert_close_cpu(&name, &got, &want, 1e-5, 1e-5);
            let fused = on_cpu(&name, || c::soft_confidence(&x, &disp, None, radius).unwrap());
            assert_close_cpu(&format!("{name}, of the softmin"), &fused, &want, 1e-4, 1e-5);
            for gpu in gpus() {
                let (pd, dd) = (gpu.upload(&p).unwrap(), gpu.upload(&disp).unwrap());
                let cd = g::disparity_confidence(gpu, &pd, &dd, radius).unwrap();
                assert_close(&name, gpu, &gpu.download(&cd).unwrap(), &want, 1e-5, 1e-5);
            }
        }
    }
    let (x, size) = (uniform32(82, &[1, 1, 5, 7, 9], -3.0, 3.0), [13, 21, 27]);
    let up = resize(&x, &size).unwrap().reshape(&[1, 13, 21, 27]);
    let disp = uniform32(83, &[1, 21, 27], 0.0, 12.0);
    let want = r::disparity_confidence(&softmin(&up).unwrap(), &disp, 2).unwrap();
    let got = on_cpu("soft_confidence of an up-sampling", || {
        let (planes, map) = gastereo_cpu::resize::resize_but_depth(&x, &size).unwrap();
        c::soft_confidence(&planes.reshape(&[1, 5, 21, 27]), &disp, Some(&map), 2).unwrap()
    });
    assert_close_cpu("soft_confidence of [1,1,5,7,9] up-sampled to [13,21,27]", &got, &want, 1e-4, 1e-5);
}
