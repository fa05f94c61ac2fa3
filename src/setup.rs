//! The flags that choose the model and how it runs, the same for `infer` and `eval`, as the
//! inference library's [`Options`].

use gastereo_core::Result;
use gastereo_cpu::Precision;
use gastereo_infer::engine::Device;
use gastereo_infer::regression::Window;
use gastereo_infer::{Model, Options};
use gastereo_models::Arch;
use std::path::PathBuf;

/// The flags that choose the model and how it runs, the same for `infer` and `eval`.
#[derive(clap::Args)]
pub struct ModelArgs {
    /// Weights (safetensors, or an official .pth: `gastereo convert` makes safetensors of it); by
    /// default the built-in model (GA-Net-1r2 trained by gastereo on synthetic scenes; `gastereo
    /// --version` names it).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Architecture (ganet-deep, ganet11, ganet-1, ganet-1r, ganet-1r2, ganet-1r3, ganet-2, ganet-3
    /// or ganet-7); by default the one recorded in the weights.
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
    /// The weighted median also weighs each neighbour by the network's confidence in it to this
    /// power, so that the pixels it is sure of outvote the others; 0 for unweighted; by default as
    /// the weights' metadata says (0.5 for the built-in model), else 0.
    #[arg(long)]
    pub median_confidence: Option<f32>,
    /// The left border, which the right image never shows, continues the surface beside it: each
    /// row's border takes the line fitted to its first this many matchable pixels; 0 leaves the
    /// network's guess; by default as the weights' metadata says (48 for the built-in model), else 0.
    #[arg(long)]
    pub border: Option<usize>,
    /// auto (a real GPU, else the native CPU backend), gpu, cpu or ref (the CPU reference).
    #[arg(long, default_value = "auto")]
    pub device: Device,
    /// Threads of the native CPU backend (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// The native CPU backend's convolutions: f32, or bf16 (operands rounded to bfloat16, sums in
    /// f32; fast on CPUs with AVX-512 BF16, emulated elsewhere).
    #[arg(long, default_value = "f32")]
    pub precision: Precision,
}

impl ModelArgs {
    /// The model these flags name, loaded onto its device; its maps come with their confidence
    /// if `confidence`.
    pub fn open(&self, confidence: bool) -> Result<Model> {
        Model::open(&Options {
            model: self.model.clone(),
            arch: self.arch,
            max_disp: self.max_disp,
            scale: self.scale,
            window: self.window,
            median: self.median,
            median_confidence: self.median_confidence,
            border: self.border,
            device: self.device,
            threads: self.threads,
            precision: self.precision,
            confidence,
        })
    }
}
