use crate::common::{gradcheck, uniform};
use gastereo_ref::elementwise::*;

#[test]
fn elementwise_gradcheck_relu() {
    // Keep values away from the kink at 0, where the derivative is not defined.
    let x = uniform(7, &[2, 3, 4, 5], -1.0, 1.0).map(|v| if v.abs() < 0.01 { 0.5 } else { v });
    gradcheck("relu", &[x], |t| relu(&t[0]), |t, g| vec![relu_backward(&t[0], g).unwrap()], 1e-8);
}

#[test]
fn elementwise_gradcheck_scale() {
    let x = uniform(12, &[2, 3, 5], -1.0, 1.0);
    gradcheck("scale", &[x], |t| scale(&t[0], -0.37), |_, g| vec![scale(g, -0.37)], 1e-8);
}

#[test]
fn elementwise_gradcheck_add() {
    let inputs = [uniform(8, &[2, 3, 2, 3, 1], -1.0, 1.0), uniform(9, &[2, 3, 2, 3, 1], -1.0, 1.0)];
    gradcheck("add", &inputs, |t| add(&t[0], &t[1]).unwrap(), |_, g| vec![g.clone(), g.clone()], 1e-8);
}

#[test]
fn elementwise_gradcheck_concat() {
    let inputs = [uniform(10, &[2, 3, 2, 3], -1.0, 1.0), uniform(11, &[2, 1, 2, 3], -1.0, 1.0)];
    gradcheck(
        "concat",
        &inputs,
        |t| concat(&[&t[0], &t[1]]).unwrap(),
        |_, g| concat_backward(g, &[3, 1]).unwrap(),
        1e-8,
    );
}

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_gpu::elementwise as g;
    use gastereo_ref::elementwise as r;

    #[test]
    fn elementwise_gpu_matches_ref() {
        // 3·5·7·29 = 3045 elements: over the tiny binding, and not a multiple of the workgroup.
        let shape = [3, 5, 7, 29];
        let (x, y) = (uniform32(30, &shape, -1.0, 1.0), uniform32(31, &shape, -1.0, 1.0));
        for gpu in gpus() {
            let (xg, yg) = (gpu.upload(&x).unwrap(), gpu.upload(&y).unwrap());
            let relu = gpu.download(&g::relu(gpu, &xg).unwrap()).unwrap();
            assert_close("relu", gpu, &relu, &r::relu(&x), 0.0, 0.0);
            let back = gpu.download(&g::relu_backward(gpu, &xg, &yg).unwrap()).unwrap();
            assert_close("relu_backward", gpu, &back, &r::relu_backward(&x, &y).unwrap(), 0.0, 0.0);
            let scaled = gpu.download(&g::scale(gpu, &xg, 1.0 / 192.0).unwrap()).unwrap();
            assert_close("scale", gpu, &scaled, &r::scale(&x, 1.0 / 192.0), 0.0, 0.0);
            let sum = gpu.download(&g::add(gpu, &xg, &yg).unwrap()).unwrap();
            assert_close("add", gpu, &sum, &r::add(&x, &y).unwrap(), 0.0, 0.0);
            // 3044 elements from the second: windows of whole vec4s at unaligned offsets.
            let four = gastereo_core::Tensor::from_vec(&[761, 4], x.data()[1..3045].to_vec());
            let copied = gpu.download(&g::copy(gpu, &gpu.upload(&four).unwrap()).unwrap()).unwrap();
            assert_close("copy", gpu, &copied, &four, 0.0, 0.0);
        }
    }

    #[test]
    fn elementwise_gpu_concat_matches_ref() {
        let (a, b) = (uniform32(32, &[2, 3, 4, 5, 6], -1.0, 1.0), uniform32(33, &[2, 1, 4, 5, 6], -1.0, 1.0));
        for gpu in gpus() {
            let y = g::concat(gpu, &[&gpu.upload(&a).unwrap(), &gpu.upload(&b).unwrap()]).unwrap();
            let want = r::concat(&[&a, &b]).unwrap();
            assert_close("concat", gpu, &gpu.download(&y).unwrap(), &want, 0.0, 0.0);
            let parts = g::concat_backward(gpu, &y, &[3, 1]).unwrap();
            assert_close("concat_backward 0", gpu, &gpu.download(&parts[0]).unwrap(), &a, 0.0, 0.0);
            assert_close("concat_backward 1", gpu, &gpu.download(&parts[1]).unwrap(), &b, 0.0, 0.0);
        }
    }
}

/// ReLU, scale, add and concatenation (forward and backward) on the native CPU backend: exact.
#[test]
fn elementwise_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_cpu::elementwise as c;
    use gastereo_ref::elementwise as r;
    let shape = [3, 5, 7, 29];
    let (x, y) = (uniform32(30, &shape, -1.0, 1.0), uniform32(31, &shape, -1.0, 1.0));
    assert_close_cpu("relu", &on_cpu("relu", || c::relu(&x)), &r::relu(&x), 0.0, 0.0);
    let got = on_cpu("relu_backward", || c::relu_backward(&x, &y).unwrap());
    assert_close_cpu("relu backward", &got, &r::relu_backward(&x, &y).unwrap(), 0.0, 0.0);
    assert_close_cpu("add", &on_cpu("add", || c::add(&x, &y).unwrap()), &r::add(&x, &y).unwrap(), 0.0, 0.0);
    let scaled = on_cpu("scale", || c::scale(&x, 1.0 / 192.0));
    assert_close_cpu("scale", &scaled, &r::scale(&x, 1.0 / 192.0), 0.0, 0.0);
    let (a, b) = (uniform32(32, &[2, 3, 4, 5, 6], -1.0, 1.0), uniform32(33, &[2, 1, 4, 5, 6], -1.0, 1.0));
    let cat = r::concat(&[&a, &b]).unwrap();
    assert_close_cpu("concat", &on_cpu("concat", || c::concat(&[&a, &b]).unwrap()), &cat, 0.0, 0.0);
    let parts = on_cpu("concat_backward", || c::concat_backward(&cat, &[3, 1]).unwrap());
    assert_close_cpu("concat backward 0", &parts[0], &a, 0.0, 0.0);
    assert_close_cpu("concat backward 1", &parts[1], &b, 0.0, 0.0);
}
