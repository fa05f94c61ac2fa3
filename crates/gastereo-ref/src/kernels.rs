//! The reference's kernels behind [`Kernels`], in any precision (f64 for finite differences).

use crate::batch_norm::{self, BatchNormState};
use crate::{conv, conv_transpose, cost_volume, disparity_regression, elementwise, l1_normalize, lga};
use crate::{disparity_confidence, resize, sga, smooth_l1, softmin, warp};
use gastereo_core::kernels::{Kernels, Stats};
use gastereo_core::{BatchNormParams, ConvParams, Real, Result, Tensor};
use std::marker::PhantomData;

/// The CPU reference in precision `T`.
#[derive(Default)]
pub struct RefKernels<T>(PhantomData<T>);

fn state<T: Real>([weight, bias, mean, var]: Stats<Tensor<T>>) -> BatchNormState<T> {
    BatchNormState { weight: weight.clone(), bias: bias.clone(), running_mean: mean.clone(), running_var: var.clone() }
}

/// SGA's winning directions as a tensor of their indices (0..4).
fn directions<T: Real>(like: &Tensor<T>, mask: &sga::SgaMask) -> Tensor<T> {
    Tensor::from_vec(like.shape(), mask.iter().map(|&m| T::of(m as f64)).collect())
}

impl<T: Real> Kernels for RefKernels<T> {
    type Tensor = Tensor<T>;

    fn shape(t: &Tensor<T>) -> &[usize] {
        t.shape()
    }
    fn reshape_owned(&mut self, x: Tensor<T>, shape: &[usize]) -> Tensor<T> {
        x.reshape(shape)
    }

    fn conv(&mut self, x: &Tensor<T>, w: &Tensor<T>, p: ConvParams) -> Result<Tensor<T>> {
        conv::conv(x, w, p)
    }
    fn conv_transpose(&mut self, x: &Tensor<T>, w: &Tensor<T>, p: ConvParams) -> Result<Tensor<T>> {
        conv_transpose::conv_transpose(x, w, p)
    }
    fn batch_norm(&mut self, x: &Tensor<T>, stats: Stats<Tensor<T>>, p: BatchNormParams) -> Result<Tensor<T>> {
        batch_norm::batch_norm_inference(x, &state(stats), p)
    }
    fn relu(&mut self, x: &Tensor<T>) -> Result<Tensor<T>> {
        Ok(elementwise::relu(x))
    }
    fn add(&mut self, a: &Tensor<T>, b: &Tensor<T>) -> Result<Tensor<T>> {
        elementwise::add(a, b)
    }
    fn scale(&mut self, x: &Tensor<T>, factor: f64) -> Result<Tensor<T>> {
        Ok(elementwise::scale(x, factor))
    }
    fn concat(&mut self, parts: &[&Tensor<T>]) -> Result<Tensor<T>> {
        elementwise::concat(parts)
    }
    fn resize(&mut self, x: &Tensor<T>, size: &[usize]) -> Result<Tensor<T>> {
        resize::resize(x, size)
    }
    fn cost_volume(&mut self, left: &Tensor<T>, right: &Tensor<T>, planes: usize) -> Result<Tensor<T>> {
        cost_volume::cost_volume(left, right, planes)
    }
    fn l1_normalize(&mut self, x: &Tensor<T>, axis: usize) -> Result<Tensor<T>> {
        l1_normalize::l1_normalize(x, axis)
    }
    fn sga(&mut self, cost: &Tensor<T>, guidance: &Tensor<T>) -> Result<Tensor<T>> {
        Ok(sga::sga(cost, guidance)?.0)
    }
    fn lga(&mut self, x: &Tensor<T>, filters: &Tensor<T>) -> Result<Tensor<T>> {
        lga::lga(x, filters)
    }
    fn softmin(&mut self, x: &Tensor<T>) -> Result<Tensor<T>> {
        softmin::softmin(x)
    }
    fn disparity_regression(&mut self, p: &Tensor<T>, window: Option<usize>) -> Result<Tensor<T>> {
        match window {
            None => disparity_regression::disparity_regression(p),
            Some(k) => disparity_regression::disparity_regression_window(p, k),
        }
    }
    fn disparity_confidence(&mut self, p: &Tensor<T>, disp: &Tensor<T>, radius: usize) -> Result<Tensor<T>> {
        disparity_confidence::disparity_confidence(p, disp, radius)
    }
    fn warp(&mut self, x: &Tensor<T>, disp: &Tensor<T>) -> Result<Tensor<T>> {
        warp::warp(x, disp)
    }
    fn reshape(&mut self, x: &Tensor<T>, shape: &[usize]) -> Result<Tensor<T>> {
        Ok(x.clone().reshape(shape))
    }

    fn batch_norm_train(
        &mut self,
        x: &Tensor<T>,
        stats: Stats<Tensor<T>>,
        p: BatchNormParams,
    ) -> Result<[Tensor<T>; 3]> {
        let r = batch_norm::batch_norm_train(x, &state(stats), p)?;
        Ok([r.y, r.running_mean, r.running_var])
    }
    fn sga_train(&mut self, cost: &Tensor<T>, guidance: &Tensor<T>) -> Result<[Tensor<T>; 2]> {
        let (y, mask) = sga::sga(cost, guidance)?;
        let won = directions(&y, &mask);
        Ok([y, won])
    }
    fn smooth_l1(&mut self, pred: &Tensor<T>, target: &Tensor<T>, max_disp: f64) -> Result<Tensor<T>> {
        let (loss, count) = smooth_l1::smooth_l1(pred, target, max_disp)?;
        Ok(Tensor::from_vec(&[2], vec![loss, T::of(count as f64)]))
    }

    fn conv_backward_input(&mut self, x: &[usize], w: &Tensor<T>, gy: &Tensor<T>, p: ConvParams) -> Result<Tensor<T>> {
        conv::conv_backward_input(x, w, gy, p)
    }
    fn conv_backward_weight(
        &mut self,
        x: &Tensor<T>,
        w: &Tensor<T>,
        gy: &Tensor<T>,
        p: ConvParams,
    ) -> Result<Tensor<T>> {
        conv::conv_backward_weight(x, w.shape(), gy, p)
    }
    fn conv_transpose_backward_input(
        &mut self,
        x: &[usize],
        w: &Tensor<T>,
        gy: &Tensor<T>,
        p: ConvParams,
    ) -> Result<Tensor<T>> {
        conv_transpose::conv_transpose_backward_input(x, w, gy, p)
    }
    fn conv_transpose_backward_weight(
        &mut self,
        x: &Tensor<T>,
        w: &Tensor<T>,
        gy: &Tensor<T>,
        p: ConvParams,
    ) -> Result<Tensor<T>> {
        conv_transpose::conv_transpose_backward_weight(x, w.shape(), gy, p)
    }
    fn batch_norm_train_backward(
        &mut self,
        x: &Tensor<T>,
        stats: Stats<Tensor<T>>,
        gy: &Tensor<T>,
        p: BatchNormParams,
    ) -> Result<[Tensor<T>; 3]> {
        let st = state(stats);
        let batch = batch_norm::batch_norm_train(x, &st, p)?.stats;
        let (gx, gg, gb) = batch_norm::batch_norm_train_backward(x, &st, &batch, gy, p)?;
        Ok([gx, gg, gb])
    }
    fn relu_backward(&mut self, x: &Tensor<T>, gy: &Tensor<T>) -> Result<Tensor<T>> {
        elementwise::relu_backward(x, gy)
    }
    fn concat_backward(&mut self, gy: &Tensor<T>, channels: &[usize]) -> Result<Vec<Tensor<T>>> {
        elementwise::concat_backward(gy, channels)
    }
    fn resize_backward(&mut self, x: &[usize], gy: &Tensor<T>) -> Result<Tensor<T>> {
        resize::resize_backward(x, gy)
    }
    fn cost_volume_backward(&mut self, features: &[usize], gy: &Tensor<T>) -> Result<[Tensor<T>; 2]> {
        let (l, r) = cost_volume::cost_volume_backward(features, gy)?;
        Ok([l, r])
    }
    fn l1_normalize_backward(&mut self, x: &Tensor<T>, gy: &Tensor<T>, axis: usize) -> Result<Tensor<T>> {
        l1_normalize::l1_normalize_backward(x, gy, axis)
    }
    fn sga_backward(
        &mut self,
        cost: &Tensor<T>,
        guidance: &Tensor<T>,
        directions: &Tensor<T>,
        gy: &Tensor<T>,
    ) -> Result<[Tensor<T>; 2]> {
        let mask: sga::SgaMask = directions.data().iter().map(|d| d.to_u8().expect("a direction 0..4")).collect();
        let (gc, gg) = sga::sga_backward(cost, guidance, &mask, gy)?;
        Ok([gc, gg])
    }
    fn lga_backward(&mut self, x: &Tensor<T>, filters: &Tensor<T>, gy: &Tensor<T>) -> Result<[Tensor<T>; 2]> {
        let (gx, gf) = lga::lga_backward(x, filters, gy)?;
        Ok([gx, gf])
    }
    fn softmin_backward(&mut self, p: &Tensor<T>, gy: &Tensor<T>) -> Result<Tensor<T>> {
        softmin::softmin_backward(p, gy)
    }
    fn warp_backward(&mut self, x: &Tensor<T>, disp: &Tensor<T>, gy: &Tensor<T>) -> Result<[Tensor<T>; 2]> {
        warp::warp_backward(x, disp, gy).map(Into::into)
    }
    fn disparity_regression_backward(&mut self, p: &[usize], gy: &Tensor<T>) -> Result<Tensor<T>> {
        disparity_regression::disparity_regression_backward(p, gy)
    }
    fn smooth_l1_backward(
        &mut self,
        pred: &Tensor<T>,
        target: &Tensor<T>,
        loss: &Tensor<T>,
        max_disp: f64,
        weight: f64,
    ) -> Result<Tensor<T>> {
        let count = loss.data()[1].to_usize().expect("a count");
        smooth_l1::smooth_l1_backward(pred, target, max_disp, T::of(weight), count)
    }
}
