//! From a stereo pair to a disparity map: preprocessing, the model's graph for the padded size, the
//! executor of the chosen backend, cropping, and the model's filter of the map if it has one.

use crate::auto_range::{self, Found};
use crate::border;
use crate::confidence;
use crate::scale::{restore, restore_values, scaled_size, Range};
use crate::weighted_median::{weighted_median, weighted_median_confident, Median};
use gastereo_core::executor::Progress;
use gastereo_core::graph::Graph;
use gastereo_core::{Error, Executor, Result, Tensor};
use gastereo_cpu::{CpuExecutor, Precision};
use gastereo_gpu::{Gpu, GpuExecutor, GpuOptions};
use gastereo_io::images::RgbImage;
use gastereo_models::ganet::Outputs;
use gastereo_models::preprocess::prepare;
use gastereo_models::weights::{bind, Checkpoint};
use gastereo_models::{ganet, Arch};
use gastereo_ref::executor::RefExecutor;
use std::collections::HashMap;

/// Where the model runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Device {
    /// A real GPU if one opens, else the native CPU backend (also in place of an adapter that
    /// emulates a GPU on the CPU, such as lavapipe).
    #[default]
    Auto,
    /// wgpu, on whatever adapter opens (lavapipe counts).
    Gpu,
    /// The native CPU backend, on all cores (or --threads).
    Cpu,
    /// The CPU reference: plain single-threaded loops, for checking the others.
    Ref,
}

impl Device {
    pub const NAMES: [&str; 4] = ["auto", "gpu", "cpu", "ref"];
}

impl std::str::FromStr for Device {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Device, String> {
        match s {
            "auto" => Ok(Device::Auto),
            "gpu" => Ok(Device::Gpu),
            "cpu" => Ok(Device::Cpu),
            "ref" => Ok(Device::Ref),
            _ => Err(format!("{s:?}: one of {}", Device::NAMES.join(", "))),
        }
    }
}

/// The executor for `device`; `threads` (0: one per core) and the precision of the convolutions
/// for the native CPU backend. Also says why, where `auto` passed over an adapter.
pub fn executor(
    device: Device,
    (threads, precision): (usize, Precision),
    gpu: &GpuOptions,
) -> Result<(Box<dyn Executor>, Option<String>)> {
    let cpu = || Box::new(CpuExecutor::with_precision(threads, precision));
    Ok(match device {
        Device::Gpu => (Box::new(GpuExecutor::new(Gpu::new(gpu)?)), None),
        Device::Cpu => (cpu(), None),
        Device::Ref => (Box::<RefExecutor>::default(), None),
        Device::Auto => match Gpu::new(gpu) {
            Ok(gpu) if !gpu.emulated() => (Box::new(GpuExecutor::new(gpu)), None),
            Ok(gpu) => {
                let why = format!(
                    "{} emulates a GPU on the CPU, so auto chose this backend; --device gpu runs on it",
                    gpu.name()
                );
                (cpu(), Some(why))
            }
            Err(_) => (cpu(), None),
        },
    })
}

/// How each pair's range and scale are set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Planning {
    /// The same for every pair (`--max-disp`, `--scale`); `range.planes` is the model's.
    Fixed(Range),
    /// Found for each pair by a first pass (see [`crate::auto_range`]), up-sampling by at most
    /// `max_scale`.
    Auto { max_scale: f32 },
}

/// A disparity map and how it was made.
#[derive(Clone, Debug)]
pub struct Inferred {
    /// The left view's disparity (H × W), in pixels of the pair.
    pub disparity: Tensor<f32>,
    /// Its confidence (H × W, in [0, 1]) where asked for (see [`crate::confidence`]).
    pub confidence: Option<Tensor<f32>>,
    /// The pair's range and the factor it ran at.
    pub range: Range,
    /// How the range was set.
    pub found: Found,
}

impl Inferred {
    /// "max disparity 112, run at 1.71× (192 there)", or with a range found, what was found.
    pub fn describe(&self) -> String {
        match self.found {
            Found::Given => self.range.describe(),
            found => format!("{}, {}", found.describe(&self.range), self.range.describe_factor()),
        }
    }
}

/// A model with its weights on a device, ready for pairs of any size.
pub struct Engine {
    arch: Arch,
    /// The model's planes.
    planes: usize,
    executor: Box<dyn Executor>,
    /// The graphs of the last two sizes, plane counts and confidences (a pair's first pass and
    /// its second).
    graphs: Vec<(GraphKey, Graph)>,
    planning: Planning,
    /// See [`crate::regression`].
    window: Option<usize>,
    /// The weighted median (see [`crate::weighted_median`]), if any.
    median: Option<Median>,
    /// The length of the left border's fit (see [`crate::border`]), if any.
    border: Option<usize>,
    /// Whether maps come with their confidence.
    confidence: bool,
}

/// A graph's padded height and width, planes, and whether it computes a confidence.
type GraphKey = (usize, usize, usize, bool);

/// A disparity map and its confidence, if asked for.
struct Map {
    disp: Tensor<f32>,
    conf: Option<Tensor<f32>>,
}

impl Engine {
    /// Binds `ckpt` strictly to `arch` and puts the weights on `executor`'s device; every pair runs
    /// at its size with `planes` disparity planes until [`Engine::with_range`] or
    /// [`Engine::with_auto_range`] says otherwise.
    pub fn new(ckpt: &Checkpoint, arch: Arch, planes: usize, mut executor: Box<dyn Executor>) -> Result<Engine> {
        let m = arch.multiple();
        let probe = ganet::build(arch, planes, 1, m, m)?;
        let weights: HashMap<String, Tensor> = bind(ckpt, &probe, arch)?;
        executor.load(&weights)?;
        let planning = Planning::Fixed(Range { max_disp: planes, scale: 1.0, planes });
        Ok(Engine {
            arch,
            planes,
            executor,
            graphs: Vec::new(),
            planning,
            window: None,
            median: None,
            border: None,
            confidence: false,
        })
    }

    /// Runs every pair at `range.scale` times its size with `range.planes` planes; disparities
    /// come back at the pair's size.
    pub fn with_range(mut self, range: Range) -> Engine {
        if range.planes != self.planes {
            self.graphs.clear();
        }
        self.planes = range.planes;
        self.planning = Planning::Fixed(range);
        self
    }

    /// Finds each pair's range by a first pass and runs it at the factor that fits the range into
    /// the model's planes, up-sampled by at most `max_scale` (see [`crate::auto_range`]).
    pub fn with_auto_range(mut self, max_scale: f32) -> Engine {
        self.planning = Planning::Auto { max_scale };
        self
    }

    /// Regresses the disparity over the `window` planes on either side of the most probable one
    /// (see [`crate::regression`]); `None`, the official regression over all of them.
    pub fn with_regression_window(mut self, window: Option<usize>) -> Engine {
        self.window = window;
        self.graphs.clear();
        self
    }

    /// Filters each disparity map by this weighted median, guided by the left image (and weighed
    /// by the confidence, which the engine then computes whether or not maps come with it; see
    /// [`crate::weighted_median`]); `None`, no filter.
    pub fn with_weighted_median(mut self, median: Option<Median>) -> Engine {
        self.median = median;
        self
    }

    /// Extrapolates each row's left border from the line through its first `fit` matchable
    /// pixels, up to the pair's maximum disparity, before the weighted median (see
    /// [`crate::border`]); `None`, the network's guess.
    pub fn with_border_fit(mut self, fit: Option<usize>) -> Engine {
        self.border = fit;
        self
    }

    /// Computes each map's confidence too (see [`crate::confidence`]).
    pub fn with_confidence(mut self, confidence: bool) -> Engine {
        self.set_confidence(confidence);
        self
    }

    /// [`Engine::with_confidence`] for the pairs from now on.
    pub fn set_confidence(&mut self, confidence: bool) {
        self.confidence = confidence;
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
    pub fn infer(&mut self, left: &RgbImage, right: &RgbImage) -> Result<Inferred> {
        pollster::block_on(self.run(left, right, None))
    }

    /// [`Engine::infer`], telling `progress` the fraction of the model's work done (0…1) as it goes.
    pub fn infer_with_progress(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        progress: &mut Progress<'_>,
    ) -> Result<Inferred> {
        pollster::block_on(self.run(left, right, Some(progress)))
    }

    /// [`Engine::infer`] as a future, for a host that must not block while the device works (a
    /// browser: see [`gastereo_core::Executor::run_async`]).
    pub async fn infer_async(&mut self, left: &RgbImage, right: &RgbImage) -> Result<Inferred> {
        self.run(left, right, None).await
    }

    async fn run(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        progress: Option<&mut Progress<'_>>,
    ) -> Result<Inferred> {
        if (left.width, left.height) != (right.width, right.height) {
            return Err(Error::Invalid(format!(
                "left image is {}×{} but right image is {}×{}",
                left.width, left.height, right.width, right.height
            )));
        }
        let mut progress = progress;
        let (mut range, mut found) = match self.planning {
            Planning::Fixed(range) => (range, Found::Given),
            Planning::Auto { max_scale } => {
                // The first pass is about a tenth of the work: it gets that share of the bar.
                let mut first = progress.as_mut().map(|p| move |f: f64| p(0.1 * f));
                let first = first.as_mut().map(|p| p as &mut Progress);
                self.find_range(left, right, max_scale, first).await?
            }
        };
        let mut second = progress.map(|p| {
            let offset = if found == Found::Given { 0.0 } else { 0.1 };
            move |f: f64| p(offset + (1.0 - offset) * f)
        });
        let by_confidence = self.median.and_then(|m| m.by_confidence);
        let confident = self.confidence || by_confidence.is_some();
        let mut map =
            self.run_scaled(left, right, range.scale, range.planes, confident, second.as_mut().map(|p| p as _)).await?;
        // A range found too small clips the nearest surfaces at its ceiling: the pair runs once more
        // with a wider one.
        if let (Planning::Auto { max_scale }, Found::Estimated { percentile, first_scale, .. }) = (self.planning, found)
        {
            if auto_range::clipped(&map.disp, &range) {
                let wider = auto_range::WIDEN * percentile;
                range = auto_range::plan(wider, first_scale, self.planes, max_scale, self.arch.max_disp_multiple());
                found = Found::Estimated { percentile, first_scale, widened: true };
                let progress = second.as_mut().map(|p| p as _);
                map = self.run_scaled(left, right, range.scale, range.planes, confident, progress).await?;
            }
        }
        let Map { disp, conf } = map;
        let (disp, conf) = match self.border {
            Some(fit) => {
                let conf = conf.map(|c| border::unconfident(&disp, &c));
                (border::extrapolate(&disp, fit, range.max_disp as f32), conf)
            }
            None => (disp, conf),
        };
        let (disparity, confidence) = match (self.median, conf) {
            (Some(m), Some(conf)) => {
                let (disp, conf) = weighted_median_confident(&disp, &conf, left, m.radius, m.by_confidence)?;
                (disp, Some(conf))
            }
            (Some(m), None) => (weighted_median(&disp, left, m.radius)?, None),
            (None, conf) => (disp, conf),
        };
        // Computed for the median alone, it is not handed on.
        let confidence = confidence.filter(|_| self.confidence);
        Ok(Inferred { disparity, confidence, range, found })
    }

    /// The range of a pair from first passes at small factors (halved while one may be clipped),
    /// or the model's full range at the pair's size where too little of it is textured.
    async fn find_range(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        max_scale: f32,
        mut progress: Option<&mut Progress<'_>>,
    ) -> Result<(Range, Found)> {
        let trusted = auto_range::trusted_mask(left);
        let mut first_scale = auto_range::first_pass_scale(left.width);
        loop {
            // Each view's pass gets half of the bar's share (a reborrow for that pass alone).
            let mut pass = progress.as_mut().map(|p| move |f: f64| p(0.5 * f));
            let disp = self
                .run_scaled(left, right, first_scale, self.planes, false, pass.as_mut().map(|p| p as &mut Progress))
                .await?
                .disp;
            // The right view's disparity: the mirrored pair's left view is the right view mirrored.
            let (l, r) = (auto_range::mirrored(right), auto_range::mirrored(left));
            let mut pass = progress.as_mut().map(|p| move |f: f64| p(0.5 + 0.5 * f));
            let progress = pass.as_mut().map(|p| p as &mut Progress);
            let of_right = self.run_scaled(&l, &r, first_scale, self.planes, false, progress).await?;
            let of_right = auto_range::mirrored_map(&of_right.disp);
            match auto_range::percentile(&disp, &of_right, &trusted, first_scale) {
                Err(trusted) => {
                    let full = Range { max_disp: self.planes, scale: 1.0, planes: self.planes };
                    return Ok((full, Found::Untrusted { trusted }));
                }
                Ok(p) if auto_range::saturated(p, first_scale, self.planes) && first_scale > 0.05 => first_scale /= 2.0,
                Ok(percentile) => {
                    let range = auto_range::plan(
                        percentile,
                        first_scale,
                        self.planes,
                        max_scale,
                        self.arch.max_disp_multiple(),
                    );
                    return Ok((range, Found::Estimated { percentile, first_scale, widened: false }));
                }
            }
        }
    }

    /// The model's disparity of the pair run at `scale` times its size with `planes` planes (and
    /// its confidence if `confident`), back at its size.
    async fn run_scaled(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        scale: f32,
        planes: usize,
        confident: bool,
        progress: Option<&mut Progress<'_>>,
    ) -> Result<Map> {
        let (width, height) = scaled_size(left.width, left.height, scale);
        if (width, height) == (left.width, left.height) {
            return self.run_at_size(left, right, planes, confident, progress).await;
        }
        let (l, r) = (left.resized(width, height), right.resized(width, height));
        let map = self.run_at_size(&l, &r, planes, confident, progress).await?;
        Ok(Map {
            disp: restore(&map.disp, left.width, left.height),
            conf: map.conf.map(|c| restore_values(&c, left.width, left.height)),
        })
    }

    async fn run_at_size(
        &mut self,
        left: &RgbImage,
        right: &RgbImage,
        planes: usize,
        confident: bool,
        progress: Option<&mut Progress<'_>>,
    ) -> Result<Map> {
        let m = self.arch.multiple();
        let l = prepare(&left.planes, left.height, left.width, m)?;
        let r = prepare(&right.planes, right.height, right.width, m)?;
        let key = (l.tensor.dim(2), l.tensor.dim(3), planes, confident);
        let k = match self.graphs.iter().position(|(s, _)| *s == key) {
            Some(k) => k,
            None => {
                if self.graphs.len() == 2 {
                    self.graphs.remove(0);
                }
                let outputs = Outputs { window: self.window, confidence: confident.then_some(confidence::RADIUS) };
                let graph = ganet::build_with(self.arch, planes, 1, key.0, key.1, outputs)?;
                self.graphs.push((key, graph));
                self.graphs.len() - 1
            }
        };
        let graph = &self.graphs[k].1;
        let inputs = HashMap::from([("left".to_string(), l.tensor.clone()), ("right".to_string(), r.tensor)]);
        let progress = progress.map(|p| p as &mut Progress);
        let mut outputs = self.executor.run_async(graph, &inputs, progress).await?.into_iter();
        let disp = l.crop(&outputs.next().expect("a disparity"));
        Ok(Map { disp, conf: outputs.next().map(|c| confidence::clamped(l.crop(&c))) })
    }
}
