use crate::common::{gradcheck, uniform};
use gastereo_core::Tensor;
use gastereo_ref::smooth_l1::*;

#[test]
fn smooth_l1_gradcheck() {
    // Errors in (−3, 3) cover both branches; targets above max_disp 4 are masked out.
    let pred = uniform(22, &[2, 3, 5], 0.0, 5.0);
    let target = uniform(23, &[2, 3, 5], 0.0, 5.0);
    gradcheck(
        "smooth_l1",
        &[pred],
        |t| Tensor::from_vec(&[1], vec![smooth_l1(&t[0], &target, 4.0).unwrap().0]),
        |t, g| vec![smooth_l1_backward(&t[0], &target, 4.0, g.data()[0], count_valid(&target, 4.0)).unwrap()],
        1e-8,
    );
}

#[test]
fn smooth_l1_means_over_valid_pixels_only() {
    let pred = Tensor::from_vec(&[7], vec![0.0f64, 3.0, 1.0, 100.0, 5.0, 6.0, 7.0]);
    let target = Tensor::from_vec(&[7], vec![0.5, 1.0, 1.0, 300.0, 0.0, f64::INFINITY, f64::NAN]);
    // 0.5·0.25 + (2 − 0.5) + 0 over 3 valid pixels; target ≥ 192, 0 (KITTI), +inf (Middlebury)
    // and NaN are unknown.
    let (loss, count) = smooth_l1(&pred, &target, 192.0).unwrap();
    assert!((loss - (0.125 + 1.5) / 3.0).abs() < 1e-12);
    assert_eq!(count, 3);
}

/// `t` with every 7th element 0 (KITTI's unknown) and every 11th +inf (Middlebury's).
fn with_unknowns(mut t: Tensor<f32>) -> Tensor<f32> {
    for (i, v) in t.data_mut().iter_mut().enumerate() {
        if i % 7 == 3 {
            *v = 0.0;
        } else if i % 11 == 5 {
            *v = f32::INFINITY;
        }
    }
    t
}

mod gpu {
    use super::with_unknowns;
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_core::Tensor;
    use gastereo_gpu::smooth_l1 as g;
    use gastereo_ref::smooth_l1 as r;

    /// Tolerance: loss 1e-5 rel (tree sum of up to 3000 terms), gradient 1e-6 abs + 1e-5 rel.
    #[test]
    fn smooth_l1_gpu_matches_ref() {
        for shape in [vec![2, 31, 47], vec![1, 1, 5]] {
            let pred = uniform32(120, &shape, 0.0, 10.0);
            let target = with_unknowns(uniform32(121, &shape, 0.0, 12.0));
            let (loss, count) = r::smooth_l1(&pred, &target, 9.0).unwrap();
            let grad = r::smooth_l1_backward(&pred, &target, 9.0, 0.6, count).unwrap();
            let count = count as f32;
            for gpu in gpus() {
                let (pd, td) = (gpu.upload(&pred).unwrap(), gpu.upload(&target).unwrap());
                let total = g::smooth_l1(gpu, &pd, &td, 9.0).unwrap();
                let want = Tensor::from_vec(&[2], vec![loss, count]);
                assert_close(&format!("smooth_l1 {shape:?}"), gpu, &gpu.download(&total).unwrap(), &want, 0.0, 1e-5);
                let gd = g::smooth_l1_backward(gpu, &pd, &td, &total, 9.0, 0.6).unwrap();
                assert_close(
                    &format!("smooth_l1_backward {shape:?}"),
                    gpu,
                    &gpu.download(&gd).unwrap(),
                    &grad,
                    1e-6,
                    1e-5,
                );
            }
        }
    }
}

#[test]
fn smooth_l1_matches_pytorch() {
    use crate::common::{assert_close64, torch_cases};
    for case in torch_cases("smooth_l1") {
        let (pred, target, max_disp) = (case.get("pred"), case.get("target"), case.param("max_disp") as f64);
        let (loss, count) = smooth_l1(pred, target, max_disp).unwrap();
        assert_close64(&case.name, &Tensor::from_vec(&[1], vec![loss]), case.get("out"), 1e-12, 1e-12);
        let g = smooth_l1_backward(pred, target, max_disp, case.get("grad_out").data()[0], count).unwrap();
        assert_close64(&format!("{} grad", case.name), &g, case.get("grad_pred"), 1e-12, 1e-12);
    }
}

/// The loss and its gradient on the native CPU backend; 1e-5 relative (the CPU sums in f64).
#[test]
fn smooth_l1_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    for shape in [vec![2, 31, 47], vec![1, 1, 5]] {
        let pred = uniform32(120, &shape, 0.0, 10.0);
        let target = with_unknowns(uniform32(121, &shape, 0.0, 12.0));
        let name = format!("smooth_l1 {shape:?}");
        let (want, count) = gastereo_ref::smooth_l1::smooth_l1(&pred, &target, 10.0).unwrap();
        let (got, got_count) = on_cpu(&name, || gastereo_cpu::smooth_l1::smooth_l1(&pred, &target, 10.0).unwrap());
        assert!((got - want).abs() <= 1e-5 * want.abs(), "{name}: {got} vs {want}");
        assert_eq!(got_count, count);
        println!("CPUCHECK {name}: loss {got} vs {want}");
        let gx = gastereo_ref::smooth_l1::smooth_l1_backward(&pred, &target, 10.0, 0.7, count).unwrap();
        let got =
            on_cpu(&name, || gastereo_cpu::smooth_l1::smooth_l1_backward(&pred, &target, 10.0, 0.7, count).unwrap());
        assert_close_cpu(&format!("{name} backward"), &got, &gx, 1e-7, 1e-5);
    }
}
