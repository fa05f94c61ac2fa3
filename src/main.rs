//! The `gastereo` command: disparity maps from stereo pairs, adapters, checkpoint conversion.

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
use gastereo::default_model;
use gastereo_models::Arch;
use std::path::PathBuf;
use std::process::ExitCode;

mod adapt;
mod allocator;
mod bench;
mod colorize;
mod convert;
mod curves;
mod depth;
mod devices;
#[cfg(feature = "mpi")]
mod distributed;
mod evaluate;
mod infer;
mod picture;
mod setup;
mod sparsification;
mod training;

#[derive(Parser)]
#[command(name = "gastereo", version, about = "GA-Net stereo matching on any GPU (wgpu) or the CPU")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Computes the disparity of LEFT against RIGHT, or of every pair in a list (--list).
    Infer(Box<infer::InferArgs>),
    /// Lists where models can run: the GPU adapters wgpu finds and the CPU backends.
    Devices,
    /// Trains a model (from scratch, or from --init weights) on a list file or synthetic scenes.
    Train(training::TrainArgs),
    /// Adapts the built-in model (or --model) to your own unlabeled pairs, self-supervised.
    Adapt(Box<adapt::AdaptArgs>),
    /// A model's EPE, bad-1/2/3 and D1 over pairs with ground truth or held-out synthetic scenes.
    Eval(evaluate::EvalArgs),
    /// Writes synthetic stereo scenes: PNG pairs, PFM ground truth, colorized previews, a list file.
    Synth(training::SynthArgs),
    /// Benchmarks every GPU kernel family and whole models on an adapter against its own ceilings.
    Bench(bench::BenchArgs),
    /// Draws a disparity map (EXR, PFM, PNG or NPY) in a colour map, or with --gt its errors.
    Colorize {
        disparity: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        picture: picture::PictureArgs,
        /// Ground truth (0 = unknown): draws the errors instead, in the KITTI devkit's colours,
        /// blue within --threshold pixels and red beyond.
        #[arg(long)]
        gt: Option<PathBuf>,
        #[arg(long, default_value_t = 2.0)]
        threshold: f32,
    },
    /// Converts a PyTorch checkpoint (.pth, zip or legacy format) to safetensors.
    Convert {
        checkpoint: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
        /// Recorded in the metadata, so that `infer` needs no --arch; by default the architecture
        /// whose tensors the checkpoint holds.
        #[arg(long)]
        arch: Option<Arch>,
        #[arg(long, default_value_t = 192)]
        max_disp: usize,
    },
}

/// A private `XDG_RUNTIME_DIR` where there is none (see `gastereo_infer::runtime_dir`).
fn private_runtime_dir() -> Option<PathBuf> {
    let dir = gastereo_infer::runtime_dir::needed()?;
    // Before any thread starts: nothing else reads the environment yet.
    std::env::set_var("XDG_RUNTIME_DIR", &dir);
    Some(dir)
}

fn main() -> ExitCode {
    let model = default_model::name().unwrap_or_else(|e| e.to_string());
    let version = format!("{} (built-in model: {model})", env!("CARGO_PKG_VERSION"));
    let cli = Cli::command().version(version.leak() as &str).get_matches();
    let cli = Cli::from_arg_matches(&cli).unwrap_or_else(|e| e.exit());
    let runtime_dir = private_runtime_dir();
    let result = match cli.command {
        Command::Infer(args) => infer::run(*args),
        Command::Devices => devices::run(),
        Command::Bench(args) => bench::run(args),
        Command::Train(args) => training::run(args),
        Command::Synth(args) => training::synth_cmd(args),
        Command::Eval(args) => evaluate::run(args),
        Command::Adapt(args) => adapt::run(*args),
        Command::Convert { checkpoint, output, arch, max_disp } => convert::run(&checkpoint, &output, arch, max_disp),
        Command::Colorize { disparity, output, picture, gt, threshold } => {
            colorize::run(&disparity, &output, &picture, gt.as_deref(), threshold)
        }
    };
    if let Some(dir) = runtime_dir {
        let _ = std::fs::remove_dir_all(dir);
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
