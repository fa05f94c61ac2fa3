//! From a stereo pair to a disparity map: preprocessing, the model's graph for the padded size, the
//! executor on the chosen device, cropping.

use gastereo_core::graph::Graph;
use gastereo_core::{Error, Result, Tensor};
use gastereo_gpu::{Gpu, GpuOptions, GpuTensor};
use gastereo_io::images::RgbImage;
use gastereo_models::preprocess::prepare;
use gastereo_models::weights::{bind, Checkpoint};
use gastereo_models::{ganet, Arch};
use std::collections::HashMap;

/// Where the model runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Device {
    /// A GPU if one opens (lavapipe counts), else the CPU reference.
    Auto,
    Gpu,
    Cpu,
}

enum Backend {
    Gpu { gpu: Box<Gpu>, weights: HashMap<String, GpuTensor> },
    Cpu { weights: HashMap<String, Tensor<f32>> },
}

/// A model with its weights on a device, ready for pairs of any size.
pub struct Engine {
    arch: Arch,
    max_disp: usize,
    backend: Backend,
    graph: Option<((usize, usize), Graph)>,
}

impl Engine {
    /// Binds `ckpt` strictly to `arch` and puts the weights on `device`.
    pub fn new(ckpt: &Checkpoint, arch: Arch, max_disp: usize, device: Device) -> Result<Engine> {
        let m = arch.multiple();
        let probe = ganet::build(arch, max_disp, 1, m, m)?;
        let weights = bind(ckpt, &probe, arch)?;
        let gpu = match device {
            Device::Cpu => None,
            Device::Gpu => Some(Gpu::new(&GpuOptions::default())?),
            Device::Auto => Gpu::new(&GpuOptions::default()).ok(),
        };
        let backend = match gpu {
            Some(gpu) => {
                let on_device = weights.iter().map(|(k, t)| Ok((k.clone(), gpu.upload(t)?))).collect::<Result<_>>()?;
                Backend::Gpu { gpu: Box::new(gpu), weights: on_device }
            }
            None => Backend::Cpu { weights },
        };
        Ok(Engine { arch, max_disp, backend, graph: None })
    }

    /// "llvmpipe (…)", "NVIDIA H100 …" or "CPU reference".
    pub fn device_name(&self) -> String {
        match &self.backend {
            Backend::Gpu { gpu, .. } => gpu.name().to_string(),
            Backend::Cpu { .. } => "CPU reference".to_string(),
        }
    }

    /// Peak device memory so far, in bytes (GPU only).
    pub fn peak_bytes(&self) -> Option<u64> {
        match &self.backend {
            Backend::Gpu { gpu, .. } => Some(gpu.peak_bytes()),
            Backend::Cpu { .. } => None,
        }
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
        let m = self.arch.multiple();
        let l = prepare(&left.planes, left.height, left.width, m)?;
        let r = prepare(&right.planes, right.height, right.width, m)?;
        let size = (l.tensor.dim(2), l.tensor.dim(3));
        if self.graph.as_ref().map(|(s, _)| *s) != Some(size) {
            self.graph = Some((size, ganet::build(self.arch, self.max_disp, 1, size.0, size.1)?));
        }
        let graph = &self.graph.as_ref().unwrap().1;
        let disp = match &mut self.backend {
            Backend::Gpu { gpu, weights } => {
                let (lt, rt) = (gpu.upload(&l.tensor)?, gpu.upload(&r.tensor)?);
                weights.insert("left".into(), lt);
                weights.insert("right".into(), rt);
                let out = match progress {
                    Some(p) => gastereo_gpu::executor::run_with_progress(gpu, graph, weights, p),
                    None => gastereo_gpu::executor::run(gpu, graph, weights),
                };
                weights.remove("left");
                weights.remove("right");
                gpu.download(&out?[0])?
            }
            Backend::Cpu { weights } => {
                weights.insert("left".into(), l.tensor.clone());
                weights.insert("right".into(), r.tensor);
                let out = gastereo_ref::executor::run_with_progress(graph, weights, progress.unwrap_or(&mut |_| {}));
                weights.remove("left");
                weights.remove("right");
                out?.remove(0)
            }
        };
        Ok(l.crop(&disp))
    }
}
