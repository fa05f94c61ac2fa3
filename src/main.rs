//! The `gastereo` command: disparity maps from stereo pairs, adapters, checkpoint conversion.

use clap::{Parser, Subcommand};
use gastereo::engine::{executor, Device, Engine};
use gastereo_core::{Error, Result};
use gastereo_io::{colormap, disparity, images};
use gastereo_models::weights::{load_pth, load_safetensors, save_safetensors, Checkpoint};
use gastereo_models::Arch;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod curves;
mod evaluate;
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
    Infer(InferArgs),
    /// Lists where models can run: the GPU adapters wgpu finds and the CPU backends.
    Devices,
    /// Trains a model (from scratch, or from --init weights) on a list file or synthetic scenes.
    Train(training::TrainArgs),
    /// A model's EPE, bad-1/2/3 and D1 over pairs with ground truth or held-out synthetic scenes.
    Eval(evaluate::EvalArgs),
    /// Writes synthetic stereo scenes: PNG pairs, PFM ground truth, colorized previews, a list file.
    Synth(training::SynthArgs),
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

#[derive(clap::Args)]
struct InferArgs {
    /// Left (reference) image: PNG or JPEG, 8 or 16 bit, gray, RGB or RGBA; the disparity is its.
    left: Option<PathBuf>,
    /// Right image, the same size as the left.
    right: Option<PathBuf>,
    /// Output file; the format follows the extension: .exr, .pfm, .png (16-bit, d·256) or .npy.
    /// Give -o several times to write several formats from one run.
    #[arg(short, long)]
    output: Vec<PathBuf>,
    /// Also writes a colorized PNG (KITTI colormap).
    #[arg(long)]
    color: Option<PathBuf>,
    /// Weights (safetensors; `gastereo convert` makes them from an official .pth).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Architecture; by default the one recorded in the weights.
    #[arg(long)]
    arch: Option<Arch>,
    /// Maximum disparity; by default the one recorded in the weights, else 192.
    #[arg(long)]
    max_disp: Option<usize>,
    #[arg(long, value_enum, default_value = "auto")]
    device: Device,
    /// Threads of the native CPU backend (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// A file of pairs, one "LEFT RIGHT" per line (relative to the list's folder); outputs go to
    /// --out-dir, named after the left image.
    #[arg(long, requires = "out_dir", conflicts_with_all = ["left", "right", "output"])]
    list: Option<PathBuf>,
    #[arg(long)]
    out_dir: Option<PathBuf>,
    /// Output format in --list mode.
    #[arg(long, default_value = "exr")]
    format: String,
    /// Process only shard I of N (1 ≤ I ≤ N) of the list, to spread one job over N machines.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// In --list mode, skip pairs whose output already exists (to resume an interrupted job).
    #[arg(long)]
    skip_existing: bool,
}

fn parse_shard(s: &str) -> std::result::Result<(usize, usize), String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, e.g. 2/8")?;
    let (i, n): (usize, usize) =
        (i.parse().map_err(|_| "I is not a number")?, n.parse().map_err(|_| "N is not a number")?);
    if n == 0 || i == 0 || i > n {
        return Err(format!("shard {i}/{n}: need 1 ≤ I ≤ N"));
    }
    Ok((i, n))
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

/// The engine, its maximum disparity, and why `auto` passed over an adapter (if it did).
fn engine(args: &InferArgs) -> Result<(Engine, usize, Option<String>)> {
    let model = args.model.as_ref().ok_or_else(|| {
        Error::Invalid(
            "no default model is built in yet: pass --model WEIGHTS.safetensors \
             (`gastereo convert CHECKPOINT.pth` makes one from an official GA-Net checkpoint)"
                .into(),
        )
    })?;
    let ckpt = open_weights(model)?;
    let arch = args.arch.or(ckpt.arch).unwrap_or(Arch::GanetDeep);
    let max_disp = args.max_disp.or(ckpt.max_disp).unwrap_or(192);
    let (executor, note) = executor(args.device, args.threads)?;
    Ok((Engine::new(&ckpt, arch, max_disp, executor)?, max_disp, note))
}

fn infer_one(
    engine: &mut Engine,
    left: &Path,
    right: &Path,
    outputs: &[PathBuf],
    color: Option<&Path>,
    max_disp: usize,
    progress: Option<&mut dyn FnMut(f64)>,
) -> Result<()> {
    for o in outputs {
        disparity::Format::of(o)?;
    }
    let (l, r) = (images::read_rgb(left)?, images::read_rgb(right)?);
    if (l.width, l.height) != (r.width, r.height) {
        return Err(Error::Invalid(format!(
            "{} is {}×{} but {} is {}×{}",
            left.display(),
            l.width,
            l.height,
            right.display(),
            r.width,
            r.height
        )));
    }
    let disp = match progress {
        Some(p) => engine.infer_with_progress(&l, &r, p)?,
        None => engine.infer(&l, &r)?,
    };
    for o in outputs {
        disparity::write(o, &disp)?;
    }
    if let Some(c) = color {
        colormap::write_png(c, &disp, max_disp as f32)?;
    }
    Ok(())
}

fn infer(args: InferArgs) -> Result<()> {
    if let Some(list) = &args.list {
        return infer_list(&args, list);
    }
    let (Some(left), Some(right)) = (&args.left, &args.right) else {
        return Err(Error::Invalid("infer needs LEFT RIGHT -o OUTPUT (or --list PAIRS --out-dir DIR)".into()));
    };
    if args.output.is_empty() {
        return Err(Error::Invalid("infer needs -o OUTPUT (.exr, .pfm, .png or .npy)".into()));
    }
    // Bad arguments fail before the weights load.
    for o in &args.output {
        disparity::Format::of(o)?;
    }
    for p in [left, right] {
        if !p.exists() {
            return Err(Error::file(p, "no such file"));
        }
    }
    let (mut engine, max_disp, note) = engine(&args)?;
    let started = std::time::Instant::now();
    // A percent bar over the model's FLOPs, on a terminal only (large pairs take minutes on lavapipe
    // and hours on the CPU reference).
    let bar = indicatif::ProgressBar::new(1000).with_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{bar:40}} {{percent:>3}}% on {}, {{elapsed}} elapsed, about {{left}} left",
            engine.device_name()
        ))
        .expect("valid template")
        .with_key("left", time_left),
    );
    let mut advance = |done: f64| bar.set_position((done * 1000.0) as u64);
    let progress: Option<&mut dyn FnMut(f64)> = if bar.is_hidden() { None } else { Some(&mut advance) };
    infer_one(&mut engine, left, right, &args.output, args.color.as_deref(), max_disp, progress)?;
    bar.finish_and_clear();
    let written: Vec<String> = args.output.iter().map(|o| o.display().to_string()).collect();
    let peak = engine.peak_bytes().map(|b| format!(", peak memory {:.2} GiB", b as f64 / (1u64 << 30) as f64));
    eprintln!(
        "{} written in {:.2} s on {}{}{}",
        written.join(", "),
        started.elapsed().as_secs_f64(),
        engine.device_name(),
        peak.unwrap_or_default(),
        note.map(|n| format!(" ({n})")).unwrap_or_default()
    );
    Ok(())
}

/// Time left at the whole run's average rate. Kernels differ several-fold in FLOP/s, so the
/// recent rate that indicatif's `{eta}` uses swings (12 to 53 min within minutes on an 84-min run).
fn time_left(state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write) {
    let done = state.fraction() as f64;
    if done > 0.0 {
        let left = state.elapsed().mul_f64((1.0 - done) / done);
        let _ = write!(w, "{:#}", indicatif::HumanDuration(left));
    } else {
        let _ = write!(w, "?");
    }
}

fn infer_list(args: &InferArgs, list: &Path) -> Result<()> {
    let text = std::fs::read_to_string(list).map_err(|e| Error::file(list, e))?;
    let base = list.parent().unwrap_or(Path::new("."));
    let mut pairs = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        match fields.as_slice() {
            [] => continue,
            [l, r] => pairs.push((base.join(l), base.join(r))),
            _ => return Err(Error::file(list, format!("line {}: expected \"LEFT RIGHT\", got {line:?}", n + 1))),
        }
    }
    let (i, n) = args.shard.unwrap_or((1, 1));
    let mine: Vec<_> = pairs.into_iter().enumerate().filter(|(k, _)| k % n == i - 1).map(|(_, p)| p).collect();
    let out_dir = args.out_dir.as_ref().expect("clap requires it");
    std::fs::create_dir_all(out_dir).map_err(|e| Error::file(out_dir, e))?;
    let outputs: Vec<PathBuf> = mine
        .iter()
        .map(|(l, _)| out_dir.join(format!("{}.{}", l.file_stem().unwrap_or_default().to_string_lossy(), args.format)))
        .collect();
    if let Some(first) = outputs.first() {
        disparity::Format::of(first)?;
    }
    let (mut engine, max_disp, _) = engine(args)?;
    let bar = indicatif::ProgressBar::new(mine.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} pairs, {elapsed} elapsed, about {eta} left  {msg}",
        )
        .expect("valid template"),
    );
    let mut failed = Vec::new();
    for ((l, r), out) in mine.iter().zip(&outputs) {
        bar.set_message(l.file_name().unwrap_or_default().to_string_lossy().into_owned());
        if !(args.skip_existing && out.exists()) {
            if let Err(e) = infer_one(&mut engine, l, r, std::slice::from_ref(out), None, max_disp, None) {
                bar.println(format!("error: {e}"));
                failed.push(e);
            }
        }
        bar.inc(1);
    }
    bar.finish_with_message("done");
    match failed.len() {
        0 => Ok(()),
        k => Err(Error::Invalid(format!("{k} of {} pairs failed (see above); the others were written", mine.len()))),
    }
}

fn devices() -> Result<()> {
    let found = gastereo_gpu::adapters();
    if found.is_empty() {
        println!("no GPU adapter (on Linux without a GPU, mesa-vulkan-drivers adds lavapipe)");
    }
    for a in found {
        println!(
            "--device gpu   {}  ({:?}, {:?}, driver {} {})",
            a.name, a.device_type, a.backend, a.driver, a.driver_info
        );
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("--device cpu   native CPU backend, {threads} threads (--threads N for fewer)");
    println!("--device ref   CPU reference, 1 thread (for checking the others; slow)");
    Ok(())
}

/// Mesa prints "error: XDG_RUNTIME_DIR is invalid or not set" for every Vulkan instance made
/// without one (a server shell, a container): give the process a private one, removed at exit.
fn private_runtime_dir() -> Option<PathBuf> {
    let valid = std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| Path::new(&d).is_dir());
    if !valid {
        let dir = std::env::temp_dir().join(format!("gastereo-runtime-{}", std::process::id()));
        if std::fs::create_dir_all(&dir).is_ok() {
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            }
            // Before any thread starts: nothing else reads the environment yet.
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
            return Some(dir);
        }
    }
    None
}

fn convert(checkpoint: &Path, output: &Path, arch: Option<Arch>, max_disp: usize) -> Result<()> {
    let mut ckpt = load_pth(checkpoint)?;
    // Check now that the weights fit the architecture, not at the first `infer`.
    let fits = |arch: Arch| -> Result<()> {
        let probe = gastereo_models::ganet::build(arch, max_disp, 1, arch.multiple(), arch.multiple())?;
        gastereo_models::weights::bind(&ckpt, &probe, arch).map(|_| ())
    };
    let arch = match arch {
        Some(arch) => fits(arch).map(|_| arch)?,
        None => {
            let mut misfits = Vec::new();
            let found = Arch::ALL.into_iter().find(|&a| match fits(a) {
                Ok(()) => true,
                Err(Error::Weights { detail, .. }) => {
                    misfits.push(detail);
                    false
                }
                Err(e) => {
                    misfits.push(e.to_string());
                    false
                }
            });
            found.ok_or_else(|| Error::weights(checkpoint, format!("fits no architecture: {}", misfits.join("; "))))?
        }
    };
    ckpt.arch = Some(arch);
    ckpt.max_disp = Some(max_disp);
    gastereo_io::disparity::atomically(output, |tmp| save_safetensors(tmp, &ckpt))?;
    eprintln!("{} tensors for {arch} written to {}", ckpt.tensors.len(), output.display());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let runtime_dir = private_runtime_dir();
    let result = match cli.command {
        Command::Infer(args) => infer(args),
        Command::Devices => devices(),
        Command::Train(args) => training::run(args),
        Command::Synth(args) => training::synth_cmd(args),
        Command::Eval(args) => evaluate::run(args),
        Command::Convert { checkpoint, output, arch, max_disp } => convert(&checkpoint, &output, arch, max_disp),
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
