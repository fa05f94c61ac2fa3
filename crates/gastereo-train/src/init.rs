//! Initial weights, as the official models make them: convolutions `kaiming_normal_(mode='fan_out',
//! nonlinearity='relu')` (σ = √(2 / fan_out), fan_out = weight dims 0 and 2…, as PyTorch counts
//! them for convolutions and transposed ones), batch norms γ 1, β 0, running mean 0, variance 1.

use gastereo_core::graph::Graph;
use gastereo_core::{Error, Result, SeededRng, Tensor};
use std::collections::HashMap;

/// A fresh tensor for parameter `name` of `shape`, from `rng`. A weight named `….residual.weight`
/// (gastereo's refinement, not the official models) starts at zero, so that its branch starts as
/// the identity; GA-Net-1r2's second SGA's batch norm starts at γ 0.01, next to the identity
/// (exactly 0 would stop its gradient at the ReLU after it).
pub fn fresh(name: &str, shape: &[usize], rng: &mut SeededRng) -> Tensor {
    if name.ends_with(".residual.weight") {
        return Tensor::zeros(shape);
    }
    if name == "cost_agg.sga2.bn_relu.0.weight" {
        return Tensor::from_vec(shape, vec![0.01; shape[0]]);
    }
    let ones = name.ends_with("running_var") || (name.ends_with(".weight") && shape.len() == 1);
    if ones {
        return Tensor::from_vec(shape, vec![1.0; shape[0]]);
    }
    if shape.len() == 1 {
        return Tensor::zeros(shape);
    }
    let fan_out = shape[0] * shape[2..].iter().product::<usize>();
    rng.normal(shape, (2.0 / fan_out as f32).sqrt())
}

/// Fresh weights for every parameter of `graph`, in the graph's order, from `seed`.
pub fn fresh_weights(graph: &Graph, seed: u64) -> HashMap<String, Tensor> {
    let mut rng = SeededRng::new(seed);
    graph.params().into_iter().map(|(n, s)| (n.to_string(), fresh(n, s, &mut rng))).collect()
}

/// `given` bound strictly to `graph`: every parameter present with its shape. Missing ones under
/// `heads` (the training heads such as `cost_agg.disp0.`, which an inference export lacks, or the
/// refinement that GA-Net-1 weights lack) are made fresh and named in the returned note; tensors
/// the graph does not use are kept.
pub fn bind_for_training(
    given: HashMap<String, Tensor>,
    graph: &Graph,
    heads: &[&str],
    seed: u64,
    what: &str,
) -> Result<(HashMap<String, Tensor>, Option<String>)> {
    let mut rng = SeededRng::new(seed);
    let mut weights = given;
    let mut fresh_heads = Vec::new();
    for (name, shape) in graph.params() {
        match weights.get(name) {
            Some(t) if t.shape() == shape => {}
            Some(t) => {
                return Err(Error::Invalid(format!("{what}: {name} is {:?}, the model needs {shape:?}", t.shape())));
            }
            None if heads.iter().any(|h| name.starts_with(h)) => {
                weights.insert(name.to_string(), fresh(name, shape, &mut rng));
                fresh_heads.push(name.to_string());
            }
            None => return Err(Error::Invalid(format!("{what}: no tensor {name} (shape {shape:?})"))),
        }
    }
    let note = (!fresh_heads.is_empty()).then(|| {
        let under: Vec<String> = heads
            .iter()
            .map(|h| (h, fresh_heads.iter().filter(|n| n.starts_with(h)).count()))
            .filter(|&(_, count)| count > 0)
            .map(|(h, count)| format!("{h}* ({count} tensors)"))
            .collect();
        format!("{what} lacks {}: made fresh, as a new model starts", under.join(", "))
    });
    Ok((weights, note))
}
