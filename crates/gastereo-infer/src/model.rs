//! A model ready to run: the weights (a file, or the built-in model), the engine on the chosen
//! device, and the settings from [`Options`] or the weights' metadata, with one description of
//! them.

use crate::engine::{executor, Device, Engine, Inferred, Planning};
use crate::regression::{self, Window};
use crate::scale::{self, Range};
use crate::{border, weighted_median};
use gastereo_core::{Error, Executor, Result};
use gastereo_cpu::Precision;
use gastereo_io::images::RgbImage;
use gastereo_models::weights::{load_pth, load_safetensors, Checkpoint};
use gastereo_models::Arch;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What to run and how: the weights, and the settings that override what they record. The
/// default is the built-in model with its own settings on the best device.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Weights (safetensors, or an official .pth); `None`, the built-in model.
    pub model: Option<PathBuf>,
    /// The architecture, if the weights do not record it.
    pub arch: Option<Arch>,
    /// The pair's maximum disparity in its pixels; `None`, found for each pair (weights that
    /// choose their own scale) or the weights' own.
    pub max_disp: Option<usize>,
    /// The factor pairs are resized by before the model; `None`, as the range says.
    pub scale: Option<f32>,
    /// See [`crate::regression`]; `None`, as the weights say.
    pub window: Option<Window>,
    /// See [`crate::weighted_median`] (0: none); `None`, as the weights say.
    pub median: Option<usize>,
    /// The exponent of the confidence that weighs the weighted median's samples (0: unweighted);
    /// `None`, as the weights say.
    pub median_confidence: Option<f32>,
    /// See [`crate::border`] (0: none); `None`, as the weights say.
    pub border: Option<usize>,
    pub device: Device,
    /// Threads of the native CPU backend (0: one per core).
    pub threads: usize,
    /// The native CPU backend's convolutions in f32 or bf16 (see `gastereo_cpu::bf16`).
    pub precision: Precision,
    /// Compute each map's confidence too (see [`crate::confidence`]).
    pub confidence: bool,
}

fn open_weights(path: &Path) -> Result<Checkpoint> {
    if !path.exists() {
        return Err(Error::missing(path));
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some("pth") | Some("pt") | Some("tar") => load_pth(path),
        _ => load_safetensors(path),
    }
}

/// The weights of `model`, else the built-in model; and how a summary names them.
fn weights(model: Option<&Path>) -> Result<(Checkpoint, String)> {
    match model {
        Some(path) => Ok((open_weights(path)?, path.display().to_string())),
        None => builtin(),
    }
}

#[cfg(feature = "builtin")]
fn builtin() -> Result<(Checkpoint, String)> {
    let ckpt = crate::default_model::load()?;
    let name = format!("the built-in {}", ckpt.meta.get("name").map_or("model", String::as_str));
    Ok((ckpt, name))
}

#[cfg(not(feature = "builtin"))]
fn builtin() -> Result<(Checkpoint, String)> {
    Err(Error::Invalid("this build has no built-in model: give the weights".into()))
}

/// A model on its device with its settings: what `infer` and `eval` run.
pub struct Model {
    pub engine: Engine,
    /// The range of every pair, or `None` where each pair's is found by a first pass.
    pub range: Option<Range>,
    /// The model's planes (its maximum disparity at the size it runs at).
    pub planes: usize,
    pub arch: Arch,
    /// "the built-in gastereo-…" or the weights' path.
    pub name: String,
    /// "max disparity 192, regression over ±6 planes, …" ("range found for each pair, …").
    pub settings: String,
    /// ", regression over ±6 planes, …": the settings without the range.
    pub filters: String,
    /// Why `auto` passed over an adapter, if it did.
    pub note: Option<String>,
    /// What the weights record of themselves: name, architecture, training, settings.
    pub metadata: BTreeMap<String, String>,
}

impl Model {
    /// "the built-in … (ganet-1r, max disparity 192, …)" with the range a pair ran at.
    pub fn model(&self, inferred: &Inferred) -> String {
        format!("{} ({}, {}{})", self.name, self.arch, inferred.describe(), self.filters)
    }

    /// The built-in model with its own settings, on the best device (a real GPU, else the native
    /// CPU backend).
    pub fn builtin() -> Result<Model> {
        Model::open(&Options::default())
    }

    /// The largest disparity it covers, in the pair's pixels: the given range, else the model's
    /// planes (a pair whose range is found may run with more).
    pub fn max_disp(&self) -> usize {
        self.range.map_or(self.planes, |r| r.max_disp)
    }

    /// The disparity of `left` against `right` (the same size), with how it was made.
    pub fn infer(&mut self, left: &RgbImage, right: &RgbImage) -> Result<Inferred> {
        self.engine.infer(left, right)
    }

    /// [`Model::infer`] as a future (see [`Engine::infer_async`]).
    pub async fn infer_async(&mut self, left: &RgbImage, right: &RgbImage) -> Result<Inferred> {
        self.engine.infer_async(left, right).await
    }

    /// The model `options` say, loaded onto its device.
    pub fn open(args: &Options) -> Result<Model> {
        let (ckpt, name) = weights(args.model.as_deref())?;
        let (executor, note) = executor(args.device, (args.threads, args.precision), &Default::default())?;
        Model::on(ckpt, name, args, executor, note)
    }

    /// Weights already read (`name` says what errors call them) on `executor`, with the settings
    /// of `options` but its model and device: how a host that opens its own device (a browser)
    /// gets a model. `note` says why the executor was chosen, if that needs saying.
    pub fn on(
        ckpt: Checkpoint,
        name: String,
        args: &Options,
        executor: Box<dyn Executor>,
        note: Option<String>,
    ) -> Result<Model> {
        let arch = args.arch.or(ckpt.arch).unwrap_or(Arch::GanetDeep);
        // Without a hint, each pair's range is found by a first pass, for weights that choose their
        // own scale (the built-in model); the official checkpoints keep the official semantics.
        let own_scale = ckpt.meta.contains_key(scale::MAX_SCALE_KEY);
        let planning = match (args.max_disp, args.scale) {
            (None, None) if own_scale => Planning::Auto { max_scale: scale::max_scale(&ckpt)? },
            _ => Planning::Fixed(Range::plan(&ckpt, arch, args.max_disp, args.scale)?),
        };
        let window = regression::window(&ckpt, args.window)?;
        let median = weighted_median::settings(&ckpt, args.median, args.median_confidence)?;
        let fit = border::fit(&ckpt, args.border)?;
        let planes = scale::model_planes(&ckpt);
        let mut engine = Engine::new(&ckpt, arch, planes, executor)?;
        let (range, range_text) = match planning {
            Planning::Fixed(range) => {
                engine = engine.with_range(range);
                (Some(range), range.describe())
            }
            Planning::Auto { max_scale } => {
                engine = engine.with_auto_range(max_scale);
                (None, "range found for each pair".to_string())
            }
        };
        let engine = engine
            .with_regression_window(window)
            .with_border_fit(fit)
            .with_weighted_median(median)
            .with_confidence(args.confidence);
        let filters =
            format!("{}{}{}", regression::describe(window), border::describe(fit), weighted_median::describe(median));
        let planes = range.map_or(planes, |r| r.planes);
        let settings = format!("{range_text}{filters}");
        Ok(Model { engine, range, planes, arch, name, settings, filters, note, metadata: ckpt.meta })
    }
}
