use crate::common::{gradcheck, uniform};
use gastereo_core::ConvParams;
use gastereo_ref::conv::{conv, conv_backward};

fn check(name: &str, x: &[usize], w: &[usize], p: ConvParams) {
    let inputs = [uniform(1, x, -1.0, 1.0), uniform(2, w, -1.0, 1.0)];
    gradcheck(
        name,
        &inputs,
        |t| conv(&t[0], &t[1], p).unwrap(),
        |t, g| {
            let (gx, gw) = conv_backward(&t[0], &t[1], g, p).unwrap();
            vec![gx, gw]
        },
        1e-7,
    );
}

#[test]
fn conv_gradcheck_2d() {
    check(
        "conv2d k3 s1 p1",
        &[2, 3, 5, 4],
        &[2, 3, 3, 3],
        ConvParams::conv2d(1, 1),
    );
    check(
        "conv2d k3 s2 p1",
        &[1, 2, 7, 6],
        &[3, 2, 3, 3],
        ConvParams::conv2d(2, 1),
    );
    check(
        "conv2d k5 s3 p2",
        &[1, 2, 8, 7],
        &[2, 2, 5, 5],
        ConvParams::conv2d(3, 2),
    );
}

#[test]
fn conv_gradcheck_3d() {
    check(
        "conv3d k3 s1 p1",
        &[1, 2, 3, 4, 5],
        &[2, 2, 3, 3, 3],
        ConvParams::conv3d(1, 1),
    );
    check(
        "conv3d k3 s2 p1",
        &[2, 2, 3, 5, 4],
        &[3, 2, 3, 3, 3],
        ConvParams::conv3d(2, 1),
    );
}

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_core::ConvParams;
    use gastereo_gpu::conv as g;
    use gastereo_ref::conv as r;

    /// Forward and both gradients on the GPU against the CPU reference (f32).
    /// Tolerance: 1e-4 absolute + 1e-4 relative, for sums of up to a few hundred products in another order.
    fn check(name: &str, x: &[usize], w: &[usize], p: ConvParams, seed: u64) {
        let (xh, wh) = (
            uniform32(seed, x, -1.0, 1.0),
            uniform32(seed + 1, w, -1.0, 1.0),
        );
        let y = r::conv(&xh, &wh, p).unwrap();
        let gy = uniform32(seed + 2, y.shape(), -1.0, 1.0);
        let (gx, gw) = r::conv_backward(&xh, &wh, &gy, p).unwrap();
        for gpu in gpus() {
            let (xd, wd, gyd) = (gpu.upload(&xh), gpu.upload(&wh), gpu.upload(&gy));
            let yd = g::conv(gpu, &xd, &wd, p).unwrap();
            assert_close(
                &format!("{name} forward"),
                gpu,
                &gpu.download(&yd).unwrap(),
                &y,
                1e-4,
                1e-4,
            );
            let (gxd, gwd) = g::conv_backward(gpu, &xd, &wd, &gyd, p).unwrap();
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
    fn conv_gpu_2d_matches_ref() {
        check(
            "conv2d k3 s1 p1",
            &[2, 5, 9, 13],
            &[6, 5, 3, 3],
            ConvParams::conv2d(1, 1),
            40,
        );
        check(
            "conv2d k3 s2 p1",
            &[2, 6, 10, 7],
            &[7, 6, 3, 3],
            ConvParams::conv2d(2, 1),
            41,
        );
        check(
            "conv2d k5 s3 p2",
            &[1, 3, 11, 16],
            &[5, 3, 5, 5],
            ConvParams::conv2d(3, 2),
            42,
        );
        check(
            "conv2d H=1",
            &[1, 2, 1, 9],
            &[3, 2, 3, 3],
            ConvParams::conv2d(1, 1),
            43,
        );
    }

    #[test]
    fn conv_gpu_3d_matches_ref() {
        check(
            "conv3d k3 s1 p1",
            &[1, 4, 3, 7, 9],
            &[5, 4, 3, 3, 3],
            ConvParams::conv3d(1, 1),
            44,
        );
        check(
            "conv3d k3 s2 p1",
            &[2, 3, 5, 6, 7],
            &[6, 3, 3, 3, 3],
            ConvParams::conv3d(2, 1),
            45,
        );
        check(
            "conv3d D=1",
            &[1, 3, 1, 5, 6],
            &[2, 3, 3, 3, 3],
            ConvParams::conv3d(1, 1),
            46,
        );
        check(
            "conv3d D=2 W=1",
            &[1, 2, 2, 5, 1],
            &[3, 2, 3, 3, 3],
            ConvParams::conv3d(1, 1),
            47,
        );
    }
}

#[test]
fn conv_matches_pytorch() {
    use crate::common::{assert_close64, torch_cases};
    for case in torch_cases("conv") {
        let (x, w) = (case.get("x"), case.get("w"));
        let p = if x.shape().len() == 4 {
            ConvParams::conv2d(case.param("stride"), case.param("padding"))
        } else {
            ConvParams::conv3d(case.param("stride"), case.param("padding"))
        };
        let y = conv(x, w, p).unwrap();
        assert_close64(
            &format!("{} forward", case.name),
            &y,
            case.get("out"),
            1e-12,
            1e-12,
        );
        let (gx, gw) = conv_backward(x, w, case.get("grad_out"), p).unwrap();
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
