//! Helpers shared by the op tests: seeded inputs, finite differences, comparisons.

use gastereo_core::{SeededRng, Tensor};

/// Central finite differences of `L(inputs) = Σ forward(inputs) · probe` in f64, compared with the
/// analytic gradients `backward(inputs, probe)`. Checks up to `max_probes` elements per input
/// (all of them for tiny inputs) and returns the largest error relative to max(1, |numerical|).
pub fn gradcheck(
    name: &str,
    inputs: &[Tensor<f64>],
    forward: impl Fn(&[Tensor<f64>]) -> Tensor<f64>,
    backward: impl Fn(&[Tensor<f64>], &Tensor<f64>) -> Vec<Tensor<f64>>,
    tol: f64,
) -> f64 {
    let out = forward(inputs);
    let probe = SeededRng::new(99).uniform(out.shape(), -1.0, 1.0).to_f64();
    let analytic = backward(inputs, &probe);
    assert_eq!(
        analytic.len(),
        inputs.len(),
        "{name}: one gradient per input"
    );
    let loss = |xs: &[Tensor<f64>]| -> f64 {
        forward(xs)
            .data()
            .iter()
            .zip(probe.data())
            .map(|(a, b)| a * b)
            .sum()
    };
    let h = 1e-6;
    let max_probes = 300;
    let mut worst: f64 = 0.0;
    for (which, x) in inputs.iter().enumerate() {
        assert_eq!(
            analytic[which].shape(),
            x.shape(),
            "{name}: gradient {which} shape"
        );
        let stride = (x.numel() / max_probes).max(1);
        for i in (0..x.numel()).step_by(stride) {
            let mut xs = inputs.to_vec();
            xs[which].data_mut()[i] = x.data()[i] + h;
            let up = loss(&xs);
            xs[which].data_mut()[i] = x.data()[i] - h;
            let down = loss(&xs);
            let numerical = (up - down) / (2.0 * h);
            let err = (analytic[which].data()[i] - numerical).abs() / numerical.abs().max(1.0);
            assert!(
                err <= tol,
                "{name}: d/dinput{which}[{i}] analytic {} vs numerical {numerical} (error {err:e} > {tol:e})",
                analytic[which].data()[i]
            );
            worst = worst.max(err);
        }
    }
    println!("GRADCHECK {name}: max relative error {worst:.3e} (tolerance {tol:e})");
    worst
}

/// Seeded uniform f64 tensor.
pub fn uniform(seed: u64, shape: &[usize], lo: f32, hi: f32) -> Tensor<f64> {
    SeededRng::new(seed).uniform(shape, lo, hi).to_f64()
}
