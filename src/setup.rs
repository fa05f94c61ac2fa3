//! What `infer` and `eval` run: the weights (given, or the built-in model), the engine on the chosen
//! device, and the settings from the flags or the weights' metadata, with one description of them.

use gastereo::default_model;
use gastereo::engine::{executor, Device, Engine, Inferred, Planning};
use gastereo::regression::{self, Window};
use gastereo::scale::{self, Range};
use gastereo::{border, weighted_median};
use gastereo_core::{Error, Result};
use gastereo_models::weights::{load_pth, load_safetensors, Checkpoint};
use gastereo_models::Arch;
use std::path::{Path, PathBuf};

/// The flags that choose the model and how it runs, the same for `infer` and `eval`.
#[derive(clap::Args)]
pub struct ModelArgs {
    /// Weights (safetensors, or an official .pth: `gastereo convert` makes safetensors of it); by
    /// default the built-in model (GA-Net-1r trained by gastereo on synthetic scenes; `gastereo
    /// --version` names it).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Architecture (ganet-deep, ganet11, ganet-1 or ganet-1r); by default the one recorded in the
    /// weights.
    #[arg(long)]
    pub arch: Option<Arch>,
    /// Maximum disparity, in pixels of the input. By default the built-in model finds each pair's
    /// range by a first pass at a small size (the summary says what it found) and other weights
    /// take the one they record, else 192. Below the model's 192, the built-in model up-samples the
    /// pair (by at most the factor its metadata records, 1.75) so that its planes cover the pair's
    /// range more finely; with --scale, it is the number of planes, as in the official code.
    #[arg(long)]
    pub max_disp: Option<usize>,
    /// Resize the pair by this factor before the model (the disparity comes back at its size):
    /// above 1 for accuracy, below 1 for speed on large pairs; by default as the pair's range
    /// (found, or --max-disp) says.
    #[arg(long)]
    pub scale: Option<f32>,
    /// The disparity is averaged over the planes this near the most probable one (sharper depth
    /// edges), or over `all` of them as the official GA-Net does; by default as the weights'
    /// metadata says (6 for the built-in model), else all.
    #[arg(long)]
    pub window: Option<Window>,
    /// The radius, in pixels, of a weighted median of the disparity guided by the left image's
    /// colours (cleaner surfaces, sharper depth edges); 0 for none; by default as the weights'
    /// metadata says (6 for the built-in model), else none.
    #[arg(long)]
    pub median: Option<usize>,
    /// The left border, which the right image never shows, continues the surface beside it: each
    /// row's border takes the line fitted to its first this many matchable pixels; 0 leaves the
    /// network's guess; by default as the weights' metadata says (48 for the built-in model), else 0.
    #[arg(long)]
    pub border: Option<usize>,
    #[arg(long, value_enum, default_value = "auto")]
    pub device: Device,
    /// Threads of the native CPU backend (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
}

fn open_weights(path: &Path) -> Result<Checkpoint> {
    if !path.exists() {
        return Err(Error::file(path, "no such file"));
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
        None => {
            let ckpt = default_model::load()?;
            let name = format!("the built-in {}", ckpt.meta.get("name").map_or("model", String::as_str));
            Ok((ckpt, name))
        }
    }
}

pub struct Setup {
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
}

impl Setup {
    /// "the built-in … (ganet-1r, max disparity 192, …)" with the range a pair ran at.
    pub fn model(&self, inferred: &Inferred) -> String {
        format!("{} ({}, {}{})", self.name, self.arch, inferred.describe(), self.filters)
    }
}

pub fn setup(args: &ModelArgs) -> Result<Setup> {
    let (ckpt, name) = weights(args.model.as_deref())?;
    let arch = args.arch.or(ckpt.arch).unwrap_or(Arch::GanetDeep);
    // Without a hint, each pair's range is found by a first pass, for weights that choose their
    // own scale (the built-in model); the official checkpoints keep the official semantics.
    let own_scale = ckpt.meta.contains_key(scale::MAX_SCALE_KEY);
    let planning = match (args.max_disp, args.scale) {
        (None, None) if own_scale => Planning::Auto { max_scale: scale::max_scale(&ckpt)? },
        _ => Planning::Fixed(Range::plan(&ckpt, arch, args.max_disp, args.scale)?),
    };
    let (executor, note) = executor(args.device, args.threads)?;
    let window = regression::window(&ckpt, args.window)?;
    let median = weighted_median::radius(&ckpt, args.median)?;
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
    let engine = engine.with_regression_window(window).with_border_fit(fit).with_weighted_median(median);
    let filters =
        format!("{}{}{}", regression::describe(window), border::describe(fit), weighted_median::describe(median));
    let planes = range.map_or(planes, |r| r.planes);
    Ok(Setup { engine, range, planes, arch, name, settings: format!("{range_text}{filters}"), filters, note })
}
