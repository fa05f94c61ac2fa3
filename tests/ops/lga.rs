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

mod gpu {
    use crate::common::{assert_close, gpus_binding, uniform32};
    use gastereo_gpu::lga as g;
    use gastereo_ref::lga as r;

    /// Tolerance 1e-5 abs + 1e-5 rel for 75-tap sums (twice for LGA2).
    #[test]
    fn lga_gpu_matches_ref() {
        // With an 8 KiB binding the filters of [2, 4, 9, 5], [1, 2, 12, 1] and [1, 11, 7, 4]
        // (75 × H × W per sample) take strips of rows. The forward runs 8 disparities per
        // invocation: D = 11 is a block and a partial one, D = 16 two whole blocks.
        for shape in [[1, 3, 4, 5], [2, 1, 3, 1], [2, 4, 9, 5], [1, 2, 12, 1], [1, 11, 7, 4], [1, 16, 3, 4]] {
            let [n, _, h, w] = shape;
            let x = uniform32(80, &shape, -1.0, 1.0);
            let f = uniform32(81, &[n, 75, h, w], -0.1, 0.1);
            let gy = uniform32(82, &shape, -1.0, 1.0);
            let y = r::lga2(&x, &f).unwrap();
            let (gx, gf) = r::lga2_backward(&x, &f, &gy).unwrap();
            for gpu in gpus_binding(8 << 10) {
                let (xd, fd, gyd) = (gpu.upload(&x).unwrap(), gpu.upload(&f).unwrap(), gpu.upload(&gy).unwrap());
                let yd = g::lga2(gpu, &xd, &fd).unwrap();
                assert_close(&format!("lga2 {shape:?}"), gpu, &gpu.download(&yd).unwrap(), &y, 1e-5, 1e-5);
                let (gxd, gfd) = g::lga2_backward(gpu, &xd, &fd, &gyd).unwrap();
                assert_close(&format!("lga2 input grad {shape:?}"), gpu, &gpu.download(&gxd).unwrap(), &gx, 1e-5, 1e-5);
                assert_close(
                    &format!("lga2 filter grad {shape:?}"),
                    gpu,
                    &gpu.download(&gfd).unwrap(),
                    &gf,
                    1e-5,
                    1e-5,
                );
            }
        }
    }
}

/// LGA and LGA2, forward and backward, on the native CPU backend; 1e-5 abs + 1e-4 rel.
#[test]
fn lga_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_cpu::lga as c;
    use gastereo_ref::lga as r;
    // 75 columns: two register blocks of 32 and the ends on the general path.
    for shape in [[1, 3, 4, 5], [2, 1, 3, 1], [2, 4, 9, 5], [1, 2, 12, 1], [1, 3, 6, 23], [1, 3, 5, 75]] {
        let [n, _, h, w] = shape;
        let x = uniform32(80, &shape, -1.0, 1.0);
        let f = uniform32(81, &[n, 75, h, w], -0.1, 0.1);
        let gy = uniform32(82, &shape, -1.0, 1.0);
        let name = format!("lga {shape:?}");
        assert_close_cpu(&name, &on_cpu(&name, || c::lga(&x, &f).unwrap()), &r::lga(&x, &f).unwrap(), 1e-5, 1e-4);
        let (gx, gf) = r::lga_backward(&x, &f, &gy).unwrap();
        let (cgx, cgf) = on_cpu(&name, || c::lga_backward(&x, &f, &gy).unwrap());
        assert_close_cpu(&format!("{name} input grad"), &cgx, &gx, 1e-5, 1e-4);
        assert_close_cpu(&format!("{name} filter grad"), &cgf, &gf, 1e-5, 1e-4);
        let (gx, gf) = r::lga2_backward(&x, &f, &gy).unwrap();
        let (cgx, cgf) = on_cpu(&name, || c::lga2_backward(&x, &f, &gy).unwrap());
        assert_close_cpu(&format!("{name} lga2 input grad"), &cgx, &gx, 1e-5, 1e-4);
        assert_close_cpu(&format!("{name} lga2 filter grad"), &cgf, &gf, 1e-5, 1e-4);
    }
}
