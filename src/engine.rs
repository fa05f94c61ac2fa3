//! From a stereo pair to a disparity map: preprocessing, the model's graph for the padded size, the
//! executor of the chosen backend, cropping, and the model's filter of the map if it has one.

use crate::border;
use crate::scale::{restore, scaled_size};
use crate::weighted_median::weighted_median;
use gastereo_core::graph::Graph;
use gastereo_core::{Error, Executor, Result, Tensor};
use gastereo_cpu::CpuExecutor;
use gastereo_gpu::{Gpu, GpuExecutor, GpuOptions};
use gastereo_io::images::RgbImage;
use gastereo_models::preprocess::prepare;
use gastereo_models::weights::{bind, Checkpoint};
use gastereo_models::{ganet, Arch};
use gastereo_ref::executor::RefExecutor;
use std::collections::HashMap;

/// Where the model runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Device {
    /// A real GPU if one opens, else the native CPU backend (also in place of an adapter that
    /// emulates a GPU on the CPU, such as lavapipe).
    Auto,
    /// wgpu, on whatever adapter opens (lavapipe counts).
    Gpu,
    /// The native CPU backend, on all cores (or --threads).
    Cpu,
    /// The CPU reference: plain single-threaded loops, for checking the others.
    Ref,
}

/// The executor for `device`; `threads` for the native CPU backend (0: one per core). Also says
/// why, where `auto` passed over an adapter.
pub fn executor(device: Device, threads: usize) -> Result<(Box<dyn Executor>, Option<String>)> {
    Ok(match device {
        Device::Gpu => (Box::new(GpuExecutor::new(Gpu::new(&GpuOptions::default())?)), None),
        Device::Cpu => (Box::new(CpuExecutor::new(threads)), None),
        Device::Ref => (Box::<RefExecutor>::default(), None),
        Device::Auto => match Gpu::new(&GpuOptions::default()) {
            Ok(gpu) if !gpu.emulated() => (Box::new(GpuExecutor::new(gpu)), None),
            Ok(gpu) => {
                let cpu = CpuExecutor::new(threads);
                let why = format!(
                    "{} emulates a GPU on the CPU, so auto chose this backend; --device gpu runs on it",
                    gpu.name()
                );
                (Box::new(cpu), Some(why))
            }
            Err(_) => (Box::new(CpuExecutor::new(threads)), None),
        },
    })
}

/// A model with its weights on a device, ready for pairs of any size.
pub struct Engine {
    arch: Arch,
    max_disp: usize,
    executor: Box<dyn Executor>,
    graph: Option<((usize, usize), Graph)>,
    /// Pairs are resized by this factor before the model (see [`crate::scale`]).
    scale: f32,
    /// See [`crate::regression`].
    window: Option<usize>,
    /// The radius of the weighted median (see [`crate::weighted_median`]), if any.
    median: Option<usize>,
    /// The length of the left border's fit (see [`crate::border`]) and the largest disparity it
    /// may give, if any.
    border: Option<(usize, f32)>,
}

impl Engine {
    /// Binds `ckpt` strictly to `arch` and puts the weights on `executor`'s device.
    pub fn new(ckpt: &Checkpoint, arch: Arch, max_disp: usize, mut executor: Box<dyn Executor>) -> Result<Engine> {
        let m = arch.multiple();
        let probe = ganet::build(arch, max_disp, 1, m, m)?;
        let weights: HashMap<String, Tensor> = bind(ckpt, &probe, arch)?;
        executor.load(&weights)?;
        Ok(Engine { arch, max_disp, executor, graph: None, scale: 1.0, window: None, median: None, border: None })
    }

    /// Runs pairs at `scale` times their size (the model's `max_disp` applies there); their
    /// disparities come back at their size.
    pub fn with_scale(mut self, scale: f32) -> Engine {
        self.scale = scale;
        self
    }

    /// Regresses the disparity over the `window` planes on either side of the most probable one
    /// (see [`crate::regression`]); `None`, the official regression over all of them.
    pub fn with_regression_window(mut self, window: Option<usize>) -> Engine {
        self.window = window;
        self.graph = None;
        self
    }

    /// Filters each disparity map by the weighted median of this radius, guided by the left image
    /// (see [`crate::weighted_median`]); `None`, no filter.
    pub fn with_weighted_median(mut self, radius: Option<usize>) -> Engine {
        self.median = radius;
        self
    }

    /// Extrapolates each row's left border from the line through its first `fit` matchable
    /// pixels, up to the pair's `max_disp`, before the weighted median (see [`crate::border`]);
    /// `None`, the network's guess.
    pub fn with_border_fit(mut self, fit: Option<usize>, max_disp: usize) -> Engine {
        self.border = fit.map(|n| (n, max_disp as f32));
        self
    }

    /// "llvmpipe (…)", "NVIDIA H100 …", "native CPU (2 threads)" or "CPU reference".
    pub fn device_name(&self) -> String {
        self.executor.name()
    }

    /// Peak memory of the runs so far, in bytes, where the backend knows it.
    pub fn peak_bytes(&self) -> Option<u64> {
        self.executor.peak_bytes()
    }

    /// The disparity of `left` (H × W) against `right`, which must be the same size.
    pub fn infer(&mut self, left: &RgbImage, right: &RgbImage) -> Result<Tensor<f32>> {
        self.run(left, right, None)
    }

    /// [`Engine::infer`], telling `progress` the fraction of the model's work done (0…1) as it goes.
    pub fn infer_with_progress(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        progress: &mut dyn FnMut(f64),
    ) -> Result<Tensor<f32>> {
        self.run(left, right, Some(progress))
    }

    fn run(&mut self, left: &RgbImage, right: &RgbImage, progress: Option<&mut dyn FnMut(f64)>) -> Result<Tensor<f32>> {
        if (left.width, left.height) != (right.width, right.height) {
            return Err(Error::Invalid(format!(
                "left image is {}×{} but right image is {}×{}",
                left.width, left.height, right.width, right.height
            )));
        }
        let (width, height) = scaled_size(left.width, left.height, self.scale);
        let disp = if (width, height) != (left.width, left.height) {
            let disp = self.run_at_size(&left.resized(width, height), &right.resized(width, height), progress)?;
            restore(&disp, left.width, left.height)
        } else {
            self.run_at_size(left, right, progress)?
        };
        let disp = match self.border {
            Some((fit, max_disp)) => border::extrapolate(&disp, fit, max_disp),
            None => disp,
        };
        match self.median {
            Some(radius) => weighted_median(&disp, left, radius),
            None => Ok(disp),
        }
    }

    fn run_at_size(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        progress: Option<&mut dyn FnMut(f64)>,
    ) -> Result<Tensor<f32>> {
        let m = self.arch.multiple();
        let l = prepare(&left.planes, left.height, left.width, m)?;
        let r = prepare(&right.planes, right.height, right.width, m)?;
        let size = (l.tensor.dim(2), l.tensor.dim(3));
        if self.graph.as_ref().map(|(s, _)| *s) != Some(size) {
            self.graph =
                Some((size, ganet::build_with_window(self.arch, self.max_disp, 1, size.0, size.1, self.window)?));
        }
        let graph = &self.graph.as_ref().unwrap().1;
        let inputs = HashMap::from([("left".to_string(), l.tensor.clone()), ("right".to_string(), r.tensor)]);
        let disp = self.executor.run(graph, &inputs, progress)?.remove(0);
        Ok(l.crop(&disp))
    }
}
