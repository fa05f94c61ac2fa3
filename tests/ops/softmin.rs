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

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::softmin as g;
    use gastereo_ref::softmin as r;

    /// Tolerance 1e-6 abs + 1e-5 rel (exp differs by a few ulp).
    #[test]
    fn softmin_gpu_matches_ref() {
        for shape in [vec![3, 5, 4, 9], vec![2, 9, 7, 11], vec![1, 1, 3, 5]] {
            let x = uniform32(72, &shape, -3.0, 3.0);
            let gy = uniform32(73, &shape, -1.0, 1.0);
            let p = r::softmin(&x).unwrap();
            let gx = r::softmin_backward(&p, &gy).unwrap();
            for gpu in gpus() {
                let pd = g::softmin(gpu, &gpu.upload(&x).unwrap()).unwrap();
                assert_close(&format!("softmin {shape:?}"), gpu, &gpu.download(&pd).unwrap(), &p, 1e-6, 1e-5);
                let gxd = g::softmin_backward(gpu, &gpu.upload(&p).unwrap(), &gpu.upload(&gy).unwrap()).unwrap();
                assert_close(
                    &format!("softmin_backward {shape:?}"),
                    gpu,
                    &gpu.download(&gxd).unwrap(),
                    &gx,
                    1e-6,
                    1e-5,
                );
            }
        }
    }
}

#[test]
fn softmin_matches_pytorch() {
    use crate::common::{assert_close64, torch_cases};
    for case in torch_cases("softmin") {
        let p = softmin(case.get("x")).unwrap();
        assert_close64(&case.name, &p, case.get("out"), 1e-14, 1e-12);
        let gx = softmin_backward(&p, case.get("grad_out")).unwrap();
        assert_close64(&format!("{} grad", case.name), &gx, case.get("grad_x"), 1e-14, 1e-12);
    }
}

/// Forward and backward on the native CPU backend; 1e-6 abs + 1e-5 rel.
#[test]
fn softmin_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    for shape in [vec![3, 5, 4, 9], vec![2, 9, 37, 41], vec![1, 1, 3, 5]] {
        let x = uniform32(72, &shape, -3.0, 3.0);
        let gy = uniform32(73, &shape, -1.0, 1.0);
        let name = format!("softmin {shape:?}");
        let p = gastereo_ref::softmin::softmin(&x).unwrap();
        assert_close_cpu(&name, &on_cpu(&name, || gastereo_cpu::softmin::softmin(&x).unwrap()), &p, 1e-6, 1e-5);
        let gx = gastereo_ref::softmin::softmin_backward(&p, &gy).unwrap();
        let got = on_cpu(&name, || gastereo_cpu::softmin::softmin_backward(&p, &gy).unwrap());
        assert_close_cpu(&format!("{name} backward"), &got, &gx, 1e-6, 1e-5);
    }
}
