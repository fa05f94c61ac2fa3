//! What `infer` and `eval` run: the weights (given, or the built-in model), the engine on the chosen
//! device, and the settings from the flags or the weights' metadata, with one description of them.

use gastereo::default_model;
use gastereo::engine::{executor, Device, Engine};
use gastereo::regression::{self, Window};
use gastereo::scale::Range;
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
    /// Maximum disparity, in pixels of the input; by default the one recorded in the weights (192
    /// for the built-in model), else 192. Raise it for pairs with larger disparities: `infer` warns
    /// when many pixels reach it. Below the model's, the built-in model up-samples the pair (by at
    /// most the factor its metadata records, 1.75) so that its range covers the pair's more
    /// finely: slower, and more accurate.
    #[arg(long)]
    pub max_disp: Option<usize>,
    /// Resize the pair by this factor before the model (the disparity comes back at its size):
    /// above 1 for accuracy, below 1 for speed on large pairs; by default as --max-disp says.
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
    pub range: Range,
    pub arch: Arch,
    /// "the built-in gastereo-…" or the weights' path.
    pub name: String,
    /// "max disparity 192, regression over ±6 planes, …".
    pub settings: String,
    /// Why `auto` passed over an adapter, if it did.
    pub note: Option<String>,
}

impl Setup {
    /// "the built-in … (ganet-1r, max disparity 192, …)".
    pub fn model(&self) -> String {
        format!("{} ({}, {})", self.name, self.arch, self.settings)
    }
}

pub fn setup(args: &ModelArgs) -> Result<Setup> {
    let (ckpt, name) = weights(args.model.as_deref())?;
    let arch = args.arch.or(ckpt.arch).unwrap_or(Arch::GanetDeep);
    let range = Range::plan(&ckpt, arch, args.max_disp, args.scale)?;
    let (executor, note) = executor(args.device, args.threads)?;
    let window = regression::window(&ckpt, args.window)?;
    let median = weighted_median::radius(&ckpt, args.median)?;
    let fit = border::fit(&ckpt, args.border)?;
    let engine = Engine::new(&ckpt, arch, range.planes, executor)?
        .with_scale(range.scale)
        .with_regression_window(window)
        .with_border_fit(fit, range.max_disp)
        .with_weighted_median(median);
    let settings = format!(
        "{}{}{}{}",
        range.describe(),
        regression::describe(window),
        border::describe(fit),
        weighted_median::describe(median)
    );
    Ok(Setup { engine, range, arch, name, settings, note })
}
