//! Deterministic weights for tests and benchmarks where no checkpoint is wanted: splitmix64 seeded
//! by FNV-1a of the parameter name, 24-bit uniforms in [0, 1). `tests/fixtures/ganet_reference.py`
//! generates the same values, so PyTorch and gastereo run identical models.

use gastereo_core::graph::Graph;
use gastereo_core::Tensor;
use std::collections::HashMap;

fn fnv1a(name: &str) -> u64 {
    name.bytes().fold(0xCBF2_9CE4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01B3))
}

/// `count` uniforms in [0, 1) for `name` and `seed` (also the seeded ±1 projections of the training fixture).
pub fn uniforms(name: &str, seed: u64, count: usize) -> impl Iterator<Item = f64> {
    let state = fnv1a(name) ^ seed;
    (1..=count as u64).map(move |i| {
        let mut z = state.wrapping_add(i.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 40) as f64 / (1u64 << 24) as f64
    })
}

/// One parameter: BN scales and running variances in [0.5, 1.5), BN shifts and running means in
/// [−0.1, 0.1), convolution weights uniform with the variance 2 / fan-in.
pub fn synthetic(name: &str, shape: &[usize], seed: u64) -> Tensor<f32> {
    let count = shape.iter().product();
    let scale_like = name.ends_with("running_var") || (name.ends_with(".weight") && shape.len() == 1);
    let shift_like = name.ends_with("running_mean") || name.ends_with(".bias");
    let bound = (6.0 / shape[1..].iter().product::<usize>().max(1) as f64).sqrt();
    let data = uniforms(name, seed, count)
        .map(|u| {
            let v = if scale_like {
                0.5 + u
            } else if shift_like {
                (u - 0.5) * 0.2
            } else {
                (2.0 * u - 1.0) * bound
            };
            v as f32
        })
        .collect();
    Tensor::from_vec(shape, data)
}

/// Every parameter of `graph`, by name.
pub fn synthetic_weights(graph: &Graph, seed: u64) -> HashMap<String, Tensor<f32>> {
    graph.params().into_iter().map(|(name, shape)| (name.to_string(), synthetic(name, shape, seed))).collect()
}
