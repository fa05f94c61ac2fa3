//! The ops of a graph as one backend computes them: one method per [`Op`], with the same signature
//! on every backend, and [`eval`], the one place that maps a graph node to its kernel. The fused
//! ops ([`crate::fusion`]) have defaults that run the plain ones; so do the ops that may write
//! into an operand the graph no longer needs.

use crate::fusion::{Epilogue, Fused, Source};
use crate::graph::Graph;
use crate::ops::Op;
use crate::{BatchNormParams, ConvParams, Result};

/// A batch norm's weight, bias, running mean and running variance, in that order.
pub type Stats<'a, T> = [&'a T; 4];

/// One backend's kernels over its tensors (`Tensor<f32>` on the host, `GpuTensor` on a GPU).
/// The inputs of each are those of its [`Op`], in the graph's order.
pub trait Kernels {
    type Tensor;

    fn shape(t: &Self::Tensor) -> &[usize];
    /// The same values under another shape, without a copy.
    fn reshape_owned(&mut self, x: Self::Tensor, shape: &[usize]) -> Self::Tensor;
    /// `a + b` (and its ReLU), into `a`'s buffer where the backend can.
    fn add_into(&mut self, a: Self::Tensor, b: &Self::Tensor, relu: bool) -> Result<Self::Tensor> {
        let sum = self.add(&a, b)?;
        if relu {
            self.relu(&sum)
        } else {
            Ok(sum)
        }
    }

    /// A convolution of `source` (`parts` are its inputs), then the epilogue.
    fn fused_conv(
        &mut self,
        source: Source,
        parts: &[&Self::Tensor],
        w: &Self::Tensor,
        p: ConvParams,
        epilogue: Option<(Epilogue, Stats<Self::Tensor>)>,
    ) -> Result<Self::Tensor> {
        let x = match source {
            Source::Dense => None,
            Source::Concat(_) => Some(self.concat(parts)?),
            Source::CostVolume(planes) => Some(self.cost_volume(parts[0], parts[1], planes)?),
        };
        let y = self.conv(x.as_ref().unwrap_or(parts[0]), w, p)?;
        self.epilogue(y, epilogue)
    }
    fn fused_conv_transpose(
        &mut self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        p: ConvParams,
        epilogue: (Epilogue, Stats<Self::Tensor>),
    ) -> Result<Self::Tensor> {
        let y = self.conv_transpose(x, w, p)?;
        self.epilogue(y, Some(epilogue))
    }
    fn fused_sga(
        &mut self,
        cost: &Self::Tensor,
        guidance: &Self::Tensor,
        epilogue: (Epilogue, Stats<Self::Tensor>),
    ) -> Result<Self::Tensor> {
        let y = self.sga(cost, guidance)?;
        self.epilogue(y, Some(epilogue))
    }
    fn add_relu(&mut self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor> {
        let sum = self.add(a, b)?;
        self.relu(&sum)
    }
    /// See [`Fused::SoftArgmin`].
    fn soft_argmin(
        &mut self,
        x: &Self::Tensor,
        resize: Option<&[usize]>,
        window: Option<usize>,
    ) -> Result<Self::Tensor> {
        let p = self.softmin_of(x, resize)?;
        self.disparity_regression(&p, window)
    }
    /// See [`Fused::SoftConfidence`].
    fn soft_confidence(
        &mut self,
        x: &Self::Tensor,
        disp: &Self::Tensor,
        resize: Option<&[usize]>,
        radius: usize,
    ) -> Result<Self::Tensor> {
        let p = self.softmin_of(x, resize)?;
        self.disparity_confidence(&p, disp, radius)
    }
    /// The softmin of x, after a one-channel trilinear up-sampling of x to `resize` (reshaped to
    /// (N, D, H, W)) if any: the probabilities of a fused soft argmin or confidence.
    fn softmin_of(&mut self, x: &Self::Tensor, resize: Option<&[usize]>) -> Result<Self::Tensor> {
        match resize {
            Some(size) => {
                let up = self.resize(x, size)?;
                let [n, _, d, h, w] = *Self::shape(&up) else { unreachable!("a one-channel 5D up-sampling") };
                let up = self.reshape_owned(up, &[n, d, h, w]);
                self.softmin(&up)
            }
            None => self.softmin(x),
        }
    }
    /// The batch norm and ReLU of an epilogue, applied after the op.
    fn epilogue(&mut self, y: Self::Tensor, epilogue: Option<(Epilogue, Stats<Self::Tensor>)>) -> Result<Self::Tensor> {
        let Some((e, stats)) = epilogue else { return Ok(y) };
        let normed = self.batch_norm(&y, stats, e.bn)?;
        if e.relu {
            self.relu(&normed)
        } else {
            Ok(normed)
        }
    }

    fn conv(&mut self, x: &Self::Tensor, w: &Self::Tensor, p: ConvParams) -> Result<Self::Tensor>;
    fn conv_transpose(&mut self, x: &Self::Tensor, w: &Self::Tensor, p: ConvParams) -> Result<Self::Tensor>;
    /// With the running statistics.
    fn batch_norm(&mut self, x: &Self::Tensor, stats: Stats<Self::Tensor>, p: BatchNormParams) -> Result<Self::Tensor>;
    fn relu(&mut self, x: &Self::Tensor) -> Result<Self::Tensor>;
    fn add(&mut self, a: &Self::Tensor, b: &Self::Tensor) -> Result<Self::Tensor>;
    fn scale(&mut self, x: &Self::Tensor, factor: f64) -> Result<Self::Tensor>;
    fn concat(&mut self, parts: &[&Self::Tensor]) -> Result<Self::Tensor>;
    fn resize(&mut self, x: &Self::Tensor, size: &[usize]) -> Result<Self::Tensor>;
    fn cost_volume(&mut self, left: &Self::Tensor, right: &Self::Tensor, planes: usize) -> Result<Self::Tensor>;
    fn l1_normalize(&mut self, x: &Self::Tensor, axis: usize) -> Result<Self::Tensor>;
    fn sga(&mut self, cost: &Self::Tensor, guidance: &Self::Tensor) -> Result<Self::Tensor>;
    fn lga(&mut self, x: &Self::Tensor, filters: &Self::Tensor) -> Result<Self::Tensor>;
    fn softmin(&mut self, x: &Self::Tensor) -> Result<Self::Tensor>;
    fn disparity_regression(&mut self, p: &Self::Tensor, window: Option<usize>) -> Result<Self::Tensor>;
    fn disparity_confidence(&mut self, p: &Self::Tensor, disp: &Self::Tensor, radius: usize) -> Result<Self::Tensor>;
    /// See [`Op::Warp`].
    fn warp(&mut self, x: &Self::Tensor, disp: &Self::Tensor) -> Result<Self::Tensor>;
    /// A copy under another shape (an executor that owns the input at its last use takes it over
    /// instead).
    fn reshape(&mut self, x: &Self::Tensor, shape: &[usize]) -> Result<Self::Tensor>;

    /// The output, and the running mean and variance updated with the batch's statistics.
    fn batch_norm_train(
        &mut self,
        x: &Self::Tensor,
        stats: Stats<Self::Tensor>,
        p: BatchNormParams,
    ) -> Result<[Self::Tensor; 3]>;
    /// The output, and the direction (0..4) that won each element.
    fn sga_train(&mut self, cost: &Self::Tensor, guidance: &Self::Tensor) -> Result<[Self::Tensor; 2]>;
    /// [the mean smooth L1 over the valid pixels, their count].
    fn smooth_l1(&mut self, pred: &Self::Tensor, target: &Self::Tensor, max_disp: f64) -> Result<Self::Tensor>;

    fn conv_backward_input(
        &mut self,
        x_shape: &[usize],
        w: &Self::Tensor,
        gy: &Self::Tensor,
        p: ConvParams,
    ) -> Result<Self::Tensor>;
    fn conv_backward_weight(
        &mut self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        gy: &Self::Tensor,
        p: ConvParams,
    ) -> Result<Self::Tensor>;
    fn conv_transpose_backward_input(
        &mut self,
        x_shape: &[usize],
        w: &Self::Tensor,
        gy: &Self::Tensor,
        p: ConvParams,
    ) -> Result<Self::Tensor>;
    fn conv_transpose_backward_weight(
        &mut self,
        x: &Self::Tensor,
        w: &Self::Tensor,
        gy: &Self::Tensor,
        p: ConvParams,
    ) -> Result<Self::Tensor>;
    /// The gradients of x, γ and β.
    fn batch_norm_train_backward(
        &mut self,
        x: &Self::Tensor,
        stats: Stats<Self::Tensor>,
        gy: &Self::Tensor,
        p: BatchNormParams,
    ) -> Result<[Self::Tensor; 3]>;
    fn relu_backward(&mut self, x: &Self::Tensor, gy: &Self::Tensor) -> Result<Self::Tensor>;
    /// The gradient of each part, `channels` each.
    fn concat_backward(&mut self, gy: &Self::Tensor, channels: &[usize]) -> Result<Vec<Self::Tensor>>;
    fn resize_backward(&mut self, x_shape: &[usize], gy: &Self::Tensor) -> Result<Self::Tensor>;
    /// The gradients of the left and right features.
    fn cost_volume_backward(&mut self, features: &[usize], gy: &Self::Tensor) -> Result<[Self::Tensor; 2]>;
    fn l1_normalize_backward(&mut self, x: &Self::Tensor, gy: &Self::Tensor, axis: usize) -> Result<Self::Tensor>;
    /// The gradients of the cost and the guidance.
    fn sga_backward(
        &mut self,
        cost: &Self::Tensor,
        guidance: &Self::Tensor,
        directions: &Self::Tensor,
        gy: &Self::Tensor,
    ) -> Result<[Self::Tensor; 2]>;
    /// The gradients of x and the filters.
    fn lga_backward(
        &mut self,
        x: &Self::Tensor,
        filters: &Self::Tensor,
        gy: &Self::Tensor,
    ) -> Result<[Self::Tensor; 2]>;
    /// From the softmin's output and its gradient.
    fn softmin_backward(&mut self, p: &Self::Tensor, gy: &Self::Tensor) -> Result<Self::Tensor>;
    fn disparity_regression_backward(&mut self, p_shape: &[usize], gy: &Self::Tensor) -> Result<Self::Tensor>;
    /// The gradients of x and the disparities.
    fn warp_backward(&mut self, x: &Self::Tensor, disp: &Self::Tensor, gy: &Self::Tensor) -> Result<[Self::Tensor; 2]>;
    /// The prediction's gradient of the loss times `weight`; `loss` is [`Kernels::smooth_l1`]'s output.
    fn smooth_l1_backward(
        &mut self,
        pred: &Self::Tensor,
        target: &Self::Tensor,
        loss: &Self::Tensor,
        max_disp: f64,
        weight: f64,
    ) -> Result<Self::Tensor>;
}

/// The values node `i` of `graph` makes from its inputs `a`, by `k`'s kernels: the first, then
/// the extra ones that its [`Op::Output`] nodes take.
pub fn eval<K: Kernels + ?Sized>(k: &mut K, graph: &Graph, i: usize, a: &[&K::Tensor]) -> Result<Vec<K::Tensor>> {
    let node = graph.node(i);
    let stats = |j: usize| stats(&a[j..j + 4]);
    let shape = node.shape.as_slice();
    Ok(match &node.op {
        Op::Conv(p) => vec![k.conv(a[0], a[1], *p)?],
        Op::ConvTranspose(p) => vec![k.conv_transpose(a[0], a[1], *p)?],
        Op::BatchNorm(p) => vec![k.batch_norm(a[0], stats(1), *p)?],
        Op::Relu => vec![k.relu(a[0])?],
        Op::Add => vec![k.add(a[0], a[1])?],
        Op::Scale(f) => vec![k.scale(a[0], *f)?],
        Op::Concat => vec![k.concat(a)?],
        Op::Resize(size) => vec![k.resize(a[0], size)?],
        Op::CostVolume(planes) => vec![k.cost_volume(a[0], a[1], *planes)?],
        Op::L1Normalize(axis) => vec![k.l1_normalize(a[0], *axis)?],
        Op::Sga => vec![k.sga(a[0], a[1])?],
        Op::Lga => vec![k.lga(a[0], a[1])?],
        Op::Softmin => vec![k.softmin(a[0])?],
        Op::DisparityRegression(window) => vec![k.disparity_regression(a[0], *window)?],
        Op::DisparityConfidence(radius) => vec![k.disparity_confidence(a[0], a[1], *radius)?],
        Op::Warp => vec![k.warp(a[0], a[1])?],
        Op::Reshape(to) => vec![k.reshape(a[0], to)?],
        Op::BatchNormTrain(p) => k.batch_norm_train(a[0], stats(1), *p)?.into(),
        Op::SgaTrain => k.sga_train(a[0], a[1])?.into(),
        Op::SmoothL1 { max_disp } => vec![k.smooth_l1(a[0], a[1], *max_disp)?],
        Op::ConvBackwardInput(p) => vec![k.conv_backward_input(shape, a[0], a[1], *p)?],
        Op::ConvBackwardWeight(p) => vec![k.conv_backward_weight(a[0], a[1], a[2], *p)?],
        Op::ConvTransposeBackwardInput(p) => vec![k.conv_transpose_backward_input(shape, a[0], a[1], *p)?],
        Op::ConvTransposeBackwardWeight(p) => vec![k.conv_transpose_backward_weight(a[0], a[1], a[2], *p)?],
        Op::BatchNormTrainBackward(p) => k.batch_norm_train_backward(a[0], stats(1), a[5], *p)?.into(),
        Op::ReluBackward => vec![k.relu_backward(a[0], a[1])?],
        Op::ConcatBackward => k.concat_backward(a[0], &graph.part_channels(i))?,
        Op::ResizeBackward => vec![k.resize_backward(shape, a[0])?],
        Op::CostVolumeBackward => k.cost_volume_backward(shape, a[0])?.into(),
        Op::L1NormalizeBackward(axis) => vec![k.l1_normalize_backward(a[0], a[1], *axis)?],
        Op::SgaBackward => k.sga_backward(a[0], a[1], a[2], a[3])?.into(),
        Op::LgaBackward => k.lga_backward(a[0], a[1], a[2])?.into(),
        Op::SoftminBackward => vec![k.softmin_backward(a[0], a[1])?],
        Op::DisparityRegressionBackward => vec![k.disparity_regression_backward(shape, a[0])?],
        Op::WarpBackward => k.warp_backward(a[0], a[1], a[2])?.into(),
        Op::SmoothL1Backward { max_disp, weight } => vec![k.smooth_l1_backward(a[0], a[1], a[2], *max_disp, *weight)?],
        Op::Fused(f) => vec![eval_fused(k, f, a)?],
        Op::Input(_) | Op::Param(_) | Op::Output(_) => unreachable!("the executor feeds inputs and hands out extras"),
    })
}

fn eval_fused<K: Kernels + ?Sized>(k: &mut K, f: &Fused, a: &[&K::Tensor]) -> Result<K::Tensor> {
    // An epilogue's statistics are the node's last four inputs.
    let tail = |e: Epilogue| (e, stats(&a[a.len() - 4..]));
    match f {
        Fused::Conv { conv, source, epilogue } => {
            let n = source.inputs();
            k.fused_conv(*source, &a[..n], a[n], *conv, epilogue.map(tail))
        }
        Fused::ConvTranspose { conv, epilogue } => k.fused_conv_transpose(a[0], a[1], *conv, tail(*epilogue)),
        Fused::Sga { epilogue } => k.fused_sga(a[0], a[1], tail(*epilogue)),
        Fused::AddRelu => k.add_relu(a[0], a[1]),
        Fused::SoftArgmin { resize, window } => k.soft_argmin(a[0], resize.as_deref(), *window),
        Fused::SoftConfidence { resize, radius } => k.soft_confidence(a[0], a[1], resize.as_deref(), *radius),
    }
}

fn stats<'a, T>(a: &[&'a T]) -> Stats<'a, T> {
    [a[0], a[1], a[2], a[3]]
}
