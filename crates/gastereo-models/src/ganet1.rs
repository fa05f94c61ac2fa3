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

use crate::builder::{Builder, Kind};
use gastereo_core::graph::Value;
use gastereo_core::Result;

/// Builds GA-Net-1 into `b`; returns its one head and its loss weight.
pub(crate) fn assemble(
    b: &mut Builder,
    max_disp: usize,
    n: usize,
    height: usize,
    width: usize,
) -> Result<Vec<(Value, f64)>> {
    let left = b.graph.input("left", &[n, 3, height, width]);
    let right = b.graph.input("right", &[n, 3, height, width]);
    let k3: &[usize] = &[3, 3];
    let fl = b.module("feature", |b| feature(b, left))?;
    let fr = b.module("feature", |b| feature(b, right))?;
    let x = b.basic_conv("conv_x", fl, 16, Kind::Conv2d, k3, 1, 1, true)?;
    let y = b.basic_conv("conv_y", fr, 16, Kind::Conv2d, k3, 1, 1, true)?;
    let cv = b.graph.cost_volume(x, y, max_disp / 4 + 1)?;
    let sg = b.module("guidance", |b| {
        let g = b.basic_conv("conv", fl, 32, Kind::Conv2d, k3, 1, 1, true)?;
        b.module("weight_sg1", |b| b.conv(g, 320, Kind::Conv2d, k3, 1, 1))
    })?;
    let disp = b.module("cost_agg", |b| {
        let x = b.basic_conv("conv_start", cv, 16, Kind::Conv3d, &[3, 3, 3], 1, 1, false)?;
        let x = b.sga_block("sga1", x, sg, false)?;
        crate::ganet::disp(b, "disp1", x, 4, max_disp)
    })?;
    Ok(vec![(disp, 1.0)])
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
