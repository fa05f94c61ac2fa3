//! Runs a [`Graph`] on the CPU reference, freeing every value after its last use.

use crate::kernels::RefKernels;
use gastereo_core::executor::with_inputs;
use gastereo_core::executor::Progress;
use gastereo_core::fusion::{rewrite, Fusions};
use gastereo_core::graph::Graph;
use gastereo_core::interpreter;
use gastereo_core::{Executor, Real, Result, Tensor};
use std::collections::HashMap;

/// Evaluates `graph` with `feeds` holding its inputs and weights by name; returns its outputs.
pub fn run<T: Real>(graph: &Graph, feeds: &HashMap<String, Tensor<T>>) -> Result<Vec<Tensor<T>>> {
    run_with_progress(graph, feeds, &mut |_| {})
}

/// [`run`], telling `progress` the fraction of the graph's FLOPs done (0…1) after every op that
/// has any. The reference is the specification: it runs every op as the graph has it, unfused.
pub fn run_with_progress<T: Real>(
    graph: &Graph,
    feeds: &HashMap<String, Tensor<T>>,
    progress: &mut Progress<'_>,
) -> Result<Vec<Tensor<T>>> {
    let plan = rewrite(graph, Fusions::NONE);
    let mut told = |_: &mut RefKernels<T>, i: usize, done: f64| {
        if plan.flops[i] > 0.0 {
            progress(done);
        }
        Ok(())
    };
    interpreter::run(&mut RefKernels::default(), &plan, feeds, &mut told)
}

/// The reference behind the [`Executor`] interface, in f32 (for debugging another backend).
#[derive(Default)]
pub struct RefExecutor {
    weights: HashMap<String, Tensor<f32>>,
}

impl Executor for RefExecutor {
    fn name(&self) -> String {
        "CPU reference".into()
    }

    fn load(&mut self, weights: &HashMap<String, Tensor<f32>>) -> Result<()> {
        self.weights.extend(weights.iter().map(|(k, t)| (k.clone(), t.clone())));
        Ok(())
    }

    fn run(
        &mut self,
        graph: &Graph,
        inputs: &HashMap<String, Tensor<f32>>,
        progress: Option<&mut Progress<'_>>,
    ) -> Result<Vec<Tensor<f32>>> {
        let inputs = inputs.iter().map(|(k, t)| (k.clone(), t.clone())).collect();
        with_inputs(&mut self.weights, inputs, |feeds| run_with_progress(graph, feeds, progress.unwrap_or(&mut |_| {})))
    }

    fn peak_bytes(&self) -> Option<u64> {
        None
    }
}
