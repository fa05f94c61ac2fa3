//! The native CPU backend's kernels behind [`Kernels`] (run inside the backend's thread pool),
//! every fused op computed as one: no cost volume, concatenation or probability volume is built.

use crate::batch_norm::{self, BatchNormTensors};
use crate::im2col::{self, Source as Read};
use crate::{conv, conv_transpose, cost_volume, cost_volume_conv, disparity_confidence, disparity_regression};
use crate::{elementwise, l1_normalize};
use crate::{lga, resize, sga, smooth_l1, softmin, warp};
use gastereo_core::fusion::{Epilogue, Source};
use gastereo_core::kernels::{Kernels, Stats};
use gastereo_core::{BatchNormParams, ConvParams, Result, Tensor};

/// The native CPU backend's ops.
pub struct CpuKernels;

fn tensors<'a>([weight, bias, running_mean, running_var]: Stats<'a, Tensor>) -> BatchNormTensors<'a> {
    BatchNormTensors { weight, bias, running_mean, running_var }
}

/// An inference batch norm (and ReLU) as the per-channel `x·scale + shift` a kernel applies as
/// it writes.
fn epilogue_of((e, [g, b, m, v]): (Epilogue, Stats<Tensor>)) -> im2col::Epilogue {
    let (g, b, m, v) = (g.data(), b.data(), m.data(), v.data());
    let scale: Vec<f32> = (0..g.len()).map(|c| g[c] / batch_norm::inference_std(m[c], v[c], e.bn.eps)).collect();
    let shift = (0..g.len()).map(|c| b[c] - m[c] * scale[c]).collect();
    im2col::Epilogue { scale, shift, relu: e.relu }
}

impl Kernels for CpuKernels {
    type Tensor = Tensor;

    fn shape(t: &Tensor) -> &[usize] {
        t.shape()
    }
    fn reshape_owned(&mut self, x: Tensor, shape: &[usize]) -> Tensor {
        x.reshape(shape)
    }
    fn add_into(&mut self, mut a: Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
        elementwise::add_in_place(&mut a, b, relu)?;
        Ok(a)
    }
    fn fused_conv(
        &mut self,
        source: Source,
        parts: &[&Tensor],
        w: &Tensor,
        p: ConvParams,
        epilogue: Option<(Epilogue, Stats<Tensor>)>,
    ) -> Result<Tensor> {
        let epilogue = epilogue.map(epilogue_of);
        let epilogue = epilogue.as_ref();
        match source {
            Source::Dense => conv::conv_with(&Read::Dense(parts[0]), w, p, epilogue),
            Source::Concat(_) => conv::conv_with(&Read::Concat(parts.to_vec()), w, p, epilogue),
            Source::CostVolume(planes) => {
                cost_volume_conv::conv_of_cost_volume(parts[0], parts[1], planes, w, p, epilogue)
            }
        }
    }
    fn fused_conv_transpose(
        &mut self,
        x: &Tensor,
        w: &Tensor,
        p: ConvParams,
        epilogue: (Epilogue, Stats<Tensor>),
    ) -> Result<Tensor> {
        conv_transpose::conv_transpose_with(x, w, p, Some(&epilogue_of(epilogue)))
    }
    fn fused_sga(&mut self, cost: &Tensor, guidance: &Tensor, epilogue: (Epilogue, Stats<Tensor>)) -> Result<Tensor> {
        sga::sga_inference(cost, guidance, Some(&epilogue_of(epilogue)))
    }
    fn add_relu(&mut self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        elementwise::add_relu(a, b)
    }
    /// An up-sampling is done in H and W only, its D axis read plane by plane.
    fn soft_argmin(&mut self, x: &Tensor, resize: Option<&[usize]>, window: Option<usize>) -> Result<Tensor> {
        match resize {
            Some(size) => {
                let (planes, map) = resize::resize_but_depth(x, size)?;
                let [n, _, d, h, w] = *planes.shape() else { unreachable!("one-channel 5D up-sampling") };
                disparity_regression::soft_argmin(&planes.reshape(&[n, d, h, w]), Some(&map), window)
            }
            None => disparity_regression::soft_argmin(x, None, window),
        }
    }
    fn soft_confidence(
        &mut self,
        x: &Tensor,
        disp: &Tensor,
        resize: Option<&[usize]>,
        radius: usize,
    ) -> Result<Tensor> {
        match resize {
            Some(size) => {
                let (planes, map) = resize::resize_but_depth(x, size)?;
                let [n, _, d, h, w] = *planes.shape() else { unreachable!("one-channel 5D up-sampling") };
                disparity_confidence::soft_confidence(&planes.reshape(&[n, d, h, w]), disp, Some(&map), radius)
            }
            None => disparity_confidence::soft_confidence(x, disp, None, radius),
        }
    }

    fn conv(&mut self, x: &Tensor, w: &Tensor, p: ConvParams) -> Result<Tensor> {
        conv::conv(x, w, p)
    }
    fn conv_transpose(&mut self, x: &Tensor, w: &Tensor, p: ConvParams) -> Result<Tensor> {
        conv_transpose::conv_transpose(x, w, p)
    }
    fn batch_norm(&mut self, x: &Tensor, stats: Stats<Tensor>, p: BatchNormParams) -> Result<Tensor> {
        batch_norm::batch_norm_inference(x, &tensors(stats), p)
    }
    fn relu(&mut self, x: &Tensor) -> Result<Tensor> {
        Ok(elementwise::relu(x))
    }
    fn add(&mut self, a: &Tensor, b: &Tensor) -> Result<Tensor> {
        elementwise::add(a, b)
    }
    fn scale(&mut self, x: &Tensor, factor: f64) -> Result<Tensor> {
        Ok(elementwise::scale(x, factor))
    }
    fn concat(&mut self, parts: &[&Tensor]) -> Result<Tensor> {
        elementwise::concat(parts)
    }
    fn resize(&mut self, x: &Tensor, size: &[usize]) -> Result<Tensor> {
        resize::resize(x, size)
    }
    fn cost_volume(&mut self, left: &Tensor, right: &Tensor, planes: usize) -> Result<Tensor> {
        cost_volume::cost_volume(left, right, planes)
    }
    fn l1_normalize(&mut self, x: &Tensor, axis: usize) -> Result<Tensor> {
        l1_normalize::l1_normalize(x, axis)
    }
    fn sga(&mut self, cost: &Tensor, guidance: &Tensor) -> Result<Tensor> {
        sga::sga_inference(cost, guidance, None)
    }
    fn lga(&mut self, x: &Tensor, filters: &Tensor) -> Result<Tensor> {
        lga::lga(x, filters)
    }
    fn softmin(&mut self, x: &Tensor) -> Result<Tensor> {
        softmin::softmin(x)
    }
    fn disparity_regression(&mut self, p: &Tensor, window: Option<usize>) -> Result<Tensor> {
        match window {
            None => disparity_regression::disparity_regression(p),
            Some(k) => disparity_regression::disparity_regression_window(p, k),
        }
    }
    fn disparity_confidence(&mut self, p: &Tensor, disp: &Tensor, radius: usize) -> Result<Tensor> {
        disparity_confidence::disparity_confidence(p, disp, radius)
    }
    fn warp(&mut self, x: &Tensor, disp: &Tensor) -> Result<Tensor> {
        warp::warp(x, disp)
    }
    fn reshape(&mut self, x: &Tensor, shape: &[usize]) -> Result<Tensor> {
        Ok(x.clone().reshape(shape))
    }

    fn batch_norm_train(&mut self, x: &Tensor, stats: Stats<Tensor>, p: BatchNormParams) -> Result<[Tensor; 3]> {
        let (y, mean, var) = batch_norm::batch_norm_train(x, &tensors(stats), p)?;
        Ok([y, mean, var])
    }
    fn sga_train(&mut self, cost: &Tensor, guidance: &Tensor) -> Result<[Tensor; 2]> {
        let (y, mask) = sga::sga(cost, guidance)?;
        let directions = Tensor::from_vec(y.shape(), mask.iter().map(|&m| m as f32).collect());
        Ok([y, directions])
    }
    fn smooth_l1(&mut self, pred: &Tensor, target: &Tensor, max_disp: f64) -> Result<Tensor> {
        let (loss, count) = smooth_l1::smooth_l1(pred, target, max_disp)?;
        Ok(Tensor::from_vec(&[2], vec![loss, count as f32]))
    }

    fn conv_backward_input(&mut self, x: &[usize], w: &Tensor, gy: &Tensor, p: ConvParams) -> Result<Tensor> {
        conv::conv_backward_input(x, w, gy, p)
    }
    fn conv_backward_weight(&mut self, x: &Tensor, w: &Tensor, gy: &Tensor, p: ConvParams) -> Result<Tensor> {
        conv::conv_backward_weight(x, w.shape(), gy, p)
    }
    fn conv_transpose_backward_input(&mut self, x: &[usize], w: &Tensor, gy: &Tensor, p: ConvParams) -> Result<Tensor> {
        conv_transpose::conv_transpose_backward_input(x, w, gy, p)
    }
    fn conv_transpose_backward_weight(&mut self, x: &Tensor, w: &Tensor, gy: &Tensor, p: ConvParams) -> Result<Tensor> {
        conv_transpose::conv_transpose_backward_weight(x, w.shape(), gy, p)
    }
    fn batch_norm_train_backward(
        &mut self,
        x: &Tensor,
        stats: Stats<Tensor>,
        gy: &Tensor,
        p: BatchNormParams,
    ) -> Result<[Tensor; 3]> {
        let (gx, gg, gb) = batch_norm::batch_norm_train_backward(x, &tensors(stats), gy, p)?;
        Ok([gx, gg, gb])
    }
    fn relu_backward(&mut self, x: &Tensor, gy: &Tensor) -> Result<Tensor> {
        elementwise::relu_backward(x, gy)
    }
    fn concat_backward(&mut self, gy: &Tensor, channels: &[usize]) -> Result<Vec<Tensor>> {
        elementwise::concat_backward(gy, channels)
    }
    fn resize_backward(&mut self, x: &[usize], gy: &Tensor) -> Result<Tensor> {
        resize::resize_backward(x, gy)
    }
    fn cost_volume_backward(&mut self, features: &[usize], gy: &Tensor) -> Result<[Tensor; 2]> {
        let (l, r) = cost_volume::cost_volume_backward(features, gy)?;
        Ok([l, r])
    }
    fn l1_normalize_backward(&mut self, x: &Tensor, gy: &Tensor, axis: usize) -> Result<Tensor> {
        l1_normalize::l1_normalize_backward(x, gy, axis)
    }
    fn sga_backward(
        &mut self,
        cost: &Tensor,
        guidance: &Tensor,
        directions: &Tensor,
        gy: &Tensor,
    ) -> Result<[Tensor; 2]> {
        let mask: sga::SgaMask = directions.data().iter().map(|&d| d as u8).collect();
        let (gc, gg) = sga::sga_backward(cost, guidance, &mask, gy)?;
        Ok([gc, gg])
    }
    fn lga_backward(&mut self, x: &Tensor, filters: &Tensor, gy: &Tensor) -> Result<[Tensor; 2]> {
        let (gx, gf) = lga::lga_backward(x, filters, gy)?;
        Ok([gx, gf])
    }
    fn softmin_backward(&mut self, p: &Tensor, gy: &Tensor) -> Result<Tensor> {
        softmin::softmin_backward(p, gy)
    }
    fn warp_backward(&mut self, x: &Tensor, disp: &Tensor, gy: &Tensor) -> Result<[Tensor; 2]> {
        warp::warp_backward(x, disp, gy).map(Into::into)
    }
    fn disparity_regression_backward(&mut self, p: &[usize], gy: &Tensor) -> Result<Tensor> {
        disparity_regression::disparity_regression_backward(p, gy)
    }
    fn smooth_l1_backward(
        &mut self,
        pred: &Tensor,
        target: &Tensor,
        loss: &Tensor,
        max_disp: f64,
        weight: f64,
    ) -> Result<Tensor> {
        smooth_l1::smooth_l1_backward(pred, target, max_disp, weight as f32, loss.data()[1] as usize)
    }
}
