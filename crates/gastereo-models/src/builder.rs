//! Graph building with PyTorch module names: the official `BasicConv`, `Conv2x` and friends.

use gastereo_core::graph::{Graph, Value};
use gastereo_core::{BatchNormParams, ConvParams, Error, Result};
use std::collections::HashMap;

/// The convolution of a `BasicConv`.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    Conv2d,
    Conv3d,
    Deconv2d,
    Deconv3d,
}

impl Kind {
    fn is_3d(self) -> bool {
        matches!(self, Kind::Conv3d | Kind::Deconv3d)
    }

    fn params(self, stride: usize, padding: usize) -> ConvParams {
        if self.is_3d() {
            ConvParams::conv3d(stride, padding)
        } else {
            ConvParams::conv2d(stride, padding)
        }
    }
}

/// A graph under construction and the module path its parameters are named by. In training mode
/// batch norms use the batch's statistics and SGA keeps what its backward needs.
pub struct Builder {
    pub graph: Graph,
    path: Vec<String>,
    params: HashMap<String, Value>,
    training: bool,
    /// Training mode with every batch norm on its running statistics, which stay as they are
    /// (fine-tuning on a few images, whose batch statistics are not the model's).
    pub frozen_batch_norms: bool,
    /// Training mode: each running statistic's name and its value after the batch.
    pub running: Vec<(String, Value)>,
    /// The disparity regressions' window (`Op::DisparityRegression`); inference only.
    pub regression_window: Option<usize>,
    /// Where the last disparity head's probabilities come from, for a confidence.
    pub probabilities: Option<Probabilities>,
}

/// A disparity head's probabilities: the softmin of a one-channel cost volume up-sampled to
/// (planes, H, W), rebuilt where wanted so that an executor fuses it (`Fused::SoftConfidence`);
/// or a value of the graph (after GA-Net's LGA).
#[derive(Clone, Debug)]
pub enum Probabilities {
    Upsampled { cost: Value, size: [usize; 3] },
    Made(Value),
}

impl Builder {
    pub fn new(training: bool) -> Builder {
        Builder {
            graph: Graph::default(),
            path: Vec::new(),
            params: HashMap::new(),
            training,
            frozen_batch_norms: false,
            running: Vec::new(),
            regression_window: None,
            probabilities: None,
        }
    }

    pub fn training(&self) -> bool {
        self.training
    }

    /// Runs `f` inside module `name` (nested names join with dots, as in a state_dict).
    pub fn module<R>(&mut self, name: &str, f: impl FnOnce(&mut Builder) -> Result<R>) -> Result<R> {
        self.path.push(name.to_string());
        let r = f(self);
        self.path.pop();
        r
    }

    /// The full name of parameter `name` of the current module.
    fn full_name(&self, name: &str) -> String {
        let mut full = self.path.join(".");
        if !full.is_empty() {
            full.push('.');
        }
        full.push_str(name);
        full
    }

    /// The parameter `name` of the current module; asking twice (the shared feature net) gives the
    /// same value.
    pub fn param(&mut self, name: &str, shape: &[usize]) -> Result<Value> {
        let full = self.full_name(name);
        if let Some(&v) = self.params.get(&full) {
            if self.graph.shape(v) != shape {
                return Err(Error::shape("model", format!("{full} used as {shape:?} and {:?}", self.graph.shape(v))));
            }
            return Ok(v);
        }
        let v = self.graph.param(&full, shape);
        self.params.insert(full, v);
        Ok(v)
    }

    pub fn channels(&self, x: Value) -> usize {
        self.graph.shape(x)[1]
    }

    /// `BatchNorm2d/3d` of the current module: inference (or frozen) with running statistics, or
    /// training with the batch's.
    pub fn batch_norm(&mut self, x: Value) -> Result<Value> {
        let c = self.channels(x);
        let stats = [
            self.param("weight", &[c])?,
            self.param("bias", &[c])?,
            self.param("running_mean", &[c])?,
            self.param("running_var", &[c])?,
        ];
        if !self.training || self.frozen_batch_norms {
            return self.graph.batch_norm(x, stats, BatchNormParams::default());
        }
        let (mean_name, var_name) = (self.full_name("running_mean"), self.full_name("running_var"));
        let mut stats = stats;
        // A module run again in the same pass (GA-Net's feature extractor, once per view): PyTorch
        // updates its running statistics at each call in turn, so this update starts from the last
        // one's (0.81·old + 0.09·left + 0.1·right after both views), and only the last is kept.
        if let Some(k) = self.running.iter().position(|(n, _)| *n == mean_name) {
            let earlier: Vec<(String, Value)> = self.running.drain(k..k + 2).collect();
            debug_assert_eq!(earlier[1].0, var_name);
            (stats[2], stats[3]) = (earlier[0].1, earlier[1].1);
        }
        let [y, mean, var] = self.graph.batch_norm_train(x, stats, BatchNormParams::default())?;
        self.running.push((mean_name, mean));
        self.running.push((var_name, var));
        Ok(y)
    }

    /// SGA of `cost` with normalized `guidance`.
    pub fn sga(&mut self, cost: Value, guidance: Value) -> Result<Value> {
        if self.training {
            Ok(self.graph.sga_train(cost, guidance)?[0])
        } else {
            self.graph.sga(cost, guidance)
        }
    }

    /// A bias-free convolution whose weight is `<current module>.weight`.
    pub fn conv(
        &mut self,
        x: Value,
        out: usize,
        kind: Kind,
        kernel: &[usize],
        stride: usize,
        padding: usize,
    ) -> Result<Value> {
        let c = self.channels(x);
        let mut shape = match kind {
            Kind::Conv2d | Kind::Conv3d => vec![out, c],
            Kind::Deconv2d | Kind::Deconv3d => vec![c, out],
        };
        shape.extend_from_slice(kernel);
        let w = self.param("weight", &shape)?;
        let p = kind.params(stride, padding);
        match kind {
            Kind::Conv2d | Kind::Conv3d => self.graph.conv(x, w, p),
            Kind::Deconv2d | Kind::Deconv3d => self.graph.conv_transpose(x, w, p),
        }
    }

    /// `BasicConv`: conv (module `conv`) → BN (module `bn`) → optional ReLU.
    #[allow(clippy::too_many_arguments)]
    pub fn basic_conv(
        &mut self,
        name: &str,
        x: Value,
        out: usize,
        kind: Kind,
        kernel: &[usize],
        stride: usize,
        padding: usize,
        relu: bool,
    ) -> Result<Value> {
        self.module(name, |b| {
            let y = b.module("conv", |b| b.conv(x, out, kind, kernel, stride, padding))?;
            let y = b.module("bn", |b| b.batch_norm(y))?;
            Ok(if relu { b.graph.relu(y) } else { y })
        })
    }

    /// `Conv2x`: a stride-2 (de)convolution with BN and ReLU, concatenated with the skip tensor
    /// `rem`, then a 3×3 `BasicConv` (whose ReLU `relu` controls).
    pub fn conv2x(&mut self, name: &str, x: Value, rem: Value, out: usize, kind: Kind, relu: bool) -> Result<Value> {
        let kernel: &[usize] = match kind {
            Kind::Conv2d => &[3, 3],
            Kind::Conv3d => &[3, 3, 3],
            Kind::Deconv2d => &[4, 4],
            Kind::Deconv3d => &[3, 4, 4],
        };
        let plain = if kind.is_3d() { Kind::Conv3d } else { Kind::Conv2d };
        let three: &[usize] = if kind.is_3d() { &[3, 3, 3] } else { &[3, 3] };
        self.module(name, |b| {
            let y = b.basic_conv("conv1", x, out, kind, kernel, 2, 1, true)?;
            if b.graph.shape(y) != b.graph.shape(rem) {
                return Err(Error::shape(
                    "model",
                    format!("{name}: {:?} does not meet its skip {:?}", b.graph.shape(y), b.graph.shape(rem)),
                ));
            }
            let cat = b.graph.concat(&[y, rem])?;
            b.basic_conv("conv2", cat, out, plain, three, 1, 1, relu)
        })
    }

    /// `SGABlock`: SGA with the guidance L1-normalized per group of 5, BN + ReLU, with `refine` a
    /// 3D conv + BN (`conv_refine`), then the skip and a ReLU.
    pub fn sga_block(&mut self, name: &str, x: Value, guidance: Value, refine: bool) -> Result<Value> {
        let [n, c, _, h, w] = *self.graph.shape(x) else {
            return Err(Error::shape("model", format!("{name}: SGA needs a 5D volume, got {:?}", self.graph.shape(x))));
        };
        self.module(name, |b| {
            let g = b.graph.reshape(guidance, &[n, 4 * c, 5, h, w])?;
            let g = b.graph.l1_normalize(g, 2)?;
            let g = b.graph.reshape(g, &[n, 20 * c, h, w])?;
            let y = b.sga(x, g)?;
            let y = b.module("bn_relu", |b| b.module("0", |b| b.batch_norm(y)))?;
            let mut y = b.graph.relu(y);
            if refine {
                y = b.basic_conv("conv_refine", y, c, Kind::Conv3d, &[3, 3, 3], 1, 1, false)?;
            }
            let y = b.graph.add(y, x)?;
            Ok(b.graph.relu(y))
        })
    }

    /// `Disp`, the official disparity head: one channel, trilinear to full resolution and
    /// `max_disp + 1` bins, softmin, regression.
    pub fn disp(&mut self, name: &str, x: Value, scale: usize, max_disp: usize) -> Result<Value> {
        let [_, _, _, h, w] = *self.graph.shape(x) else { unreachable!("cost volumes are 5D") };
        self.module(name, |b| {
            let cost = b.module("conv32x1", |b| b.conv(x, 1, Kind::Conv3d, &[3, 3, 3], 1, 1))?;
            let size = [max_disp + 1, scale * h, scale * w];
            b.probabilities = Some(Probabilities::Upsampled { cost, size });
            let p = b.upsampled_softmin(cost, size)?;
            b.graph.disparity_regression(p, b.regression_window)
        })
    }

    /// The softmin over D of one-channel `cost` (N, 1, d, h, w) up-sampled to `size` (D, H, W), as
    /// (N, D, H, W).
    fn upsampled_softmin(&mut self, cost: Value, size: [usize; 3]) -> Result<Value> {
        let n = self.graph.shape(cost)[0];
        let c = self.graph.resize(cost, &size)?;
        let c = self.graph.reshape(c, &[n, size[0], size[1], size[2]])?;
        self.graph.softmin(c)
    }

    /// The confidence (`Op::DisparityConfidence` of this `radius`) of `disp`, the disparity of
    /// the last head or a refinement of it, from that head's probabilities.
    pub fn confidence(&mut self, disp: Value, radius: usize) -> Result<Value> {
        let p = match self.probabilities.clone().expect("a model's head records its probabilities") {
            Probabilities::Upsampled { cost, size } => self.upsampled_softmin(cost, size)?,
            Probabilities::Made(p) => p,
        };
        self.graph.disparity_confidence(p, disp, radius)
    }
}
