use crate::common::{gradcheck, uniform};
use gastereo_ref::cost_volume::*;

#[test]
fn cost_volume_gradcheck() {
    let inputs = [uniform(14, &[2, 3, 2, 5], -1.0, 1.0), uniform(15, &[2, 3, 2, 5], -1.0, 1.0)];
    gradcheck(
        "cost_volume 4 planes",
        &inputs,
        |t| cost_volume(&t[0], &t[1], 4).unwrap(),
        |t, g| {
            let (gl, gr) = cost_volume_backward(t[0].shape(), g).unwrap();
            vec![gl, gr]
        },
        1e-8,
    );
}

#[test]
fn cost_volume_zero_where_x_below_disparity() {
    let (l, r) = (uniform(16, &[1, 1, 1, 4], 1.0, 2.0), uniform(17, &[1, 1, 1, 4], 1.0, 2.0));
    let cv = cost_volume(&l, &r, 3).unwrap();
    let at = |c: usize, i: usize, x: usize| cv.data()[(c * 3 + i) * 4 + x];
    assert_eq!(at(0, 2, 1), 0.0);
    assert_eq!(at(1, 2, 1), 0.0);
    assert_eq!(at(0, 2, 2), l.data()[2]);
    assert_eq!(at(1, 2, 3), r.data()[1]);
}

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::cost_volume as g;
    use gastereo_ref::cost_volume as r;

    /// Forward exact (copies); backward 1e-6 abs + 1e-6 rel (sums over ≤ D planes).
    #[test]
    fn cost_volume_gpu_matches_ref() {
        for (shape, planes) in [([2, 3, 4, 9], 5), ([1, 2, 1, 7], 9), ([1, 4, 3, 5], 1)] {
            let (l, rt) = (uniform32(100, &shape, -1.0, 1.0), uniform32(101, &shape, -1.0, 1.0));
            let cv = r::cost_volume(&l, &rt, planes).unwrap();
            let gy = uniform32(102, cv.shape(), -1.0, 1.0);
            let (gl, gr) = r::cost_volume_backward(&shape, &gy).unwrap();
            for gpu in gpus() {
                let cd = g::cost_volume(gpu, &gpu.upload(&l).unwrap(), &gpu.upload(&rt).unwrap(), planes).unwrap();
                assert_close(
                    &format!("cost_volume {shape:?} D={planes}"),
                    gpu,
                    &gpu.download(&cd).unwrap(),
                    &cv,
                    0.0,
                    0.0,
                );
                let (gld, grd) = g::cost_volume_backward(gpu, &shape, &gpu.upload(&gy).unwrap()).unwrap();
                assert_close(
                    &format!("cost_volume left grad {shape:?}"),
                    gpu,
                    &gpu.download(&gld).unwrap(),
                    &gl,
                    1e-6,
                    1e-6,
                );
                assert_close(
                    &format!("cost_volume right grad {shape:?}"),
                    gpu,
                    &gpu.download(&grd).unwrap(),
                    &gr,
                    1e-6,
                    1e-6,
                );
            }
        }
    }
}

/// The cost volume and its backward on the native CPU backend.
#[test]
fn cost_volume_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_cpu::cost_volume as c;
    use gastereo_ref::cost_volume as r;
    for (shape, planes) in [([2, 3, 4, 9], 5), ([1, 2, 1, 7], 9), ([1, 4, 3, 5], 1), ([1, 3, 5, 11], 14)] {
        let (l, rt) = (uniform32(100, &shape, -1.0, 1.0), uniform32(101, &shape, -1.0, 1.0));
        let cv = r::cost_volume(&l, &rt, planes).unwrap();
        let name = format!("cost_volume {shape:?} planes {planes}");
        assert_close_cpu(&name, &on_cpu(&name, || c::cost_volume(&l, &rt, planes).unwrap()), &cv, 0.0, 0.0);
        let gy = uniform32(102, cv.shape(), -1.0, 1.0);
        let (gl, gr) = r::cost_volume_backward(&shape, &gy).unwrap();
        let (cgl, cgr) = on_cpu(&name, || c::cost_volume_backward(&shape, &gy).unwrap());
        assert_close_cpu(&format!("{name} left grad"), &cgl, &gl, 1e-5, 1e-5);
        assert_close_cpu(&format!("{name} right grad"), &cgr, &gr, 1e-5, 1e-5);
    }
}
