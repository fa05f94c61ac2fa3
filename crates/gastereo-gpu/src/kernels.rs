//! The GPU's kernels behind [`Kernels`]: each records its dispatches into the open encoder.

use crate::batch_norm::{self, BatchNormTensors};
use crate::runtime::{Gpu, GpuTensor};
use crate::{
    conv, conv_transpose, cost_volume, cost_volume_conv, disparity_regression, elementwise, l1_normalize, lga,
};
use crate::{disparity_confidence, resize, sga, smooth_l1, softmin, warp};
use gastereo_core::fusion::{Epilogue, Source};
use gastereo_core::kernels::{Kernels, Stats};
use gastereo_core::{BatchNormParams, ConvParams, Result};

/// The ops on one GPU.
pub struct GpuKernels<'a>(pub &'a Gpu);

/// A copy of `t` under `shape`.
fn copy_of(gpu: &Gpu, t: &GpuTensor, shape: &[usize]) -> Result<GpuTensor> {
    let c = gpu.empty(shape)?;
    gpu.copy(t, 0, &c, 0, t.numel());
    Ok(c)
}

fn tensors<'a>([weight, bias, running_mean, running_var]: Stats<'a, GpuTensor>) -> BatchNormTensors<'a> {
    BatchNormTensors { weight, bias, running_mean, running_var }
}

type T = GpuTensor;

impl Kernels for GpuKernels<'_> {
    type Tensor = GpuTensor;

    fn shape(t: &T) -> &[usize] {
        t.shape()
    }
    fn reshape_owned(&mut self, x: T, shape: &[usize]) -> T {
        x.reshape(shape)
    }
    /// The cost volume or concatenation read chunk by chunk (it never exists whole), then the
    /// epilogue's plain ops.
    fn fused_conv(
        &mut self,
        source: Source,
        parts: &[&T],
        w: &T,
        p: ConvParams,
        epilogue: Option<(Epilogue, Stats<T>)>,
    ) -> Result<T> {
        let y = match source {
            Source::Dense => conv::conv(self.0, parts[0], w, p)?,
            Source::Concat(_) => conv::conv_of_concat(self.0, parts, w, p)?,
            Source::CostVolume(planes) => {
                cost_volume_conv::conv_of_cost_volume(self.0, (parts[0], parts[1]), planes, w, p)?
            }
        };
        self.epilogue(y, epilogue)
    }

    fn conv(&mut self, x: &T, w: &T, p: ConvParams) -> Result<T> {
        conv::conv(self.0, x, w, p)
    }
    fn conv_transpose(&mut self, x: &T, w: &T, p: ConvParams) -> Result<T> {
        conv_transpose::conv_transpose(self.0, x, w, p)
    }
    fn batch_norm(&mut self, x: &T, stats: Stats<T>, p: BatchNormParams) -> Result<T> {
        batch_norm::batch_norm_inference(self.0, x, &tensors(stats), p)
    }
    fn relu(&mut self, x: &T) -> Result<T> {
        elementwise::relu(self.0, x)
    }
    fn add(&mut self, a: &T, b: &T) -> Result<T> {
        elementwise::add(self.0, a, b)
    }
    fn scale(&mut self, x: &T, factor: f64) -> Result<T> {
        elementwise::scale(self.0, x, factor)
    }
    fn concat(&mut self, parts: &[&T]) -> Result<T> {
        elementwise::concat(self.0, parts)
    }
    fn resize(&mut self, x: &T, size: &[usize]) -> Result<T> {
        resize::resize(self.0, x, size)
    }
    fn cost_volume(&mut self, left: &T, right: &T, planes: usize) -> Result<T> {
        cost_volume::cost_volume(self.0, left, right, planes)
    }
    fn l1_normalize(&mut self, x: &T, axis: usize) -> Result<T> {
        l1_normalize::l1_normalize(self.0, x, axis)
    }
    fn sga(&mut self, cost: &T, guidance: &T) -> Result<T> {
        sga::sga_max(self.0, cost, guidance)
    }
    fn lga(&mut self, x: &T, filters: &T) -> Result<T> {
        lga::lga(self.0, x, filters)
    }
    fn softmin(&mut self, x: &T) -> Result<T> {
        softmin::softmin(self.0, x)
    }
    fn disparity_regression(&mut self, p: &T, window: Option<usize>) -> Result<T> {
        match window {
            None => disparity_regression::disparity_regression(self.0, p),
            Some(k) => disparity_regression::disparity_regression_window(self.0, p, k),
        }
    }
    fn disparity_confidence(&mut self, p: &T, disp: &T, radius: usize) -> Result<T> {
        disparity_confidence::disparity_confidence(self.0, p, disp, radius)
    }
    fn warp(&mut self, x: &T, disp: &T) -> Result<T> {
        warp::warp(self.0, x, disp)
    }
    fn reshape(&mut self, x: &T, shape: &[usize]) -> Result<T> {
        copy_of(self.0, x, shape)
    }

    fn batch_norm_train(&mut self, x: &T, stats: Stats<T>, p: BatchNormParams) -> Result<[T; 3]> {
        let (y, mean, var) = batch_norm::batch_norm_train(self.0, x, &tensors(stats), p)?;
        Ok([y, mean, var])
    }
    fn sga_train(&mut self, cost: &T, guidance: &T) -> Result<[T; 2]> {
        let (y, directions) = sga::sga(self.0, cost, guidance)?;
        Ok([y, directions])
    }
    fn smooth_l1(&mut self, pred: &T, target: &T, max_disp: f64) -> Result<T> {
        smooth_l1::smooth_l1(self.0, pred, target, max_disp)
    }

    fn conv_backward_input(&mut self, x: &[usize], w: &T, gy: &T, p: ConvParams) -> Result<T> {
        conv::conv_backward_input(self.0, x, w, gy, p)
    }
    fn conv_backward_weight(&mut self, x: &T, w: &T, gy: &T, p: ConvParams) -> Result<T> {
        conv::conv_backward_weight(self.0, x, w, gy, p)
    }
    fn conv_transpose_backward_input(&mut self, x: &[usize], w: &T, gy: &T, p: ConvParams) -> Result<T> {
        conv_transpose::conv_transpose_backward_input(self.0, x, w, gy, p)
    }
    fn conv_transpose_backward_weight(&mut self, x: &T, w: &T, gy: &T, p: ConvParams) -> Result<T> {
        conv_transpose::conv_transpose_backward_weight(self.0, x, w, gy, p)
    }
    fn batch_norm_train_backward(&mut self, x: &T, stats: Stats<T>, gy: &T, p: BatchNormParams) -> Result<[T; 3]> {
        let (gx, gg, gb) = batch_norm::batch_norm_train_backward(self.0, x, &tensors(stats), gy, p)?;
        Ok([gx, gg, gb])
    }
    fn relu_backward(&mut self, x: &T, gy: &T) -> Result<T> {
        elementwise::relu_backward(self.0, x, gy)
    }
    fn concat_backward(&mut self, gy: &T, channels: &[usize]) -> Result<Vec<T>> {
        elementwise::concat_backward(self.0, gy, channels)
    }
    fn resize_backward(&mut self, x: &[usize], gy: &T) -> Result<T> {
        resize::resize_backward(self.0, x, gy)
    }
    fn cost_volume_backward(&mut self, features: &[usize], gy: &T) -> Result<[T; 2]> {
        let (l, r) = cost_volume::cost_volume_backward(self.0, features, gy)?;
        Ok([l, r])
    }
    fn l1_normalize_backward(&mut self, x: &T, gy: &T, axis: usize) -> Result<T> {
        l1_normalize::l1_normalize_backward(self.0, x, gy, axis)
    }
    fn sga_backward(&mut self, cost: &T, guidance: &T, directions: &T, gy: &T) -> Result<[T; 2]> {
        let (gc, gg) = sga::sga_backward(self.0, cost, guidance, directions, gy)?;
        Ok([gc, gg])
    }
    fn lga_backward(&mut self, x: &T, filters: &T, gy: &T) -> Result<[T; 2]> {
        let (gx, gf) = lga::lga_backward(self.0, x, filters, gy)?;
        Ok([gx, gf])
    }
    fn softmin_backward(&mut self, p: &T, gy: &T) -> Result<T> {
        softmin::softmin_backward(self.0, p, gy)
    }
    fn warp_backward(&mut self, x: &T, disp: &T, gy: &T) -> Result<[T; 2]> {
        warp::warp_backward(self.0, x, disp, gy).map(Into::into)
    }
    fn disparity_regression_backward(&mut self, p: &[usize], gy: &T) -> Result<T> {
        disparity_regression::disparity_regression_backward(self.0, p, gy)
    }
    fn smooth_l1_backward(&mut self, pred: &T, target: &T, loss: &T, max_disp: f64, weight: f64) -> Result<T> {
        smooth_l1::smooth_l1_backward(self.0, pred, target, loss, max_disp, weight as f32)
    }
}
