//! GA-Net-1, the paper's real-time model ("Complexity and Real-time Models"): features and the
//! cost volume at 1/4 resolution, one 3D convolution, one SGA layer, no LGA, trilinear
//! up-sampling, softmin and regression. The paper gives no layer table and no code or weights were
//! released, so this is gastereo's definition, built from the official blocks and names:
//!
//! | module | layers | output (of an H × W input) |
//! |---|---|---|
//! | `feature.conv_start` | 3×3 conv 3→32; 5×5 conv s2 32→32; 3×3 conv s2 32→32; 3×3 conv | 32 × H/4 × W/4 |
//! | `feature.conv1a`, `conv2a` | 3×3 conv s2 32→48, 48→64 | 64 × H/16 |
//! | `feature.deconv2a`, `deconv1a` | `Conv2x` deconvs 64→48, 48→32 with skips | 32 × H/4 |
//! | `conv_x`, `conv_y` | 3×3 conv 32→16 (left, right heads) | 16 × H/4 |
//! | cost volume | concatenation, max_disp/4 + 1 planes | 32 × (D/4+1) × H/4 |
//! | `guidance.conv`, `guidance.weight_sg1` | 3×3 conv 32→32 on the left features; 3×3 conv 32→320 | 320 × H/4 |
//! | `cost_agg.conv_start` | 3×3×3 conv 32→16, BN, no ReLU (the one 3D convolution) | 16 × (D/4+1) × H/4 |
//! | `cost_agg.sga1` | SGA, BN + ReLU, skip, ReLU (`SGABlock(refine=False)`) | 16 × (D/4+1) × H/4 |
//! | `cost_agg.disp1` | 3×3×3 conv 16→1, trilinear to (D+1) × H × W, softmin, regression | H × W |
//!
//! It trains on its one head, `disp1`, with loss weight 1: the network is too shallow for an
//! intermediate head to help.
//!
//! About 0.34 M parameters (the paper: about 0.5 M) and 45 GFLOP at 1000×300 (see `flops`).
//!
//! **`ganet-1r`** adds `refine`, a residual correction of that disparity at full resolution guided
//! by the left image: the 1/4-resolution volume blurs depth edges (foreground spreads a few pixels
//! over the background beside it), and only full-resolution image evidence can put them back.
//!
//! | module | layers | output |
//! |---|---|---|
//! | `refine.conv_image` | 3×3 conv 3→16 of the left image, BN, ReLU | 16 × H × W |
//! | `refine.conv_disp` | 3×3 conv 1→16 of the disparity / max disparity, ReLU | 16 × H × W |
//! | `refine.conv1`, `conv2` | 3×3 conv s2 32→32, 32→32 of both, ReLU | 32 × H/4 |
//! | `refine.deconv2`, `deconv1` | 4×4 deconv s2 32→32, ReLU, + `conv1`; 32→16, ReLU, + `conv_image` | 16 × H × W |
//! | `refine.residual` | 3×3 conv 16→1; added to the disparity, then a ReLU | H × W |
//!
//! Only the image branch has a batch norm: in training a batch norm centres each batch, and the
//! features of a disparity move with each batch's range of disparities, so at inference (running
//! statistics) they would sit where training never saw them. With batch norms throughout, the
//! refined head was worse than the unrefined one on held-out scenes (bad-2 28.5 % against 25.2 %
//! after 500 steps, docs/model-card.md) although better on the training batches.
//!
//! Training weighs the refined head 1 and the unrefined one 0.5. `residual` starts at zero, so a
//! refinement added to trained GA-Net-1 weights (`train --init`) starts as the identity. It adds
//! about 0.04 M parameters and 4 GFLOP at 1000×300 (51 in all).
//!
//! **`ganet-1r2`** adds a second SGA block after the first, `cost_agg.sga2`, with its own guidance
//! `guidance.weight_sg2` (3×3 conv 32→320 of `guidance.conv`): on textureless and dark surfaces one
//! SGA pass carries too little context from the textured pixels around them. Its batch norm's γ
//! starts at 0.01, so that the block added to trained GA-Net-1r weights starts next to the
//! identity (its input is a ReLU's, so the skip and ReLU pass it on) while still passing a
//! gradient. It adds about 0.09 M parameters and 4 GFLOP at 1000×300.
//!
//! **`ganet-1r3`** adds `match` after `refine`: a correction of the refined disparity from the
//! matching evidence at full resolution, which neither the 1/4-resolution cost volume nor `refine`
//! (the left image and the disparity alone) has: sub-pixel precision, depth edges and thin
//! structure live there.
//!
//! | module | layers | output |
//! |---|---|---|
//! | `match.conv_feature` | 3×3 conv 3→16, BN, ReLU, of each view (shared weights) | 16 × H × W, twice |
//! | warp | the right features sampled at `x − d` (`Op::Warp`, d the refined disparity) | 16 × H × W |
//! | | the left features, the warped right ones and their difference | 48 × H × W |
//! | `match.conv1`, `conv2` | 3×3 conv 48→24, 24→24, ReLU | 24 × H × W |
//! | `match.residual` | 3×3 conv 24→1; added to the disparity, then a ReLU | H × W |
//!
//! The difference says whether the views agree at the estimate; with the warped features' slope
//! across the columns (what a 3×3 convolution of them sees) it says by how much to move, as
//! Lucas–Kanade reads it. `residual` starts at zero, so `match` added to trained GA-Net-1r2
//! weights starts as the identity; the disparity it warps by is not a constant of the graph, so
//! the gradient reaches `refine` through the warp too. Training weighs the heads 0.5 (GA-Net-1),
//! 0.7 (`refine`) and 1 (`match`). It adds about 10 k parameters and 10 GFLOP at 1000×300.

use crate::builder::{Builder, Kind};
use crate::Arch;
use gastereo_core::graph::Value;
use gastereo_core::Result;

/// Builds GA-Net-1 or one of its variants into `b`; returns its heads and their loss weights.
pub(crate) fn assemble(
    b: &mut Builder,
    max_disp: usize,
    n: usize,
    height: usize,
    width: usize,
    arch: Arch,
) -> Result<Vec<(Value, f64)>> {
    let second_sga = matches!(arch, Arch::Ganet1Refined2 | Arch::Ganet1Refined3);
    let left = b.graph.input("left", &[n, 3, height, width]);
    let right = b.graph.input("right", &[n, 3, height, width]);
    let k3: &[usize] = &[3, 3];
    let fl = b.module("feature", |b| feature(b, left))?;
    let fr = b.module("feature", |b| feature(b, right))?;
    let x = b.basic_conv("conv_x", fl, 16, Kind::Conv2d, k3, 1, 1, true)?;
    let y = b.basic_conv("conv_y", fr, 16, Kind::Conv2d, k3, 1, 1, true)?;
    let cv = b.graph.cost_volume(x, y, max_disp / 4 + 1)?;
    let (sg1, sg2) = b.module("guidance", |b| {
        let g = b.basic_conv("conv", fl, 32, Kind::Conv2d, k3, 1, 1, true)?;
        let sg1 = b.module("weight_sg1", |b| b.conv(g, 320, Kind::Conv2d, k3, 1, 1))?;
        let sg2 = match second_sga {
            true => Some(b.module("weight_sg2", |b| b.conv(g, 320, Kind::Conv2d, k3, 1, 1))?),
            false => None,
        };
        Ok((sg1, sg2))
    })?;
    let disp = b.module("cost_agg", |b| {
        let x = b.basic_conv("conv_start", cv, 16, Kind::Conv3d, &[3, 3, 3], 1, 1, false)?;
        let mut x = b.sga_block("sga1", x, sg1, false)?;
        if let Some(sg2) = sg2 {
            x = b.sga_block("sga2", x, sg2, false)?;
        }
        b.disp("disp1", x, 4, max_disp)
    })?;
    if arch == Arch::Ganet1 {
        return Ok(vec![(disp, 1.0)]);
    }
    let refined = b.module("refine", |b| refinement(b, left, disp, max_disp))?;
    if arch != Arch::Ganet1Refined3 {
        let mut heads = if b.training() { vec![(disp, 0.5)] } else { Vec::new() };
        heads.push((refined, 1.0));
        return Ok(heads);
    }
    let matched = b.module("match", |b| matching(b, left, right, refined))?;
    let mut heads = if b.training() { vec![(disp, 0.5), (refined, 0.7)] } else { Vec::new() };
    heads.push((matched, 1.0));
    Ok(heads)
}

/// `ganet-1r`'s `refine`: `disp` (N, H, W) plus a correction computed from it and the left image.
fn refinement(b: &mut Builder, left: Value, disp: Value, max_disp: usize) -> Result<Value> {
    let [n, h, w] = *b.graph.shape(disp) else { unreachable!("a disparity is (N, H, W)") };
    let k3: &[usize] = &[3, 3];
    let conv_relu = |b: &mut Builder, name: &str, x: Value, out: usize, kind: Kind, kernel: &[usize], stride: usize| {
        let y = b.module(name, |b| b.conv(x, out, kind, kernel, stride, 1))?;
        Ok::<_, gastereo_core::Error>(b.graph.relu(y))
    };
    let d = b.graph.reshape(disp, &[n, 1, h, w])?;
    let image = b.basic_conv("conv_image", left, 16, Kind::Conv2d, k3, 1, 1, true)?;
    let unit = b.graph.scale(d, 1.0 / max_disp as f64);
    let of_disp = conv_relu(b, "conv_disp", unit, 16, Kind::Conv2d, k3, 1)?;
    let x0 = b.graph.concat(&[image, of_disp])?;
    let x1 = conv_relu(b, "conv1", x0, 32, Kind::Conv2d, k3, 2)?;
    let x2 = conv_relu(b, "conv2", x1, 32, Kind::Conv2d, k3, 2)?;
    let y1 = conv_relu(b, "deconv2", x2, 32, Kind::Deconv2d, &[4, 4], 2)?;
    let y1 = b.graph.add(y1, x1)?;
    let y0 = conv_relu(b, "deconv1", y1, 16, Kind::Deconv2d, &[4, 4], 2)?;
    let y0 = b.graph.add(y0, image)?;
    let correction = b.module("residual", |b| b.conv(y0, 1, Kind::Conv2d, k3, 1, 1))?;
    let refined = b.graph.add(d, correction)?;
    // Non-negative, as the soft argmin's disparity is.
    let refined = b.graph.relu(refined);
    b.graph.reshape(refined, &[n, h, w])
}

/// `ganet-1r3`'s `match`: `disp` (N, H, W) plus a correction from the features of both views, the
/// right ones warped by `disp`.
fn matching(b: &mut Builder, left: Value, right: Value, disp: Value) -> Result<Value> {
    let [n, h, w] = *b.graph.shape(disp) else { unreachable!("a disparity is (N, H, W)") };
    let k3: &[usize] = &[3, 3];
    let fl = b.basic_conv("conv_feature", left, 16, Kind::Conv2d, k3, 1, 1, true)?;
    let fr = b.basic_conv("conv_feature", right, 16, Kind::Conv2d, k3, 1, 1, true)?;
    let warped = b.graph.warp(fr, disp)?;
    let minus = b.graph.scale(warped, -1.0);
    let difference = b.graph.add(fl, minus)?;
    let mut x = b.graph.concat(&[fl, warped, difference])?;
    for name in ["conv1", "conv2"] {
        let y = b.module(name, |b| b.conv(x, 24, Kind::Conv2d, k3, 1, 1))?;
        x = b.graph.relu(y);
    }
    let correction = b.module("residual", |b| b.conv(x, 1, Kind::Conv2d, k3, 1, 1))?;
    let d = b.graph.reshape(disp, &[n, 1, h, w])?;
    let matched = b.graph.add(d, correction)?;
    let matched = b.graph.relu(matched);
    b.graph.reshape(matched, &[n, h, w])
}

fn feature(b: &mut Builder, x: Value) -> Result<Value> {
    let k3: &[usize] = &[3, 3];
    let rem0 = b.module("conv_start", |b| {
        let x = b.basic_conv("0", x, 32, Kind::Conv2d, k3, 1, 1, true)?;
        let x = b.basic_conv("1", x, 32, Kind::Conv2d, &[5, 5], 2, 2, true)?;
        let x = b.basic_conv("2", x, 32, Kind::Conv2d, k3, 2, 1, true)?;
        b.basic_conv("3", x, 32, Kind::Conv2d, k3, 1, 1, true)
    })?;
    let rem1 = b.basic_conv("conv1a", rem0, 48, Kind::Conv2d, k3, 2, 1, true)?;
    let x = b.basic_conv("conv2a", rem1, 64, Kind::Conv2d, k3, 2, 1, true)?;
    let x = b.conv2x("deconv2a", x, rem1, 48, Kind::Deconv2d, true)?;
    b.conv2x("deconv1a", x, rem0, 32, Kind::Deconv2d, true)
}
