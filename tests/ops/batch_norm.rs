use crate::common::{gradcheck, uniform};
use gastereo_core::{BatchNormParams, Tensor};
use gastereo_ref::batch_norm::*;

fn state(c: usize, seed: u64) -> BatchNormState<f64> {
    BatchNormState {
        weight: uniform(seed, &[c], -1.5, 1.5),
        bias: uniform(seed + 1, &[c], -0.5, 0.5),
        running_mean: uniform(seed + 2, &[c], -0.5, 0.5),
        running_var: uniform(seed + 3, &[c], 0.2, 2.0),
    }
}

fn with_affine(st: &BatchNormState<f64>, w: &Tensor<f64>, b: &Tensor<f64>) -> BatchNormState<f64> {
    BatchNormState { weight: w.clone(), bias: b.clone(), ..st.clone() }
}

#[test]
fn batch_norm_gradcheck_inference() {
    let p = BatchNormParams::default();
    for shape in [vec![2, 3, 4, 5], vec![1, 2, 3, 2, 3]] {
        let st = state(shape[1], 10);
        let inputs = [uniform(5, &shape, -2.0, 2.0), st.weight.clone(), st.bias.clone()];
        gradcheck(
            &format!("batch_norm inference {shape:?}"),
            &inputs,
            |t| batch_norm_inference(&t[0], &with_affine(&st, &t[1], &t[2]), p).unwrap(),
            |t, g| {
                let (gx, gg, gb) = batch_norm_inference_backward(&t[0], &with_affine(&st, &t[1], &t[2]), g, p).unwrap();
                vec![gx, gg, gb]
            },
            1e-7,
        );
    }
}

#[test]
fn batch_norm_gradcheck_train() {
    let p = BatchNormParams::default();
    for shape in [vec![2, 3, 4, 5], vec![2, 2, 3, 2, 3]] {
        let st = state(shape[1], 20);
        let inputs = [uniform(6, &shape, -2.0, 2.0), st.weight.clone(), st.bias.clone()];
        gradcheck(
            &format!("batch_norm train {shape:?}"),
            &inputs,
            |t| batch_norm_train(&t[0], &with_affine(&st, &t[1], &t[2]), p).unwrap().y,
            |t, g| {
                let s = with_affine(&st, &t[1], &t[2]);
                let stats = batch_norm_train(&t[0], &s, p).unwrap().stats;
                let (gx, gg, gb) = batch_norm_train_backward(&t[0], &s, &stats, g, p).unwrap();
                vec![gx, gg, gb]
            },
            1e-6,
        );
    }
}

#[test]
fn batch_norm_running_update_uses_biased_variance() {
    let x = Tensor::from_vec(&[1, 1, 2, 2], vec![1.0f64, 2.0, 3.0, 6.0]);
    let st = BatchNormState {
        weight: Tensor::from_vec(&[1], vec![1.0]),
        bias: Tensor::from_vec(&[1], vec![0.0]),
        running_mean: Tensor::from_vec(&[1], vec![0.0]),
        running_var: Tensor::from_vec(&[1], vec![1.0]),
    };
    let BatchNormTrain { stats, running_mean: rm, running_var: rv, .. } =
        batch_norm_train(&x, &st, BatchNormParams::default()).unwrap();
    // mean 3, biased variance (4 + 1 + 0 + 9) / 4 = 3.5 (the unbiased one would be 14/3).
    assert!((stats.mean[0] - 3.0).abs() < 1e-12 && (stats.var[0] - 3.5).abs() < 1e-12);
    assert!((rm.data()[0] - 0.3).abs() < 1e-12);
    assert!((rv.data()[0] - (0.9 + 0.35)).abs() < 1e-12);
}

mod gpu {
    use crate::common::{assert_close, gpus, uniform32};
    use gastereo_core::{BatchNormParams, Tensor};
    use gastereo_gpu::batch_norm as g;
    use gastereo_gpu::{Gpu, GpuTensor};
    use gastereo_ref::batch_norm as r;

    fn state(c: usize, seed: u64) -> r::BatchNormState<f32> {
        r::BatchNormState {
            weight: uniform32(seed, &[c], -1.5, 1.5),
            bias: uniform32(seed + 1, &[c], -0.5, 0.5),
            running_mean: uniform32(seed + 2, &[c], -0.5, 0.5),
            running_var: uniform32(seed + 3, &[c], 0.2, 2.0),
        }
    }

    fn upload(gpu: &Gpu, st: &r::BatchNormState<f32>) -> [GpuTensor; 4] {
        [&st.weight, &st.bias, &st.running_mean, &st.running_var].map(|t| gpu.upload(t).unwrap())
    }

    fn tensors(t: &[GpuTensor; 4]) -> g::BatchNormTensors<'_> {
        g::BatchNormTensors { weight: &t[0], bias: &t[1], running_mean: &t[2], running_var: &t[3] }
    }

    fn down(gpu: &Gpu, t: &GpuTensor) -> Tensor<f32> {
        gpu.download(t).unwrap()
    }

    /// Tolerances: inference 1e-5 abs + 1e-5 rel (x·scale + shift instead of γ(x − μ)/σ + β);
    /// training and gradients 1e-4 abs + 1e-4 rel (tree-ordered sums over N × spatial).
    #[test]
    fn batch_norm_gpu_matches_ref() {
        let p = BatchNormParams::default();
        // The 3D shape exceeds the tiny binding (3 × 4 × 3 × 5 × 7 values); a 2D one with W = 1.
        for shape in [vec![3, 4, 3, 5, 7], vec![2, 5, 9, 1], vec![1, 3, 17, 23]] {
            let st = state(shape[1], 110);
            let x = uniform32(111, &shape, -2.0, 3.0);
            let gy = uniform32(112, &shape, -1.0, 1.0);
            let y_inf = r::batch_norm_inference(&x, &st, p).unwrap();
            let (gx_inf, gg_inf, gb_inf) = r::batch_norm_inference_backward(&x, &st, &gy, p).unwrap();
            let r::BatchNormTrain { y: y_tr, stats, running_mean: rm, running_var: rv } =
                r::batch_norm_train(&x, &st, p).unwrap();
            let (gx_tr, gg_tr, gb_tr) = r::batch_norm_train_backward(&x, &st, &stats, &gy, p).unwrap();
            for gpu in gpus() {
                let held = upload(gpu, &st);
                let bn = tensors(&held);
                let (xd, gyd) = (gpu.upload(&x).unwrap(), gpu.upload(&gy).unwrap());
                let name = |what: &str| format!("batch_norm {what} {shape:?}");
                let y = g::batch_norm_inference(gpu, &xd, &bn, p).unwrap();
                assert_close(&name("inference"), gpu, &down(gpu, &y), &y_inf, 1e-5, 1e-5);
                let (gx, gg, gb) = g::batch_norm_inference_backward(gpu, &xd, &bn, &gyd, p).unwrap();
                assert_close(&name("inference input grad"), gpu, &down(gpu, &gx), &gx_inf, 1e-5, 1e-5);
                assert_close(&name("inference weight grad"), gpu, &down(gpu, &gg), &gg_inf, 1e-4, 1e-4);
                assert_close(&name("inference bias grad"), gpu, &down(gpu, &gb), &gb_inf, 1e-4, 1e-4);
                let (y, nm, nv) = g::batch_norm_train(gpu, &xd, &bn, p).unwrap();
                assert_close(&name("train"), gpu, &down(gpu, &y), &y_tr, 1e-4, 1e-4);
                assert_close(&name("train running_mean"), gpu, &down(gpu, &nm), &rm, 1e-5, 1e-5);
                assert_close(&name("train running_var"), gpu, &down(gpu, &nv), &rv, 1e-5, 1e-5);
                let (gx, gg, gb) = g::batch_norm_train_backward(gpu, &xd, &bn, &gyd, p).unwrap();
                assert_close(&name("train input grad"), gpu, &down(gpu, &gx), &gx_tr, 1e-4, 1e-4);
                assert_close(&name("train weight grad"), gpu, &down(gpu, &gg), &gg_tr, 1e-4, 1e-4);
                assert_close(&name("train bias grad"), gpu, &down(gpu, &gb), &gb_tr, 1e-4, 1e-4);
            }
        }
    }
}

fn fixture_state(case: &crate::common::TorchCase) -> BatchNormState<f64> {
    BatchNormState {
        weight: case.get("weight").clone(),
        bias: case.get("bias").clone(),
        running_mean: case.get("running_mean").clone(),
        running_var: case.get("running_var").clone(),
    }
}

#[test]
fn batch_norm_matches_pytorch() {
    use crate::common::{assert_close64, torch_cases};
    let p = BatchNormParams::default();
    for case in torch_cases("batch_norm_inference") {
        let (x, st) = (case.get("x"), fixture_state(&case));
        assert_close64(&case.name, &batch_norm_inference(x, &st, p).unwrap(), case.get("out"), 1e-12, 1e-12);
        let (gx, gg, gb) = batch_norm_inference_backward(x, &st, case.get("grad_out"), p).unwrap();
        assert_close64(&format!("{} input grad", case.name), &gx, case.get("grad_x"), 1e-12, 1e-12);
        assert_close64(&format!("{} weight grad", case.name), &gg, case.get("grad_weight"), 1e-12, 1e-12);
        assert_close64(&format!("{} bias grad", case.name), &gb, case.get("grad_bias"), 1e-12, 1e-12);
    }
    for case in torch_cases("batch_norm_train") {
        let (x, st) = (case.get("x"), fixture_state(&case));
        let BatchNormTrain { y, stats, running_mean: rm, running_var: rv } = batch_norm_train(x, &st, p).unwrap();
        assert_close64(&case.name, &y, case.get("out"), 1e-12, 1e-12);
        assert_close64(&format!("{} running_mean", case.name), &rm, case.get("new_running_mean"), 1e-12, 1e-12);
        assert_close64(&format!("{} running_var (biased)", case.name), &rv, case.get("new_running_var"), 1e-12, 1e-12);
        let (gx, gg, gb) = batch_norm_train_backward(x, &st, &stats, case.get("grad_out"), p).unwrap();
        assert_close64(&format!("{} input grad", case.name), &gx, case.get("grad_x"), 1e-11, 1e-11);
        assert_close64(&format!("{} weight grad", case.name), &gg, case.get("grad_weight"), 1e-12, 1e-12);
        assert_close64(&format!("{} bias grad", case.name), &gb, case.get("grad_bias"), 1e-12, 1e-12);
    }
}

/// Inference and training, forward and backward, on the native CPU backend, with the GPU's
/// tolerances (the CPU sums per channel in f64).
#[test]
fn batch_norm_cpu_matches_ref() {
    use crate::common::{assert_close_cpu, on_cpu, uniform32};
    use gastereo_cpu::batch_norm as c;
    let p = BatchNormParams::default();
    for shape in [vec![3, 4, 3, 5, 7], vec![2, 5, 9, 1], vec![1, 3, 17, 23]] {
        let ch = shape[1];
        let st = BatchNormState {
            weight: uniform32(110, &[ch], -1.5, 1.5),
            bias: uniform32(111, &[ch], -0.5, 0.5),
            running_mean: uniform32(112, &[ch], -0.5, 0.5),
            running_var: uniform32(113, &[ch], 0.2, 2.0),
        };
        let bn = c::BatchNormTensors {
            weight: &st.weight,
            bias: &st.bias,
            running_mean: &st.running_mean,
            running_var: &st.running_var,
        };
        let x = uniform32(114, &shape, -2.0, 3.0);
        let gy = uniform32(115, &shape, -1.0, 1.0);
        let name = |what: &str| format!("batch_norm {what} {shape:?}");
        let y = batch_norm_inference(&x, &st, p).unwrap();
        assert_close_cpu(
            &name("inference"),
            &on_cpu("bn", || c::batch_norm_inference(&x, &bn, p).unwrap()),
            &y,
            1e-5,
            1e-5,
        );
        let (gx, gg, gb) = batch_norm_inference_backward(&x, &st, &gy, p).unwrap();
        let (cgx, cgg, cgb) = on_cpu("bn", || c::batch_norm_inference_backward(&x, &bn, &gy, p).unwrap());
        assert_close_cpu(&name("inference input grad"), &cgx, &gx, 1e-5, 1e-5);
        assert_close_cpu(&name("inference weight grad"), &cgg, &gg, 1e-4, 1e-4);
        assert_close_cpu(&name("inference bias grad"), &cgb, &gb, 1e-4, 1e-4);
        let BatchNormTrain { y, stats, running_mean: rm, running_var: rv } = batch_norm_train(&x, &st, p).unwrap();
        let (cy, crm, crv) = on_cpu("bn", || c::batch_norm_train(&x, &bn, p).unwrap());
        assert_close_cpu(&name("train"), &cy, &y, 1e-4, 1e-4);
        assert_close_cpu(&name("train running_mean"), &crm, &rm, 1e-5, 1e-5);
        assert_close_cpu(&name("train running_var"), &crv, &rv, 1e-5, 1e-5);
        let (gx, gg, gb) = batch_norm_train_backward(&x, &st, &stats, &gy, p).unwrap();
        let (cgx, cgg, cgb) = on_cpu("bn", || c::batch_norm_train_backward(&x, &bn, &gy, p).unwrap());
        assert_close_cpu(&name("train input grad"), &cgx, &gx, 1e-4, 1e-4);
        assert_close_cpu(&name("train weight grad"), &cgg, &gg, 1e-4, 1e-4);
        assert_close_cpu(&name("train bias grad"), &cgb, &gb, 1e-4, 1e-4);
    }
}
