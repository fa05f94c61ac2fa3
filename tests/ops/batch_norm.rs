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
    BatchNormState {
        weight: w.clone(),
        bias: b.clone(),
        ..st.clone()
    }
}

#[test]
fn batch_norm_gradcheck_inference() {
    let p = BatchNormParams::default();
    for shape in [vec![2, 3, 4, 5], vec![1, 2, 3, 2, 3]] {
        let st = state(shape[1], 10);
        let inputs = [
            uniform(5, &shape, -2.0, 2.0),
            st.weight.clone(),
            st.bias.clone(),
        ];
        gradcheck(
            &format!("batch_norm inference {shape:?}"),
            &inputs,
            |t| batch_norm_inference(&t[0], &with_affine(&st, &t[1], &t[2]), p).unwrap(),
            |t, g| {
                let (gx, gg, gb) =
                    batch_norm_inference_backward(&t[0], &with_affine(&st, &t[1], &t[2]), g, p)
                        .unwrap();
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
        let inputs = [
            uniform(6, &shape, -2.0, 2.0),
            st.weight.clone(),
            st.bias.clone(),
        ];
        gradcheck(
            &format!("batch_norm train {shape:?}"),
            &inputs,
            |t| {
                batch_norm_train(&t[0], &with_affine(&st, &t[1], &t[2]), p)
                    .unwrap()
                    .0
            },
            |t, g| {
                let s = with_affine(&st, &t[1], &t[2]);
                let (_, stats, _, _) = batch_norm_train(&t[0], &s, p).unwrap();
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
    let (_, stats, rm, rv) = batch_norm_train(&x, &st, BatchNormParams::default()).unwrap();
    // mean 3, biased variance (4 + 1 + 0 + 9) / 4 = 3.5 (the unbiased one would be 14/3).
    assert!((stats.mean[0] - 3.0).abs() < 1e-12 && (stats.var[0] - 3.5).abs() < 1e-12);
    assert!((rm.data()[0] - 0.3).abs() < 1e-12);
    assert!((rv.data()[0] - (0.9 + 0.35)).abs() < 1e-12);
}
