//! Runs a [`Graph`] on the CPU reference, freeing every value after its last use.

use crate::kernels::RefKernels;
use gastereo_core::graph::{fed, Graph, Op};
use gastereo_core::kernels;
use gastereo_core::{Executor, Real, Result, Tensor};
use std::collections::HashMap;

/// Evaluates `graph` with `feeds` holding its inputs and weights by name; returns its outputs.
pub fn run<T: Real>(graph: &Graph, feeds: &HashMap<String, Tensor<T>>) -> Result<Vec<Tensor<T>>> {
    run_with_progress(graph, feeds, &mut |_| {})
}

/// [`run`], telling `progress` the fraction of the graph's FLOPs done (0…1) after every op that
/// has any.
pub fn run_with_progress<T: Real>(
    graph: &Graph,
    feeds: &HashMap<String, Tensor<T>>,
    progress: &mut dyn FnMut(f64),
) -> Result<Vec<Tensor<T>>> {
    let total = graph.flops().max(1.0);
    let mut done = 0.0;
    let last_use = graph.last_uses();
    let mut values: Vec<Option<Tensor<T>>> = vec![None; graph.nodes().len()];
    // The extra values of a multi-value node, until their `Output` node takes them.
    let mut extras: HashMap<usize, Tensor<T>> = HashMap::new();
    for (i, node) in graph.nodes().iter().enumerate() {
        let args: Vec<&Tensor<T>> =
            node.inputs.iter().map(|&v| values[v].as_ref().expect("inputs are computed before use")).collect();
        let mut out = match &node.op {
            Op::Input(name) | Op::Param(name) => vec![fed(feeds, name, &node.shape, Tensor::shape)?.clone()],
            Op::Output(_) => vec![extras.remove(&i).expect("made by its node")],
            _ => kernels::eval(&mut RefKernels::default(), graph, i, &args)?,
        };
        for (v, t) in graph.extras(i).into_iter().zip(out.drain(1..)) {
            extras.insert(v, t);
        }
        for &v in &node.inputs {
            if last_use[v] == i {
                values[v] = None;
            }
        }
        // A value nothing reads (a gradient the training does not need) goes at once.
        if last_use[i] != i {
            values[i] = out.pop();
        }
        let flops = graph.node_flops(i);
        if flops > 0.0 {
            done += flops;
            progress(done / total);
        }
    }
    Ok(graph.outputs().iter().map(|&o| values[o].clone().expect("outputs are kept")).collect())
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
        progress: Option<&mut dyn FnMut(f64)>,
    ) -> Result<Vec<Tensor<f32>>> {
        self.weights.extend(inputs.iter().map(|(k, t)| (k.clone(), t.clone())));
        let out = run_with_progress(graph, &self.weights, progress.unwrap_or(&mut |_| {}));
        for k in inputs.keys() {
            self.weights.remove(k);
        }
        out
    }

    fn peak_bytes(&self) -> Option<u64> {
        None
    }
}
