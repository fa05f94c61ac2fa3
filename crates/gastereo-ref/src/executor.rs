//! Runs a [`Graph`] on the CPU reference, freeing every value after its last use.

use crate::{batch_norm, conv, conv_transpose, cost_volume, disparity_regression, elementwise, l1_normalize, lga};
use crate::{resize, sga, smooth_l1, softmin};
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
    // The extra values of a multi-value node, until their `Output` node takes them.
    let mut extras: HashMap<usize, Tensor<T>> = HashMap::new();
    for (i, node) in graph.nodes().iter().enumerate() {
        let args: Vec<&Tensor<T>> =
            node.inputs.iter().map(|&v| values[v].as_ref().expect("inputs are computed before use")).collect();
        let mut out = match &node.op {
            Op::Input(name) | Op::Param(name) => vec![fed(feeds, name, &node.shape, Tensor::shape)?.clone()],
            Op::Output(_) => vec![extras.remove(&i).expect("made by its node")],
            _ => eval(graph, i, &args)?,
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

/// The values node `i` makes from its inputs `a`.
fn eval<T: Real>(graph: &Graph, i: usize, a: &[&Tensor<T>]) -> Result<Vec<Tensor<T>>> {
    let node = graph.node(i);
    let state = |k: usize| batch_norm::BatchNormState {
        weight: a[k].clone(),
        bias: a[k + 1].clone(),
        running_mean: a[k + 2].clone(),
        running_var: a[k + 3].clone(),
    };
    let one = |t: Tensor<T>| vec![t];
    let two = |(x, y): (Tensor<T>, Tensor<T>)| vec![x, y];
    Ok(match &node.op {
        Op::Conv(p) => one(conv::conv(a[0], a[1], *p)?),
        Op::ConvTranspose(p) => one(conv_transpose::conv_transpose(a[0], a[1], *p)?),
        Op::BatchNorm(p) => one(batch_norm::batch_norm_inference(a[0], &state(1), *p)?),
        Op::Relu => one(elementwise::relu(a[0])),
        Op::Add => one(elementwise::add(a[0], a[1])?),
        Op::Scale(f) => one(elementwise::scale(a[0], *f)),
        Op::Concat => one(elementwise::concat(a)?),
        Op::Resize(size) => one(resize::resize(a[0], size)?),
        Op::CostVolume(planes) => one(cost_volume::cost_volume(a[0], a[1], *planes)?),
        Op::L1Normalize(axis) => one(l1_normalize::l1_normalize(a[0], *axis)?),
        Op::Sga => one(sga::sga(a[0], a[1])?.0),
        Op::Lga => one(lga::lga(a[0], a[1])?),
        Op::Softmin => one(softmin::softmin(a[0])?),
        Op::DisparityRegression(None) => one(disparity_regression::disparity_regression(a[0])?),
        Op::DisparityRegression(Some(k)) => one(disparity_regression::disparity_regression_window(a[0], *k)?),
        Op::Reshape(shape) => one(a[0].clone().reshape(shape)),
        Op::BatchNormTrain(p) => {
            let r = batch_norm::batch_norm_train(a[0], &state(1), *p)?;
            vec![r.y, r.running_mean, r.running_var]
        }
        Op::SgaTrain => {
            let (y, mask) = sga::sga(a[0], a[1])?;
            let directions = Tensor::from_vec(y.shape(), mask.iter().map(|&m| T::of(m as f64)).collect());
            vec![y, directions]
        }
        Op::SmoothL1 { max_disp } => {
            let loss = smooth_l1::smooth_l1(a[0], a[1], *max_disp)?;
            let count = T::of(smooth_l1::count_valid(a[1], *max_disp) as f64);
            one(Tensor::from_vec(&[2], vec![loss, count]))
        }
        Op::ConvBackwardInput(p) => one(conv::conv_backward_input(&node.shape, a[0], a[1], *p)?),
        Op::ConvBackwardWeight(p) => one(conv::conv_backward_weight(a[0], a[1].shape(), a[2], *p)?),
        Op::ConvTransposeBackwardInput(p) => {
            one(conv_transpose::conv_transpose_backward_input(&node.shape, a[0], a[1], *p)?)
        }
        Op::ConvTransposeBackwardWeight(p) => {
            one(conv_transpose::conv_transpose_backward_weight(a[0], a[1].shape(), a[2], *p)?)
        }
        Op::BatchNormTrainBackward(p) => {
            let st = state(1);
            let stats = batch_norm::batch_norm_train(a[0], &st, *p)?.stats;
            let (gx, gg, gb) = batch_norm::batch_norm_train_backward(a[0], &st, &stats, a[5], *p)?;
            vec![gx, gg, gb]
        }
        Op::ReluBackward => one(elementwise::relu_backward(a[0], a[1])?),
        Op::ConcatBackward => elementwise::concat_backward(a[0], &graph.part_channels(i))?,
        Op::ResizeBackward => one(resize::resize_backward(&node.shape, a[0])?),
        Op::CostVolumeBackward => two(cost_volume::cost_volume_backward(&node.shape, a[0])?),
        Op::L1NormalizeBackward(axis) => one(l1_normalize::l1_normalize_backward(a[0], a[1], *axis)?),
        Op::SgaBackward => {
            let mask: sga::SgaMask = a[2].data().iter().map(|d| d.to_u8().expect("a direction 0..4")).collect();
            two(sga::sga_backward(a[0], a[1], &mask, a[3])?)
        }
        Op::LgaBackward => two(lga::lga_backward(a[0], a[1], a[2])?),
        Op::SoftminBackward => one(softmin::softmin_backward(a[0], a[1])?),
        Op::DisparityRegressionBackward => one(disparity_regression::disparity_regression_backward(&node.shape, a[0])?),
        Op::SmoothL1Backward { max_disp, weight } => {
            one(smooth_l1::smooth_l1_backward(a[0], a[1], *max_disp, T::of(*weight))?)
        }
        Op::Input(_) | Op::Param(_) | Op::Output(_) => unreachable!("handled by the caller"),
    })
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
