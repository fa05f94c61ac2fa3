//! `GANet_deep` and `GANet11` exactly as the official `models/GANet_deep.py` and `models/GANet11.py`
//! in eval mode: the graph's parameter names are the state_dict keys (without `module.`). The
//! GA-Net-N family (`ganet_n`) shares their feature net, cost volume and guidance branch.

use crate::builder::{Builder, Kind, Probabilities};
use crate::Arch;
use gastereo_core::graph::{Graph, Value};
use gastereo_core::{Error, Result};
use std::collections::HashMap;

/// The graph of `arch` for a batch of `n` padded images of `height × width` (multiples of
/// `arch.multiple()`) and disparities 0..=`max_disp` (a multiple of `arch.max_disp_multiple()`).
/// Inputs "left" and "right" (N, 3, H, W), output the disparity (N, H, W).
pub fn build(arch: Arch, max_disp: usize, n: usize, height: usize, width: usize) -> Result<Graph> {
    build_with(arch, max_disp, n, height, width, Outputs::default())
}

/// What an inference graph computes besides the official disparity.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Outputs {
    /// The disparity regressed over the `window` planes on either side of the most probable one
    /// (`Op::DisparityRegression`): sharper depth edges than the official regression.
    pub window: Option<usize>,
    /// A second output, the disparity's confidence: the mass of its head's probabilities within
    /// this radius in planes (`Op::DisparityConfidence`).
    pub confidence: Option<usize>,
}

/// [`build`] with `outputs`.
pub fn build_with(
    arch: Arch,
    max_disp: usize,
    n: usize,
    height: usize,
    width: usize,
    outputs: Outputs,
) -> Result<Graph> {
    let mut b = Builder::new(false);
    b.regression_window = outputs.window;
    let heads = assemble(&mut b, arch, max_disp, n, height, width)?;
    let disp = heads.last().expect("a model has a head").0;
    let mut values = vec![disp];
    if let Some(radius) = outputs.confidence {
        values.push(b.confidence(disp, radius)?);
    }
    b.graph.set_outputs(&values);
    Ok(b.graph)
}

/// A forward graph in training mode: batch norms on the batch's statistics and every training head.
pub struct Training {
    /// Its outputs are the heads' disparities.
    pub graph: Graph,
    /// Each head's disparity (N, H, W) and its weight in the loss (the official `train.py`'s), the
    /// inference head last.
    pub heads: Vec<(Value, f64)>,
    /// Each running statistic's name and its value after the batch.
    pub running: Vec<(String, Value)>,
}

/// [`build`] in training mode.
pub fn build_training(arch: Arch, max_disp: usize, n: usize, height: usize, width: usize) -> Result<Training> {
    build_training_with(arch, max_disp, n, height, width, false)
}

/// [`build_training`], with every batch norm on its running statistics if `frozen_batch_norms`
/// (they and the batch norms' weights then take no gradient and no update).
pub fn build_training_with(
    arch: Arch,
    max_disp: usize,
    n: usize,
    height: usize,
    width: usize,
    frozen_batch_norms: bool,
) -> Result<Training> {
    let mut b = Builder::new(true);
    b.frozen_batch_norms = frozen_batch_norms;
    let heads = assemble(&mut b, arch, max_disp, n, height, width)?;
    b.graph.set_outputs(&heads.iter().map(|h| h.0).collect::<Vec<_>>());
    Ok(Training { graph: b.graph, heads, running: b.running })
}

/// Builds the model into `b`; returns its heads (only the inference head unless `b` trains).
fn assemble(
    b: &mut Builder,
    arch: Arch,
    max_disp: usize,
    n: usize,
    height: usize,
    width: usize,
) -> Result<Vec<(Value, f64)>> {
    let m = arch.multiple();
    if !height.is_multiple_of(m) || !width.is_multiple_of(m) || height == 0 || width == 0 {
        return Err(Error::shape("ganet", format!("input {height}×{width} is not a multiple of {m}")));
    }
    if !max_disp.is_multiple_of(arch.max_disp_multiple()) || max_disp == 0 {
        let k = arch.max_disp_multiple();
        return Err(Error::shape("ganet", format!("max disparity {max_disp} is not a multiple of {k} for {arch}")));
    }
    if arch.is_real_time() {
        return crate::ganet1::assemble(b, max_disp, n, height, width, arch);
    }
    let left = b.graph.input("left", &[n, 3, height, width]);
    let right = b.graph.input("right", &[n, 3, height, width]);
    let k3: &[usize] = &[3, 3];

    let g = b.module("conv_start", |b| {
        let g = b.basic_conv("0", left, 16, Kind::Conv2d, k3, 1, 1, true)?;
        b.basic_conv("1", g, 32, Kind::Conv2d, k3, 1, 1, true)
    })?;
    let rem = b.module("feature", |b| feature(b, left))?;
    let x = b.basic_conv("conv_x", rem, 32, Kind::Conv2d, k3, 1, 1, true)?;
    let y = b.module("feature", |b| feature(b, right))?;
    let y = b.basic_conv("conv_y", y, 32, Kind::Conv2d, k3, 1, 1, true)?;
    let cv = b.graph.cost_volume(x, y, max_disp / 3 + 1)?;

    let x1 = b.module("conv_refine", |b| b.conv(rem, 32, Kind::Conv2d, k3, 1, 1))?;
    let x1 = b.graph.resize(x1, &[height, width])?;
    let x1 = b.module("bn_relu", |b| b.module("0", |b| b.batch_norm(x1)))?;
    let x1 = b.graph.relu(x1);
    let gin = b.graph.concat(&[g, x1])?;
    let guid = b.module("guidance", |b| guidance(b, arch, gin))?;
    b.module("cost_agg", |b| match arch {
        Arch::GanetDeep | Arch::Ganet11 => cost_aggregation(b, arch, cv, &guid, max_disp),
        _ => crate::ganet_n::cost_aggregation(b, arch, cv, &guid, max_disp),
    })
}

/// `Feature`: the stacked 2D hourglass, shared by both images, to 1/3 resolution and 32 channels.
fn feature(b: &mut Builder, x: Value) -> Result<Value> {
    let k3: &[usize] = &[3, 3];
    let x = b.module("conv_start", |b| {
        let x = b.basic_conv("0", x, 32, Kind::Conv2d, k3, 1, 1, true)?;
        let x = b.basic_conv("1", x, 32, Kind::Conv2d, &[5, 5], 3, 2, true)?;
        b.basic_conv("2", x, 32, Kind::Conv2d, k3, 1, 1, true)
    })?;
    let mut rem = [x, 0, 0, 0, 0];
    let widths = [32, 48, 64, 96, 128];
    let mut x = x;
    for (i, name) in ["conv1a", "conv2a", "conv3a", "conv4a"].iter().enumerate() {
        x = b.basic_conv(name, x, widths[i + 1], Kind::Conv2d, k3, 2, 1, true)?;
        rem[i + 1] = x;
    }
    for (i, name) in ["deconv4a", "deconv3a", "deconv2a", "deconv1a"].iter().enumerate() {
        let level = 3 - i;
        x = b.conv2x(name, x, rem[level], widths[level], Kind::Deconv2d, true)?;
        rem[level] = x;
    }
    for (i, name) in ["conv1b", "conv2b", "conv3b", "conv4b"].iter().enumerate() {
        x = b.conv2x(name, x, rem[i + 1], widths[i + 1], Kind::Conv2d, true)?;
        if i < 3 {
            rem[i + 1] = x;
        }
    }
    for (i, name) in ["deconv4b", "deconv3b", "deconv2b", "deconv1b"].iter().enumerate() {
        let level = 3 - i;
        x = b.conv2x(name, x, rem[level], widths[level], Kind::Deconv2d, true)?;
    }
    Ok(x)
}

/// The guidance branch's outputs: raw SGA weights per layer and the two LGA filters.
pub(crate) struct Guidance {
    pub sg: HashMap<&'static str, Value>,
    pub lg1: Value,
    pub lg2: Value,
}

/// A guidance convolution and the SGA weight head read from it.
type Head = (&'static str, &'static str);

/// The official guidance branch, with the SGA heads `arch` uses: at 1/3 resolution sg1 and (from
/// `conv2`, `conv3`) sg2, sg3; at 1/6 (the official models only) sg11 to sg14.
fn guidance(b: &mut Builder, arch: Arch, x: Value) -> Result<Guidance> {
    let k3: &[usize] = &[3, 3];
    let (third, sixth): (&[Head], &[Head]) = match arch {
        Arch::GanetDeep => (
            &[("conv2", "sg2"), ("conv3", "sg3")],
            &[("conv11", "sg11"), ("conv12", "sg12"), ("conv13", "sg13"), ("conv14", "sg14")],
        ),
        Arch::Ganet11 => (&[("conv2", "sg2")], &[("conv11", "sg11"), ("conv12", "sg12")]),
        Arch::Ganet2 => (&[], &[]),
        _ => (&[("conv2", "sg2")], &[]),
    };
    let rem = b.basic_conv("conv0", x, 16, Kind::Conv2d, k3, 1, 1, true)?;
    let mut x = b.module("conv1", |b| {
        let x = b.basic_conv("0", rem, 32, Kind::Conv2d, &[5, 5], 3, 2, true)?;
        b.basic_conv("1", x, 32, Kind::Conv2d, k3, 1, 1, true)
    })?;
    let mut sg = HashMap::new();
    let head = |b: &mut Builder, name: &str, x: Value, out: usize| {
        b.module(&format!("weight_{name}"), |b| b.conv(x, out, Kind::Conv2d, k3, 1, 1))
    };
    sg.insert("sg1", head(b, "sg1", x, 640)?);
    for &(conv, name) in third {
        x = b.basic_conv(conv, x, 32, Kind::Conv2d, k3, 1, 1, true)?;
        sg.insert(name, head(b, name, x, 640)?);
    }
    for (k, &(conv, name)) in sixth.iter().enumerate() {
        // The first goes down to 1/6 (`conv11`: stride 2, then a 3×3 conv), the others stay.
        x = match k {
            0 => b.module(conv, |b| {
                let x = b.basic_conv("0", x, 48, Kind::Conv2d, k3, 2, 1, true)?;
                b.basic_conv("1", x, 48, Kind::Conv2d, k3, 1, 1, true)
            })?,
            _ => b.basic_conv(conv, x, 48, Kind::Conv2d, k3, 1, 1, true)?,
        };
        sg.insert(name, head(b, name, x, 960)?);
    }
    let lga_head = |b: &mut Builder, name: &str| {
        b.module(name, |b| {
            let y = b.basic_conv("0", rem, 16, Kind::Conv2d, k3, 1, 1, true)?;
            b.module("1", |b| b.conv(y, 75, Kind::Conv2d, k3, 1, 1))
        })
    };
    let lg1 = lga_head(b, "weight_lg1")?;
    let lg2 = lga_head(b, "weight_lg2")?;
    Ok(Guidance { sg, lg1, lg2 })
}

/// `DispAgg`: one channel, trilinear to full resolution and `max_disp + 1` bins, LGA2, softmin, LGA2,
/// L1 renormalization, regression.
pub(crate) fn disp_agg(
    b: &mut Builder,
    name: &str,
    x: Value,
    lg1: Value,
    lg2: Value,
    max_disp: usize,
) -> Result<Value> {
    let [n, _, _, h, w] = *b.graph.shape(x) else { unreachable!("cost volumes are 5D") };
    let (bins, full_h, full_w) = (max_disp + 1, 3 * h, 3 * w);
    b.module(name, |b| {
        let c = b.module("conv32x1", |b| b.conv(x, 1, Kind::Conv3d, &[3, 3, 3], 1, 1))?;
        let c = b.graph.resize(c, &[bins, full_h, full_w])?;
        let c = b.graph.reshape(c, &[n, bins, full_h, full_w])?;
        let f1 = b.graph.l1_normalize(lg1, 1)?;
        let c = b.graph.lga(c, f1)?;
        let c = b.graph.lga(c, f1)?;
        let p = b.graph.softmin(c)?;
        let f2 = b.graph.l1_normalize(lg2, 1)?;
        let p = b.graph.lga(p, f2)?;
        let p = b.graph.lga(p, f2)?;
        let p = b.graph.l1_normalize(p, 1)?;
        b.probabilities = Some(Probabilities::Made(p));
        b.graph.disparity_regression(p, b.regression_window)
    })
}

/// The official `CostAggregation`; its heads and their loss weights (training heads only when `b`
/// trains).
fn cost_aggregation(
    b: &mut Builder,
    arch: Arch,
    cv: Value,
    g: &Guidance,
    max_disp: usize,
) -> Result<Vec<(Value, f64)>> {
    let deep = arch == Arch::GanetDeep;
    let mut heads = Vec::new();
    let k3: &[usize] = &[3, 3, 3];
    let x = b.basic_conv("conv_start", cv, 32, Kind::Conv3d, k3, 1, 1, false)?;
    let x = b.sga_block("sga1", x, g.sg["sg1"], true)?;
    if b.training() {
        heads.push((b.disp("disp0", x, 3, max_disp)?, if deep { 0.2 } else { 0.4 }));
    }
    let rem0 = x;
    let x = b.basic_conv("conv1a", x, 48, Kind::Conv3d, k3, 2, 1, true)?;
    let x = b.sga_block("sga11", x, g.sg["sg11"], true)?;
    let rem1 = x;
    let x = b.basic_conv("conv2a", x, 64, Kind::Conv3d, k3, 2, 1, true)?;
    let rem2 = x;
    let x = b.conv2x("deconv2a", x, rem1, 48, Kind::Deconv3d, true)?;
    let x = b.sga_block("sga12", x, g.sg["sg12"], true)?;
    let rem1 = x;
    let x = b.conv2x("deconv1a", x, rem0, 32, Kind::Deconv3d, false)?;
    let x = b.sga_block("sga2", x, g.sg["sg2"], true)?;
    if !deep {
        heads.push((disp_agg(b, "disp1", x, g.lg1, g.lg2, max_disp)?, 1.2));
        return Ok(heads);
    }
    if b.training() {
        heads.push((b.disp("disp1", x, 3, max_disp)?, 0.6));
    }
    let rem0 = x;
    let x = b.conv2x("conv1b", x, rem1, 48, Kind::Conv3d, true)?;
    let x = b.sga_block("sga13", x, g.sg["sg13"], true)?;
    let rem1 = x;
    let x = b.conv2x("conv2b", x, rem2, 64, Kind::Conv3d, true)?;
    let x = b.conv2x("deconv2b", x, rem1, 48, Kind::Deconv3d, true)?;
    let x = b.sga_block("sga14", x, g.sg["sg14"], true)?;
    let x = b.conv2x("deconv1b", x, rem0, 32, Kind::Deconv3d, false)?;
    let x = b.sga_block("sga3", x, g.sg["sg3"], true)?;
    heads.push((disp_agg(b, "disp2", x, g.lg1, g.lg2, max_disp)?, 1.0));
    Ok(heads)
}

/// State-dict entries the official models hold but inference does not use.
pub fn unused_at_inference(arch: Arch, key: &str) -> bool {
    let training_heads: &[&str] = match arch {
        Arch::GanetDeep => &["cost_agg.disp0.", "cost_agg.disp1.", "cost_agg.deconv0b."],
        Arch::Ganet11 | Arch::Ganet7 => &["cost_agg.disp0."],
        _ => &[],
    };
    key.ends_with("num_batches_tracked") || training_heads.iter().any(|p| key.starts_with(p))
}
