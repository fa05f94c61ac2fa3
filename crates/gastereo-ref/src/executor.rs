//! Runs a [`Graph`] on the CPU reference, freeing every value after its last use.

use crate::{batch_norm, conv, conv_transpose, cost_volume, disparity_regression, elementwise, l1_normalize, lga};
use crate::{resize, sga, softmin};
use gastereo_core::graph::{fed, Graph, Op};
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
    for (i, node) in graph.nodes().iter().enumerate() {
        let arg = |k: usize| values[node.inputs[k]].as_ref().expect("inputs are computed before use");
        let out = match &node.op {
            Op::Input(name) | Op::Param(name) => fed(feeds, name, &node.shape, Tensor::shape)?.clone(),
            Op::Conv(p) => conv::conv(arg(0), arg(1), *p)?,
            Op::ConvTranspose(p) => conv_transpose::conv_transpose(arg(0), arg(1), *p)?,
            Op::BatchNorm(p) => {
                let st = batch_norm::BatchNormState {
                    weight: arg(1).clone(),
                    bias: arg(2).clone(),
                    running_mean: arg(3).clone(),
                    running_var: arg(4).clone(),
                };
                batch_norm::batch_norm_inference(arg(0), &st, *p)?
            }
            Op::Relu => elementwise::relu(arg(0)),
            Op::Add => elementwise::add(arg(0), arg(1))?,
            Op::Concat => {
                let parts: Vec<&Tensor<T>> = (0..node.inputs.len()).map(arg).collect();
                elementwise::concat(&parts)?
            }
            Op::Resize(size) => resize::resize(arg(0), size)?,
            Op::CostVolume(planes) => cost_volume::cost_volume(arg(0), arg(1), *planes)?,
            Op::L1Normalize(axis) => l1_normalize::l1_normalize(arg(0), *axis)?,
            Op::Sga => sga::sga(arg(0), arg(1))?.0,
            Op::Lga => lga::lga(arg(0), arg(1))?,
            Op::Softmin => softmin::softmin(arg(0))?,
            Op::DisparityRegression => disparity_regression::disparity_regression(arg(0))?,
            Op::Reshape(shape) => arg(0).clone().reshape(shape),
        };
        for &v in &node.inputs {
            if last_use[v] == i {
                values[v] = None;
            }
        }
        values[i] = Some(out);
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
