//! The suite's graphs: every op of the graph, forward and backward, and every fusion, on seeded
//! inputs with odd sizes.

use crate::Case;
use gastereo_core::graph::{Graph, Value};
use gastereo_core::ops::Op;
use gastereo_core::{BatchNormParams, ConvParams, SeededRng, Tensor};
use gastereo_ref::{l1_normalize, sga};
use std::collections::HashMap;

/// A graph being built, with the tensors fed to its inputs.
struct Build {
    graph: Graph,
    feeds: HashMap<String, Tensor>,
    rng: SeededRng,
}

impl Build {
    fn new(seed: u64) -> Build {
        Build { graph: Graph::default(), feeds: HashMap::new(), rng: SeededRng::new(seed) }
    }

    fn given(&mut self, t: Tensor) -> Value {
        let name = format!("x{}", self.feeds.len());
        let v = self.graph.input(&name, t.shape());
        self.feeds.insert(name, t);
        v
    }

    /// An input of uniform values in `lo..hi`.
    fn input(&mut self, shape: &[usize], lo: f32, hi: f32) -> Value {
        let t = self.rng.uniform(shape, lo, hi);
        self.given(t)
    }

    /// A batch norm's weight, bias, running mean and (positive) running variance for `c` channels.
    fn stats(&mut self, c: usize) -> [Value; 4] {
        [
            self.input(&[c], 0.5, 1.5),
            self.input(&[c], -0.5, 0.5),
            self.input(&[c], -0.5, 0.5),
            self.input(&[c], 0.5, 2.0),
        ]
    }

    /// SGA guidance (N, 20·C, H, W), L1-normalized over each group of 5 as `SGABlock` makes it.
    fn guidance(&mut self, n: usize, c: usize, h: usize, w: usize) -> Tensor {
        let raw = self.rng.uniform(&[n, 4 * c, 5, h, w], -1.0, 1.0);
        l1_normalize::l1_normalize(&raw, 2).expect("a 5D tensor").reshape(&[n, 20 * c, h, w])
    }

    fn shape(&self, v: Value) -> Vec<usize> {
        self.graph.shape(v).to_vec()
    }

    fn done(mut self, name: &str, outputs: &[Value], tolerance: f32) -> Case {
        self.graph.set_outputs(outputs);
        Case { name: name.to_string(), graph: self.graph, feeds: self.feeds, tolerance }
    }
}

const TOL: f32 = 1e-4;
const BN: BatchNormParams = BatchNormParams { eps: 1e-5, momentum: 0.1 };

/// (x, weight, params) of the convolutions checked: 2D stride 1 and 2, 3D.
fn convs() -> [(&'static str, Vec<usize>, Vec<usize>, ConvParams); 3] {
    [
        ("conv2d", vec![2, 3, 5, 7], vec![4, 3, 3, 3], ConvParams::conv2d(1, 1)),
        ("conv2d stride 2", vec![1, 2, 7, 9], vec![3, 2, 3, 3], ConvParams::conv2d(2, 1)),
        ("conv3d", vec![1, 2, 3, 5, 7], vec![3, 2, 3, 3, 3], ConvParams::conv3d(1, 1)),
    ]
}

/// (x, weight, params) of the transposed convolutions checked: 2D and 3D, stride 2.
fn conv_transposes() -> [(&'static str, Vec<usize>, Vec<usize>, ConvParams); 2] {
    [
        ("conv_transpose2d", vec![1, 3, 4, 5], vec![3, 2, 4, 4], ConvParams::conv2d(2, 1)),
        ("conv_transpose3d", vec![1, 2, 2, 3, 4], vec![2, 3, 4, 4, 4], ConvParams::conv3d(2, 1)),
    ]
}

fn forward() -> Vec<Case> {
    let mut cases = Vec::new();
    for (name, x, w, p) in convs() {
        let mut b = Build::new(1);
        let (xv, wv) = (b.input(&x, -1.0, 1.0), b.input(&w, -1.0, 1.0));
        let y = b.graph.conv(xv, wv, p).unwrap();
        cases.push(b.done(name, &[y], TOL));
    }
    for (name, x, w, p) in conv_transposes() {
        let mut b = Build::new(2);
        let (xv, wv) = (b.input(&x, -1.0, 1.0), b.input(&w, -1.0, 1.0));
        let y = b.graph.conv_transpose(xv, wv, p).unwrap();
        cases.push(b.done(name, &[y], TOL));
    }
    let mut b = Build::new(3);
    let x = b.input(&[2, 3, 4, 5], -1.0, 1.0);
    let stats = b.stats(3);
    let y = b.graph.batch_norm(x, stats, BN).unwrap();
    cases.push(b.done("batch_norm", &[y], TOL));

    let mut b = Build::new(4);
    let (x, y) = (b.input(&[2, 3, 5], -1.0, 1.0), b.input(&[2, 3, 5], -1.0, 1.0));
    let (r, s) = (b.graph.relu(x), b.graph.scale(x, 0.7));
    let sum = b.graph.add(x, y).unwrap();
    cases.push(b.done("relu, scale, add", &[r, s, sum], TOL));

    let mut b = Build::new(5);
    let (x, y) = (b.input(&[2, 2, 3, 5], -1.0, 1.0), b.input(&[2, 3, 3, 5], -1.0, 1.0));
    let c = b.graph.concat(&[x, y]).unwrap();
    cases.push(b.done("concat", &[c], TOL));

    for (name, x, size) in
        [("resize 2D", vec![1, 2, 3, 5], vec![5, 9]), ("resize 3D", vec![1, 1, 3, 4, 5], vec![5, 7, 9])]
    {
        let mut b = Build::new(6);
        let xv = b.input(&x, -1.0, 1.0);
        let y = b.graph.resize(xv, &size).unwrap();
        cases.push(b.done(name, &[y], TOL));
    }

    let mut b = Build::new(7);
    let (l, r) = (b.input(&[1, 3, 4, 9], -1.0, 1.0), b.input(&[1, 3, 4, 9], -1.0, 1.0));
    let cv = b.graph.cost_volume(l, r, 5).unwrap();
    cases.push(b.done("cost_volume", &[cv], TOL));

    let mut b = Build::new(8);
    let x = b.input(&[1, 2, 5, 3, 4], -1.0, 1.0);
    let y = b.graph.l1_normalize(x, 2).unwrap();
    cases.push(b.done("l1_normalize", &[y], TOL));

    let mut b = Build::new(9);
    let cost = b.input(&[1, 2, 3, 4, 5], -1.0, 1.0);
    let g = b.guidance(1, 2, 4, 5);
    let g = b.given(g);
    let y = b.graph.sga(cost, g).unwrap();
    let [yt, won] = b.graph.sga_train(cost, g).unwrap();
    cases.push(b.done("sga, sga_train", &[y, yt, won], TOL));

    let mut b = Build::new(10);
    let x = b.input(&[1, 3, 4, 5], -1.0, 1.0);
    let f = b.input(&[1, 75, 4, 5], -0.1, 0.1);
    let y = b.graph.lga(x, f).unwrap();
    cases.push(b.done("lga", &[y], TOL));

    let mut b = Build::new(11);
    let x = b.input(&[1, 5, 3, 4], -2.0, 2.0);
    let p = b.graph.softmin(x).unwrap();
    let all = b.graph.disparity_regression(p, None).unwrap();
    let around = b.graph.disparity_regression(p, Some(1)).unwrap();
    cases.push(b.done("softmin, disparity_regression (all planes, a window)", &[p, all, around], TOL));

    let mut b = Build::new(15);
    let x = b.input(&[2, 7, 3, 5], -2.0, 2.0);
    let p = b.graph.softmin(x).unwrap();
    // Disparities past both ends of the planes too (clamped to them).
    let disp = b.input(&[2, 3, 5], -1.5, 8.5);
    let narrow = b.graph.disparity_confidence(p, disp, 0).unwrap();
    let wide = b.graph.disparity_confidence(p, disp, 2).unwrap();
    cases.push(b.done("disparity_confidence (radius 0 and 2)", &[narrow, wide], TOL));

    // A volume of 16 KB, past the 8 KiB bindings the GPU suite also runs on: split over them.
    let mut b = Build::new(16);
    let x = b.input(&[1, 24, 13, 13], -2.0, 2.0);
    let p = b.graph.softmin(x).unwrap();
    let disp = b.input(&[1, 13, 13], -1.5, 25.5);
    let c = b.graph.disparity_confidence(p, disp, 2).unwrap();
    cases.push(b.done("disparity_confidence of a volume past a binding", &[c], TOL));

    // Disparities from past the left border to negative ones (samples right of the row).
    let mut b = Build::new(17);
    let x = b.input(&[2, 3, 5, 7], -1.0, 1.0);
    let disp = b.input(&[2, 5, 7], -2.5, 9.5);
    let y = b.graph.warp(x, disp).unwrap();
    cases.push(b.done("warp", &[y], TOL));

    // Channels of 9.3 KB, past the 8 KiB bindings: split by rows.
    let mut b = Build::new(18);
    let x = b.input(&[1, 2, 21, 113], -1.0, 1.0);
    let disp = b.input(&[1, 21, 113], -1.5, 40.0);
    let y = b.graph.warp(x, disp).unwrap();
    cases.push(b.done("warp of channels past a binding", &[y], TOL));

    let mut b = Build::new(12);
    let x = b.input(&[2, 3, 4], -1.0, 1.0);
    let fed = b.graph.reshape(x, &[6, 4]).unwrap();
    let made = b.graph.relu(x);
    let taken = b.graph.reshape(made, &[4, 6]).unwrap();
    cases.push(b.done("reshape (of a fed and of a made value)", &[fed, taken], 0.0));

    let mut b = Build::new(13);
    let x = b.input(&[2, 3, 4, 5], -1.0, 1.0);
    let stats = b.stats(3);
    let [y, mean, var] = b.graph.batch_norm_train(x, stats, BN).unwrap();
    cases.push(b.done("batch_norm_train", &[y, mean, var], TOL));

    let mut b = Build::new(14);
    let pred = b.input(&[1, 4, 5], 0.0, 10.0);
    let target = b.input(&[1, 4, 5], -2.0, 12.0);
    let loss = b.graph.smooth_l1(pred, target, 8.0).unwrap();
    cases.push(b.done("smooth_l1", &[loss], TOL));
    cases
}

fn backward() -> Vec<Case> {
    let mut cases = Vec::new();
    for ((name, x, w, p), transposed) in
        convs().into_iter().map(|c| (c, false)).chain(conv_transposes().into_iter().map(|c| (c, true)))
    {
        let mut b = Build::new(20);
        let (xv, wv) = (b.input(&x, -1.0, 1.0), b.input(&w, -1.0, 1.0));
        let y = if transposed { b.graph.conv_transpose(xv, wv, p) } else { b.graph.conv(xv, wv, p) }.unwrap();
        let gy = b.input(&b.shape(y), -1.0, 1.0);
        let (input, weight) = if transposed {
            (Op::ConvTransposeBackwardInput(p), Op::ConvTransposeBackwardWeight(p))
        } else {
            (Op::ConvBackwardInput(p), Op::ConvBackwardWeight(p))
        };
        let gx = b.graph.gradient(input, &[wv, gy], vec![x.clone()])[0];
        let gw = b.graph.gradient(weight, &[xv, wv, gy], vec![w.clone()])[0];
        cases.push(b.done(&format!("{name} backward"), &[gx, gw], TOL));
    }

    let mut b = Build::new(21);
    let x = b.input(&[2, 3, 4, 5], -1.0, 1.0);
    let stats = b.stats(3);
    let gy = b.input(&[2, 3, 4, 5], -1.0, 1.0);
    let g = b.graph.gradient(
        Op::BatchNormTrainBackward(BN),
        &[x, stats[0], stats[1], stats[2], stats[3], gy],
        vec![vec![2, 3, 4, 5], vec![3], vec![3]],
    );
    cases.push(b.done("batch_norm_train backward", &g, TOL));

    let mut b = Build::new(22);
    let x = b.input(&[2, 3, 5], -1.0, 1.0);
    let gy = b.input(&[2, 3, 5], -1.0, 1.0);
    let relu = b.graph.gradient(Op::ReluBackward, &[x, gy], vec![vec![2, 3, 5]]);
    let gc = b.input(&[2, 5, 3, 5], -1.0, 1.0);
    let concat = b.graph.gradient(Op::ConcatBackward, &[gc], vec![vec![2, 2, 3, 5], vec![2, 3, 3, 5]]);
    cases.push(b.done("relu and concat backward", &[relu, concat].concat(), TOL));

    for (name, x, size) in
        [("resize 2D", vec![1, 2, 3, 5], vec![5, 9]), ("resize 3D", vec![1, 1, 3, 4, 5], vec![5, 7, 9])]
    {
        let mut b = Build::new(23);
        let mut y = x[..2].to_vec();
        y.extend(&size);
        let gy = b.input(&y, -1.0, 1.0);
        let g = b.graph.gradient(Op::ResizeBackward, &[gy], vec![x]);
        cases.push(b.done(&format!("{name} backward"), &g, TOL));
    }

    let mut b = Build::new(24);
    let gy = b.input(&[1, 6, 5, 4, 9], -1.0, 1.0);
    let g = b.graph.gradient(Op::CostVolumeBackward, &[gy], vec![vec![1, 3, 4, 9], vec![1, 3, 4, 9]]);
    cases.push(b.done("cost_volume backward", &g, TOL));

    let mut b = Build::new(25);
    let x = b.input(&[1, 2, 5, 3, 4], 0.1, 1.0);
    let gy = b.input(&[1, 2, 5, 3, 4], -1.0, 1.0);
    let g = b.graph.gradient(Op::L1NormalizeBackward(2), &[x, gy], vec![vec![1, 2, 5, 3, 4]]);
    cases.push(b.done("l1_normalize backward", &g, TOL));

    // The winning directions come from the reference, so that both sides differentiate the same
    // recurrence.
    let mut b = Build::new(26);
    let cost_t = b.rng.uniform(&[1, 2, 3, 4, 5], -1.0, 1.0);
    let g_t = b.guidance(1, 2, 4, 5);
    let (_, mask) = sga::sga(&cost_t, &g_t).unwrap();
    let (cost, g) = (b.given(cost_t.clone()), b.given(g_t));
    let won = b.given(Tensor::from_vec(cost_t.shape(), mask.iter().map(|&m| m as f32).collect()));
    let gy = b.input(&[1, 2, 3, 4, 5], -1.0, 1.0);
    let grads = b.graph.gradient(Op::SgaBackward, &[cost, g, won, gy], vec![vec![1, 2, 3, 4, 5], vec![1, 40, 4, 5]]);
    cases.push(b.done("sga backward", &grads, TOL));

    let mut b = Build::new(27);
    let x = b.input(&[1, 3, 4, 5], -1.0, 1.0);
    let f = b.input(&[1, 75, 4, 5], -0.1, 0.1);
    let gy = b.input(&[1, 3, 4, 5], -1.0, 1.0);
    let g = b.graph.gradient(Op::LgaBackward, &[x, f, gy], vec![vec![1, 3, 4, 5], vec![1, 75, 4, 5]]);
    cases.push(b.done("lga backward", &g, TOL));

    let mut b = Build::new(28);
    let x = b.input(&[1, 5, 3, 4], -2.0, 2.0);
    let p = b.graph.softmin(x).unwrap();
    let gy = b.input(&[1, 5, 3, 4], -1.0, 1.0);
    let softmin = b.graph.gradient(Op::SoftminBackward, &[p, gy], vec![vec![1, 5, 3, 4]]);
    let gd = b.input(&[1, 3, 4], -1.0, 1.0);
    let regression = b.graph.gradient(Op::DisparityRegressionBackward, &[gd], vec![vec![1, 5, 3, 4]]);
    cases.push(b.done("softmin and disparity_regression backward", &[softmin, regression].concat(), TOL));

    for (name, x, seed) in [("warp backward", [2, 3, 5, 7], 30), ("warp backward past a binding", [1, 3, 21, 113], 31)]
    {
        let mut b = Build::new(seed);
        let (n, h, w) = (x[0], x[2], x[3]);
        let xs = b.input(&x, -1.0, 1.0);
        let disp = b.input(&[n, h, w], -2.5, w as f32 / 3.0);
        let gy = b.input(&x, -1.0, 1.0);
        let g = b.graph.gradient(Op::WarpBackward, &[xs, disp, gy], vec![x.to_vec(), vec![n, h, w]]);
        cases.push(b.done(name, &g, TOL));
    }

    let mut b = Build::new(29);
    let pred = b.input(&[1, 4, 5], 0.0, 10.0);
    let target = b.input(&[1, 4, 5], -2.0, 12.0);
    let loss = b.graph.smooth_l1(pred, target, 8.0).unwrap();
    let g = b.graph.gradient(
        Op::SmoothL1Backward { max_disp: 8.0, weight: 0.7 },
        &[pred, target, loss],
        vec![vec![1, 4, 5]],
    );
    cases.push(b.done("smooth_l1 backward", &g, TOL));
    cases
}

/// Chains every rewrite of `gastereo_core::fusion` applies to: a backend that computes a fused op
/// its own way is checked against the plain ops here.
fn fused() -> Vec<Case> {
    let mut cases = Vec::new();
    for (relu, name) in [(true, "conv, batch norm, relu"), (false, "conv, batch norm")] {
        let mut b = Build::new(40);
        let (x, w) = (b.input(&[1, 3, 5, 7], -1.0, 1.0), b.input(&[4, 3, 3, 3], -1.0, 1.0));
        let y = b.graph.conv(x, w, ConvParams::conv2d(1, 1)).unwrap();
        let stats = b.stats(4);
        let y = b.graph.batch_norm(y, stats, BN).unwrap();
        let y = if relu { b.graph.relu(y) } else { y };
        cases.push(b.done(name, &[y], TOL));
    }
    // The column method (3×3×3, stride 1, padding 1) and the gathered one (any other kernel).
    let cost_convs = [
        ("conv of a cost volume, batch norm, relu", [3, 3, 3], ConvParams::conv3d(1, 1)),
        (
            "conv 1×3×3 of a cost volume, batch norm, relu",
            [1, 3, 3],
            ConvParams { stride: [1, 1, 1], padding: [0, 1, 1] },
        ),
    ];
    for (name, k, p) in cost_convs {
        let mut b = Build::new(41);
        let (l, r) = (b.input(&[1, 3, 4, 9], -1.0, 1.0), b.input(&[1, 3, 4, 9], -1.0, 1.0));
        let cv = b.graph.cost_volume(l, r, 5).unwrap();
        let w = b.input(&[4, 6, k[0], k[1], k[2]], -1.0, 1.0);
        let y = b.graph.conv(cv, w, p).unwrap();
        let stats = b.stats(4);
        let y = b.graph.batch_norm(y, stats, BN).unwrap();
        let y = b.graph.relu(y);
        cases.push(b.done(name, &[y], TOL));
    }
    let mut b = Build::new(42);
    let (x, y) = (b.input(&[1, 2, 3, 5], -1.0, 1.0), b.input(&[1, 3, 3, 5], -1.0, 1.0));
    let c = b.graph.concat(&[x, y]).unwrap();
    let w = b.input(&[4, 5, 3, 3], -1.0, 1.0);
    let out = b.graph.conv(c, w, ConvParams::conv2d(1, 1)).unwrap();
    cases.push(b.done("conv of a concatenation", &[out], TOL));

    let mut b = Build::new(43);
    let (x, w) = (b.input(&[1, 3, 4, 5], -1.0, 1.0), b.input(&[3, 2, 4, 4], -1.0, 1.0));
    let y = b.graph.conv_transpose(x, w, ConvParams::conv2d(2, 1)).unwrap();
    let stats = b.stats(2);
    let y = b.graph.batch_norm(y, stats, BN).unwrap();
    let y = b.graph.relu(y);
    cases.push(b.done("conv_transpose, batch norm, relu", &[y], TOL));

    let mut b = Build::new(44);
    let cost = b.input(&[1, 2, 3, 4, 5], -1.0, 1.0);
    let g = b.guidance(1, 2, 4, 5);
    let g = b.given(g);
    let y = b.graph.sga(cost, g).unwrap();
    let stats = b.stats(2);
    let y = b.graph.batch_norm(y, stats, BN).unwrap();
    let y = b.graph.relu(y);
    cases.push(b.done("sga, batch norm, relu", &[y], TOL));

    // Operands at their last use: the sum may be written into one of them.
    let mut b = Build::new(45);
    let (x, y) = (b.input(&[2, 3, 5], -1.0, 1.0), b.input(&[2, 3, 5], -1.0, 1.0));
    let (rx, ry) = (b.graph.relu(x), b.graph.scale(y, -1.0));
    let sum = b.graph.add(rx, ry).unwrap();
    let relu = b.graph.relu(sum);
    let (sx, sy) = (b.graph.scale(x, 2.0), b.graph.scale(y, 3.0));
    let plain = b.graph.add(sx, sy).unwrap();
    cases.push(b.done("add, relu (in place); add (in place)", &[relu, plain], TOL));

    for window in [None, Some(1)] {
        let mut b = Build::new(46);
        let x = b.input(&[1, 5, 3, 4], -2.0, 2.0);
        let p = b.graph.softmin(x).unwrap();
        let d = b.graph.disparity_regression(p, window).unwrap();
        let v = b.input(&[1, 1, 3, 4, 5], -2.0, 2.0);
        let up = b.graph.resize(v, &[7, 5, 9]).unwrap();
        let up = b.graph.reshape(up, &[1, 7, 5, 9]).unwrap();
        let q = b.graph.softmin(up).unwrap();
        let e = b.graph.disparity_regression(q, window).unwrap();
        cases.push(b.done(&format!("soft argmin, of an up-sampling too (window {window:?})"), &[d, e], TOL));
    }
    for radius in [0, 2] {
        let mut b = Build::new(47);
        let x = b.input(&[1, 5, 3, 4], -2.0, 2.0);
        let p = b.graph.softmin(x).unwrap();
        let d = b.graph.disparity_regression(p, Some(1)).unwrap();
        // Its own chain, as a model builds it: the fusion needs a softmin only the confidence reads.
        let p = b.graph.softmin(x).unwrap();
        let c = b.graph.disparity_confidence(p, d, radius).unwrap();
        let v = b.input(&[1, 1, 3, 4, 5], -2.0, 2.0);
        let up = b.graph.resize(v, &[7, 5, 9]).unwrap();
        let up = b.graph.reshape(up, &[1, 7, 5, 9]).unwrap();
        let q = b.graph.softmin(up).unwrap();
        let e = b.graph.disparity_regression(q, None).unwrap();
        let up = b.graph.resize(v, &[7, 5, 9]).unwrap();
        let up = b.graph.reshape(up, &[1, 7, 5, 9]).unwrap();
        let q = b.graph.softmin(up).unwrap();
        let f = b.graph.disparity_confidence(q, e, radius).unwrap();
        cases.push(b.done(&format!("soft confidence, of an up-sampling too (radius {radius})"), &[d, c, e, f], TOL));
    }
    cases
}

/// Every case, forward, backward and fused.
pub fn all() -> Vec<Case> {
    [forward(), backward(), fused()].into_iter().flatten().collect()
}
