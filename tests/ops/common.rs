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

use gastereo_gpu::{Gpu, GpuOptions};
use std::sync::Mutex;

/// Storage-binding limit of the second device: every test tensor above 2 KiB is split.
pub const TINY_BINDING: u64 = 2 << 10;

/// The GPU cross-checks run twice: on the device as it is, and with bindings limited to
/// [`TINY_BINDING`] so that the same inputs take the split paths for big tensors.
pub fn gpus() -> [&'static Gpu; 2] {
    gpus_binding(TINY_BINDING)
}

/// As [`gpus`], with another limit for the second device (LGA needs 75 filter planes × 5 rows).
pub fn gpus_binding(tiny: u64) -> [&'static Gpu; 2] {
    static OPEN: Mutex<Vec<(Option<u64>, &'static Gpu)>> = Mutex::new(Vec::new());
    let get = |max: Option<u64>| {
        let mut open = OPEN.lock().unwrap();
        if let Some(&(_, g)) = open.iter().find(|(m, _)| *m == max) {
            return g;
        }
        let gpu = Gpu::new(&GpuOptions {
            adapter: None,
            max_binding_bytes: max,
        })
        .expect("a GPU adapter (lavapipe)");
        let gpu: &'static Gpu = Box::leak(Box::new(gpu));
        open.push((max, gpu));
        gpu
    };
    [get(None), get(Some(tiny))]
}

/// Asserts `|gpu − cpu| ≤ atol + rtol·|cpu|` everywhere and reports the largest absolute error.
pub fn assert_close(
    name: &str,
    gpu: &Gpu,
    got: &Tensor<f32>,
    want: &Tensor<f32>,
    atol: f32,
    rtol: f32,
) -> f32 {
    assert_eq!(got.shape(), want.shape(), "{name}: shape");
    let mut worst = 0.0f32;
    for (i, (&g, &w)) in got.data().iter().zip(want.data()).enumerate() {
        let err = (g - w).abs();
        assert!(
            err <= atol + rtol * w.abs(),
            "{name} on {} (binding {} B): element {i} is {g}, CPU says {w}",
            gpu.name(),
            gpu.max_binding_bytes()
        );
        worst = worst.max(err);
    }
    println!(
        "GPUCHECK {name}: max abs error {worst:.3e} (atol {atol:e}, rtol {rtol:e}; {} elements; binding {} B)",
        want.numel(),
        gpu.max_binding_bytes()
    );
    worst
}

/// Seeded uniform f32 tensor.
pub fn uniform32(seed: u64, shape: &[usize], lo: f32, hi: f32) -> Tensor<f32> {
    SeededRng::new(seed).uniform(shape, lo, hi)
}
