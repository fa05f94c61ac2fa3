use crate::common::{gradcheck, uniform};
use gastereo_core::ConvParams;
use gastereo_ref::conv_transpose::{conv_transpose, conv_transpose_backward};

fn check(name: &str, x: &[usize], w: &[usize], p: ConvParams) {
    let inputs = [uniform(3, x, -1.0, 1.0), uniform(4, w, -1.0, 1.0)];
    gradcheck(
        name,
        &inputs,
        |t| conv_transpose(&t[0], &t[1], p).unwrap(),
        |t, g| {
            let (gx, gw) = conv_transpose_backward(&t[0], &t[1], g, p).unwrap();
            vec![gx, gw]
        },
        1e-7,
    );
}

#[test]
fn conv_transpose_gradcheck_2d() {
    check(
        "conv_transpose2d k4 s2 p1",
        &[2, 3, 3, 4],
        &[3, 2, 4, 4],
        ConvParams::conv2d(2, 1),
    );
}

#[test]
fn conv_transpose_gradcheck_3d() {
    check(
        "conv_transpose3d k(3,4,4) s2 p1",
        &[1, 2, 2, 3, 2],
        &[2, 3, 3, 4, 4],
        ConvParams::conv3d(2, 1),
    );
}

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_core::ConvParams;
    use gastereo_gpu::conv_transpose as g;
    use gastereo_ref::conv_transpose as r;

    /// Tolerance: 1e-4 absolute + 1e-4 relative.
    fn check(name: &str, x: &[usize], w: &[usize], p: ConvParams, seed: u64) {
        let (xh, wh) = (
            uniform32(seed, x, -1.0, 1.0),
            uniform32(seed + 1, w, -1.0, 1.0),
        );
        let y = r::conv_transpose(&xh, &wh, p).unwrap();
        let gy = uniform32(seed + 2, y.shape(), -1.0, 1.0);
        let (gx, gw) = r::conv_transpose_backward(&xh, &wh, &gy, p).unwrap();
        for gpu in gpus() {
            let (xd, wd, gyd) = (gpu.upload(&xh), gpu.upload(&wh), gpu.upload(&gy));
            let yd = g::conv_transpose(gpu, &xd, &wd, p).unwrap();
            assert_close(
                &format!("{name} forward"),
                gpu,
                &gpu.download(&yd).unwrap(),
                &y,
                1e-4,
                1e-4,
            );
            let (gxd, gwd) = g::conv_transpose_backward(gpu, &xd, &wd, &gyd, p).unwrap();
            assert_close(
                &format!("{name} input grad"),
                gpu,
                &gpu.download(&gxd).unwrap(),
                &gx,
                1e-4,
                1e-4,
            );
            assert_close(
                &format!("{name} weight grad"),
                gpu,
                &gpu.download(&gwd).unwrap(),
                &gw,
                1e-4,
                1e-4,
            );
        }
    }

    #[test]
    fn conv_transpose_gpu_2d_matches_ref() {
        check(
            "conv_transpose2d k4 s2 p1",
            &[2, 5, 5, 7],
            &[5, 3, 4, 4],
            ConvParams::conv2d(2, 1),
            50,
        );
        check(
            "conv_transpose2d H=1",
            &[1, 3, 1, 6],
            &[3, 4, 4, 4],
            ConvParams::conv2d(2, 1),
            51,
        );
    }

    #[test]
    fn conv_transpose_gpu_3d_matches_ref() {
        check(
            "conv_transpose3d k(3,4,4) s2 p1",
            &[1, 4, 3, 4, 5],
            &[4, 3, 3, 4, 4],
            ConvParams::conv3d(2, 1),
            52,
        );
        check(
            "conv_transpose3d D=1",
            &[2, 3, 1, 3, 3],
            &[3, 2, 3, 4, 4],
            ConvParams::conv3d(2, 1),
            53,
        );
    }
}

#[test]
fn conv_transpose_matches_pytorch() {
    use crate::common::{assert_close64, torch_cases};
    for case in torch_cases("conv_transpose") {
        let (x, w) = (case.get("x"), case.get("w"));
        let p = if x.shape().len() == 4 {
            ConvParams::conv2d(case.param("stride"), case.param("padding"))
        } else {
            ConvParams::conv3d(case.param("stride"), case.param("padding"))
        };
        let y = conv_transpose(x, w, p).unwrap();
        assert_close64(
            &format!("{} forward", case.name),
            &y,
            case.get("out"),
            1e-12,
            1e-12,
        );
        let (gx, gw) = conv_transpose_backward(x, w, case.get("grad_out"), p).unwrap();
        assert_close64(
            &format!("{} input grad", case.name),
            &gx,
            case.get("grad_x"),
            1e-12,
            1e-12,
        );
        assert_close64(
            &format!("{} weight grad", case.name),
            &gw,
            case.get("grad_w"),
            1e-12,
            1e-12,
        );
    }
}
