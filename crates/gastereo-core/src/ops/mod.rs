//! The ops of a graph and each family's rules, one module a family (named as its kernels in every
//! backend): the builder that checks its inputs and gives its output's shape, its FLOPs and the
//! gradients of its inputs. This module holds the list of ops and the dispatch to those rules, with
//! no wildcard: a new op does not compile until it has a family, FLOPs and a gradient rule (or is
//! refused by one).

mod batch_norm;
mod conv;
mod conv_transpose;
mod cost_volume;
mod disparity_confidence;
mod disparity_regression;
mod elementwise;
mod l1_normalize;
mod lga;
mod resize;
mod sga;
mod smooth_l1;
mod softmin;
pub mod warp;

use crate::fusion::Fused;
use crate::graph::{Graph, Value};
use crate::{BatchNormParams, ConvParams, Error, Result};

#[derive(Clone, Debug, PartialEq)]
pub enum Op {
    /// An input given at run time (the left or right image).
    Input(String),
    /// A weight, found by its (official) name.
    Param(String),
    /// x, weight (Co, Ci, k…)
    Conv(ConvParams),
    /// x, weight (Ci, Co, k…)
    ConvTranspose(ConvParams),
    /// x, weight, bias, running mean, running var: inference with running statistics.
    BatchNorm(BatchNormParams),
    Relu,
    Add,
    /// Multiplication by a constant (its own gradient's op).
    Scale(f64),
    /// Along channels.
    Concat,
    /// Bilinear / trilinear to this spatial size.
    Resize(Vec<usize>),
    /// left, right features → (N, 2C, planes, H, W)
    CostVolume(usize),
    L1Normalize(usize),
    /// cost, normalized guidance (N, 20C, H, W)
    Sga,
    /// x (N, D, H, W), normalized filters (N, 75, H, W)
    Lga,
    Softmin,
    /// `Σ d·p_d` over every plane, or with `Some(k)` over the 2k + 1 planes around the most
    /// probable one (the first, on ties), renormalized: an inference-only sharpening, since a
    /// distribution with two modes (depth edges) otherwise regresses to a disparity between them.
    DisparityRegression(Option<usize>),
    /// probabilities (N, D, H, W), disparities (N, H, W) → the mass on the planes within this
    /// radius of each disparity's nearest plane (clamped to the planes there are): how much of its
    /// distribution a pixel's disparity carries. Inference only.
    DisparityConfidence(usize),
    /// x (N, C, H, W), disparities (N, H, W) → x sampled at `w − d` in each row ([`warp`]).
    Warp,
    /// The same values under another shape.
    Reshape(Vec<usize>),

    // Training. A node that makes several values is followed at once by an `Output(k)` node for
    // each value after its first.
    /// Extra value `k` (1, 2, …) of the node it reads, made by that node.
    Output(usize),
    /// As `BatchNorm`, with the batch's statistics (biased variance); values 1 and 2 are the running
    /// mean and variance updated with the momentum.
    BatchNormTrain(BatchNormParams),
    /// As `Sga`; value 1 is the direction (0..4, as f32) that won each element, for the backward.
    SgaTrain,
    /// prediction, target → [mean smooth L1 over valid pixels (0 < target < max), their count].
    SmoothL1 {
        max_disp: f64,
    },

    // Backward: each makes the gradients of one forward op from its output gradient `gy`.
    /// weight, gy → input gradient.
    ConvBackwardInput(ConvParams),
    /// x, weight, gy → weight gradient.
    ConvBackwardWeight(ConvParams),
    /// weight, gy → input gradient.
    ConvTransposeBackwardInput(ConvParams),
    /// x, weight, gy → weight gradient.
    ConvTransposeBackwardWeight(ConvParams),
    /// x, weight, bias, running mean, running var, gy → input gradient; values 1 and 2: γ and β.
    BatchNormTrainBackward(BatchNormParams),
    /// x, gy
    ReluBackward,
    /// gy → the gradient of the first part; value k: of part k.
    ConcatBackward,
    /// gy → the gradient of the resized input.
    ResizeBackward,
    /// gy → left features; value 1: right features.
    CostVolumeBackward,
    /// x, gy
    L1NormalizeBackward(usize),
    /// cost, guidance, winning directions, gy → cost; value 1: guidance.
    SgaBackward,
    /// x, filters, gy → x; value 1: filters.
    LgaBackward,
    /// probabilities (the softmin's output), gy
    SoftminBackward,
    /// gy → probabilities.
    DisparityRegressionBackward,
    /// x, disparities, gy → x; value 1: disparities.
    WarpBackward,
    /// prediction, target, [`Op::SmoothL1`]'s output → prediction, for the loss scaled by `weight`.
    SmoothL1Backward {
        max_disp: f64,
        weight: f64,
    },

    /// Several inference ops as one, made by a rewrite ([`crate::fusion`]).
    Fused(Fused),
}

impl Op {
    /// The op family's name, as its modules are named ("conv", "sga", …).
    pub fn family(&self) -> &'static str {
        match self {
            Op::Input(_) => "input",
            Op::Param(_) => "param",
            Op::Conv(_) => "conv",
            Op::ConvTranspose(_) => "conv_transpose",
            Op::BatchNorm(_) => "batch_norm",
            Op::Relu => "relu",
            Op::Add => "add",
            Op::Scale(_) => "scale",
            Op::Concat => "concat",
            Op::Resize(_) => "resize",
            Op::CostVolume(_) => "cost_volume",
            Op::L1Normalize(_) => "l1_normalize",
            Op::Sga => "sga",
            Op::Lga => "lga",
            Op::Softmin => "softmin",
            Op::DisparityRegression(_) => "disparity_regression",
            Op::DisparityConfidence(_) => "disparity_confidence",
            Op::Warp | Op::WarpBackward => "warp",
            Op::Reshape(_) => "reshape",
            Op::Output(_) => "output",
            Op::BatchNormTrain(_) | Op::BatchNormTrainBackward(_) => "batch_norm",
            Op::SgaTrain | Op::SgaBackward => "sga",
            Op::SmoothL1 { .. } | Op::SmoothL1Backward { .. } => "smooth_l1",
            Op::ConvBackwardInput(_) | Op::ConvBackwardWeight(_) => "conv",
            Op::ConvTransposeBackwardInput(_) | Op::ConvTransposeBackwardWeight(_) => "conv_transpose",
            Op::ReluBackward => "relu",
            Op::ConcatBackward => "concat",
            Op::ResizeBackward => "resize",
            Op::CostVolumeBackward => "cost_volume",
            Op::L1NormalizeBackward(_) => "l1_normalize",
            Op::LgaBackward => "lga",
            Op::SoftminBackward => "softmin",
            Op::DisparityRegressionBackward => "disparity_regression",
            Op::Fused(f) => f.family(),
        }
    }
}

/// The gradients of `(input, its gradient)` of forward node `v` given its output's gradient `gy`,
/// for the inputs that `needs` marks (the values a trainable parameter reaches).
pub fn backward(g: &mut Graph, v: Value, gy: Value, needs: &[bool]) -> Result<Vec<(Value, Value)>> {
    let op = g.node(v).op.clone();
    let refused = |why: &str| Err(Error::Invalid(format!("{} {why} in a training graph", op.family())));
    Ok(match &op {
        Op::Conv(p) => conv::backward(g, v, *p, gy, needs),
        Op::ConvTranspose(p) => conv_transpose::backward(g, v, *p, gy, needs),
        Op::BatchNormTrain(p) => batch_norm::backward(g, v, *p, gy),
        Op::BatchNorm(p) => batch_norm::frozen_backward(g, v, *p, gy),
        Op::Relu => elementwise::relu_backward(g, v, gy),
        Op::Add => elementwise::add_backward(g, v, gy),
        Op::Scale(f) => elementwise::scale_backward(g, v, *f, gy),
        Op::Concat => elementwise::concat_backward(g, v, gy),
        Op::Reshape(_) => elementwise::reshape_backward(g, v, gy)?,
        Op::Resize(_) => resize::backward(g, v, gy),
        Op::CostVolume(_) => cost_volume::backward(g, v, gy),
        Op::L1Normalize(axis) => l1_normalize::backward(g, v, *axis, gy),
        Op::SgaTrain => sga::backward(g, v, gy),
        Op::Lga => lga::backward(g, v, gy),
        Op::Softmin => softmin::backward(g, v, gy),
        Op::DisparityRegression(None) => disparity_regression::backward(g, v, gy),
        Op::Warp => warp::backward(g, v, gy),
        // No inputs to differentiate; the loss's own gradient is seeded by the caller.
        Op::Input(_) | Op::Param(_) | Op::Output(_) | Op::SmoothL1 { .. } => vec![],
        Op::Sga | Op::DisparityRegression(Some(_)) | Op::Fused(_) => return refused("in inference mode"),
        Op::DisparityConfidence(_) => return refused("(inference only)"),
        Op::ConvBackwardInput(_)
        | Op::ConvBackwardWeight(_)
        | Op::ConvTransposeBackwardInput(_)
        | Op::ConvTransposeBackwardWeight(_)
        | Op::BatchNormTrainBackward(_)
        | Op::ReluBackward
        | Op::ConcatBackward
        | Op::ResizeBackward
        | Op::CostVolumeBackward
        | Op::L1NormalizeBackward(_)
        | Op::SgaBackward
        | Op::LgaBackward
        | Op::SoftminBackward
        | Op::DisparityRegressionBackward
        | Op::WarpBackward
        | Op::SmoothL1Backward { .. } => return refused("backward (no second derivatives)"),
    })
}

/// Floating-point operations of node `v` (see [`Graph::flops`]).
pub fn flops(g: &Graph, v: Value) -> f64 {
    match &g.node(v).op {
        Op::Conv(_) => conv::flops(g, v),
        Op::ConvBackwardInput(_) | Op::ConvBackwardWeight(_) => conv::backward_flops(g, v),
        Op::ConvTranspose(_) => conv_transpose::flops(g, v),
        Op::ConvTransposeBackwardInput(_) | Op::ConvTransposeBackwardWeight(_) => conv_transpose::backward_flops(g, v),
        Op::BatchNorm(_) => batch_norm::flops(g, v),
        Op::BatchNormTrain(_) | Op::BatchNormTrainBackward(_) => batch_norm::train_flops(g, v),
        Op::Relu | Op::Add | Op::Scale(_) | Op::ReluBackward => elementwise::flops(g, v),
        Op::Sga | Op::SgaTrain => sga::flops(g, v),
        Op::SgaBackward => sga::backward_flops(g, v),
        Op::Lga => lga::flops(g, v),
        Op::LgaBackward => lga::backward_flops(g, v),
        Op::Resize(_) => resize::flops(g, v),
        Op::ResizeBackward => resize::backward_flops(g, v),
        Op::Softmin => softmin::flops(g, v),
        Op::SoftminBackward => softmin::backward_flops(g, v),
        Op::L1Normalize(_) => l1_normalize::flops(g, v),
        Op::L1NormalizeBackward(_) => l1_normalize::backward_flops(g, v),
        Op::DisparityRegression(_) => disparity_regression::flops(g, v),
        Op::DisparityRegressionBackward => disparity_regression::backward_flops(g, v),
        Op::DisparityConfidence(_) => disparity_confidence::flops(g, v),
        Op::Warp => warp::flops(g, v),
        Op::WarpBackward => warp::backward_flops(g, v),
        // Copies, values of other nodes, the loss (a few per pixel) and the fused ops, whose
        // FLOPs the rewrite keeps from the nodes it replaced (`fusion::Plan`).
        Op::Input(_)
        | Op::Param(_)
        | Op::Output(_)
        | Op::Concat
        | Op::ConcatBackward
        | Op::Reshape(_)
        | Op::CostVolume(_)
        | Op::CostVolumeBackward
        | Op::SmoothL1 { .. }
        | Op::SmoothL1Backward { .. }
        | Op::Fused(_) => 0.0,
    }
}

/// The elements of value `v`, as a float for FLOP counts.
fn numel(g: &Graph, v: Value) -> f64 {
    g.shape(v).iter().product::<usize>() as f64
}

/// A backward node of one value: the gradient of input `k` of node `v`, shaped as that input.
fn gradient_of(g: &mut Graph, v: Value, k: usize, op: Op, inputs: &[Value]) -> (Value, Value) {
    let x = g.node(v).inputs[k];
    let shape = g.shape(x).to_vec();
    (x, g.gradient(op, inputs, vec![shape])[0])
}

/// A backward node whose values are the gradients of all the inputs of node `v`, in order.
fn gradients_of_all(g: &mut Graph, v: Value, op: Op, inputs: &[Value]) -> Vec<(Value, Value)> {
    let ins = g.node(v).inputs.clone();
    let shapes = ins.iter().map(|&u| g.shape(u).to_vec()).collect();
    ins.into_iter().zip(g.gradient(op, inputs, shapes)).collect()
}
