//! `gastereo train` and `gastereo synth`.

use gastereo::engine::{executor, Device};
use gastereo_core::shapes::parse_size;
use gastereo_core::{Error, Executor, Result};
use gastereo_data::dataset::Synthetic;
use gastereo_data::synth::Mix;
use gastereo_data::Dataset;
use gastereo_gpu::GpuOptions;
use gastereo_io::disparity;
use gastereo_models::weights::load_safetensors;
use gastereo_models::{ganet, Arch};
use gastereo_train::checkpoint::{parse_drop, Settings, State};
use gastereo_train::init::{bind_for_training, fresh_weights};
use gastereo_train::optim::{Kind, Optimizer, Schedule};
use gastereo_train::run::{train, Stop};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(clap::Args)]
pub struct TrainArgs {
    /// ganet-deep, ganet11, the real-time ganet-1 and its refinements ganet-1r, -1r2, -1r3 (each from
    /// the one before's weights with --init), or the paper's GA-Net-N family ganet-2, -3, -7
    #[arg(long, default_value = "ganet-1")]
    arch: Arch,
    /// `synthetic` (scenes generated on the fly), a list file of `LEFT RIGHT DISP` lines, or a
    /// SceneFlow, KITTI 2012/2015 or Middlebury 2014 folder.
    #[arg(long, required_unless_present = "resume")]
    data: Option<String>,
    /// With a dataset folder that holds several splits with ground truth (MiddEval3's trainingF,
    /// trainingH, trainingQ), the subfolder to train on.
    #[arg(long, requires = "data")]
    split: Option<String>,
    /// Crop HxW (multiples of the architecture's 16 or 48).
    #[arg(long, default_value = "240x576")]
    crop: String,
    /// Samples a step; under `mpirun` (a build with `--features mpi`) the batch of all ranks
    /// together, each taking its share.
    #[arg(long, default_value_t = 1)]
    batch: usize,
    /// The run's total number of optimizer steps.
    #[arg(long)]
    steps: u64,
    /// The run's folder: checkpoint, model, log.jsonl, curves.png.
    #[arg(long, required_unless_present = "resume")]
    out: Option<PathBuf>,
    /// Continues the run in this folder with its recorded settings.
    #[arg(long, conflicts_with_all = ["data", "out", "init"])]
    resume: Option<PathBuf>,
    /// Initial weights (safetensors); by default the official initialization.
    #[arg(long)]
    init: Option<PathBuf>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// auto (a real GPU, else the native CPU backend), gpu, cpu or ref (the CPU reference).
    #[arg(long, default_value = "auto")]
    device: Device,
    /// Threads of the native CPU backend (0: one per core; under `mpirun`, the node's cores
    /// shared by its ranks).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// The native CPU backend's convolutions, forward and backward: f32, or bf16 (operands rounded
    /// to bfloat16, sums, weights, optimizer and everything else in f32).
    #[arg(long, default_value = "f32")]
    precision: gastereo_cpu::Precision,
    #[arg(long, default_value_t = 192)]
    max_disp: usize,
    #[arg(long, default_value_t = 100)]
    save_every: u64,
    #[arg(long, default_value = "adam", value_parser = ["adam", "sgd"])]
    optimizer: String,
    #[arg(long, default_value_t = 1e-3)]
    lr: f32,
    #[arg(long, default_value_t = 0.9)]
    momentum: f32,
    /// STEP:FACTOR: after STEP steps the rate is multiplied by FACTOR (repeatable).
    #[arg(long)]
    lr_drop: Vec<String>,
    /// Passes averaged into each step, for batches that do not fit at once.
    #[arg(long, default_value_t = 1)]
    accumulate: usize,
    /// Photometric augmentation, for real datasets (off, as in the official code): gain, gamma
    /// and noise drawn for each view, and sometimes a rectangle of the right image erased.
    /// Synthetic scenes always get their own.
    #[arg(long)]
    augment: bool,
    /// Synthetic scenes only: each is rendered smaller by a factor drawn in [1, ZOOM] and
    /// up-sampled back bicubically, as `infer` up-samples pairs with small disparities.
    #[arg(long, default_value_t = 1.0)]
    zoom: f32,
    #[command(flatten)]
    mix: MixArgs,
}

/// What shares of the synthetic scenes get more (`gastereo_data::synth::Mix`).
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct MixArgs {
    /// Synthetic scenes only: the share of scenes (0…1) with a large object near the camera, thin
    /// leaves in the nearest half of the range (few pixels lie there otherwise).
    #[arg(long, default_value_t = 0.0)]
    near: f32,
    /// Synthetic scenes only: the share of scenes (0…1) whose objects are sized in perspective,
    /// nearer ones larger, as real objects look (otherwise their sizes are drawn apart from their
    /// disparities, and most near objects are narrower than their disparity).
    #[arg(long, default_value_t = 0.0)]
    perspective: f32,
    /// Synthetic scenes only: the share of scenes (0…1) built in 3D (a stereo rig, solid objects
    /// at depths drawn in disparity, lit, ray cast in each view) instead of painted in layers.
    #[arg(long, default_value_t = 0.0)]
    solid: f32,
    /// Synthetic scenes only: the share of the scenes built in 3D (0…1) with thin and see-through
    /// structures (fences, lattices, wheels with spokes, wires, plant stems) and an object at the
    /// left border.
    #[arg(long, default_value_t = 0.0)]
    thin: f32,
    /// Synthetic scenes only: the share of scenes (0…1) seen through real cameras: the right
    /// view up to 1.8 px off vertically (imperfect rectification), defocus and motion blur,
    /// vignetting, sensor noise and JPEG, drawn for each view.
    #[arg(long, default_value_t = 0.0)]
    camera: f32,
}

impl MixArgs {
    /// The mix, refused unless each share lies in 0…1.
    fn mix(self) -> Result<Mix> {
        let shares = [
            ("--near", self.near),
            ("--perspective", self.perspective),
            ("--solid", self.solid),
            ("--thin", self.thin),
            ("--camera", self.camera),
        ];
        for (flag, share) in shares {
            if !(0.0..=1.0).contains(&share) {
                return Err(Error::Invalid(format!("{flag} {share}: a share of the scenes, 0 to 1")));
            }
        }
        Ok(Mix {
            near: self.near,
            perspective: self.perspective,
            solid: self.solid,
            thin: self.thin,
            camera: self.camera,
        })
    }
}

/// The dataset a `--data` spec names; scenes are made at the crop size.
fn dataset(spec: &str, s: &Settings) -> Result<Arc<dyn Dataset>> {
    if spec == "synthetic" {
        let (height, width) = s.crop;
        return Ok(Arc::new(Synthetic {
            seed: s.seed,
            height,
            width,
            max_disp: s.max_disp as f32,
            zoom: s.zoom,
            mix: s.mix,
        }));
    }
    let list = gastereo_data::layouts::open_data(Path::new(spec), None)?;
    list.check_crop(s.crop)?;
    Ok(Arc::new(list))
}

/// `--data`, with `--split` the split's folder (so that `--resume` finds it again), checked.
fn data_spec(args: &TrainArgs) -> Result<String> {
    let data = args.data.clone().expect("clap requires it");
    match &args.split {
        None => Ok(data),
        Some(split) => {
            gastereo_data::layouts::open_data(Path::new(&data), Some(split))?;
            Ok(Path::new(&data).join(split).display().to_string())
        }
    }
}

/// A new run's state; `writes` (rank 0, or alone) makes its folder.
fn new_state(args: &TrainArgs, writes: bool) -> Result<(State, PathBuf, Option<String>)> {
    // Where the run goes is checked before anything is built or read.
    gastereo_io::outputs::check_folder("--out", args.out.as_deref().expect("clap requires it"))?;
    let crop = parse_size(&args.crop)?;
    let m = args.arch.multiple();
    if crop.0 % m != 0 || crop.1 % m != 0 {
        return Err(Error::Invalid(format!("--crop {}: {} needs multiples of {m}", args.crop, args.arch)));
    }
    if !(args.zoom >= 1.0 && args.zoom.is_finite()) {
        return Err(Error::Invalid(format!("--zoom {}: the largest zoom must be at least 1", args.zoom)));
    }
    if args.zoom > 1.0 && args.data.as_deref() != Some("synthetic") {
        return Err(Error::Invalid("--zoom renders synthetic scenes smaller; it needs --data synthetic".into()));
    }
    let mix = args.mix.mix()?;
    if mix != Mix::default() && args.data.as_deref() != Some("synthetic") {
        return Err(Error::Invalid(
            "--near, --perspective, --solid, --thin and --camera change synthetic scenes; they need --data synthetic"
                .into(),
        ));
    }
    let drops = args.lr_drop.iter().map(|d| parse_drop(d)).collect::<Result<Vec<_>>>()?;
    let optimizer = if args.optimizer == "sgd" { Kind::Sgd { momentum: args.momentum } } else { Kind::ADAM };
    let settings = Settings {
        arch: args.arch,
        max_disp: args.max_disp,
        data: data_spec(args)?,
        crop,
        batch: args.batch.max(1),
        accumulate: args.accumulate.max(1),
        optimizer,
        lr: Schedule { base: args.lr, drops },
        seed: args.seed,
        save_every: args.save_every,
        augment: args.augment,
        zoom: args.zoom,
        mix,
    };
    let graph = ganet::build_training(args.arch, args.max_disp, 1, m, m)?.graph;
    let (weights, note) = match &args.init {
        None => (fresh_weights(&graph, args.seed), None),
        Some(path) => {
            let ckpt = load_safetensors(path)?;
            let what = path.display().to_string();
            bind_for_training(ckpt.tensors.into_iter().collect(), &graph, args.arch.training_only(), args.seed, &what)?
        }
    };
    let out = args.out.clone().expect("clap requires it");
    if gastereo_train::checkpoint::checkpoint_path(&out).exists() {
        return Err(Error::file(&out, "holds a run already: --resume it, or choose another --out"));
    }
    if writes {
        std::fs::create_dir_all(&out).map_err(|e| Error::file(&out, e))?;
    }
    Ok((State { settings, weights, optimizer: Optimizer::new(optimizer), meta: Default::default() }, out, note))
}

/// This process's place in a data-parallel run.
#[derive(Clone, Copy, Debug)]
pub struct Ranks {
    pub rank: usize,
    pub count: usize,
    /// The rank among those on its node (which GPU it takes), and how many share the node.
    pub local: usize,
    pub on_node: usize,
}

impl Ranks {
    const ALONE: Ranks = Ranks { rank: 0, count: 1, local: 0, on_node: 1 };

    /// The native CPU backend's threads: `--threads`, or by default the node's cores shared by
    /// the ranks on it (each rank taking them all would oversubscribe the node).
    fn threads(&self, asked: usize) -> usize {
        match asked {
            0 if self.on_node > 1 => {
                let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
                (cores / self.on_node).max(1)
            }
            n => n,
        }
    }

    /// Rank 0 speaks for the run.
    fn speaks(&self) -> bool {
        self.rank == 0
    }

    /// A run's set-up, as every rank found it: where it failed on any rank, the first such rank
    /// says why in one line (most such errors, a flag or a file, are every rank's alike) and every
    /// rank ends, none left waiting for another.
    fn agreed<T>(&self, setup: Result<T>) -> Result<T> {
        if self.count == 1 {
            return setup;
        }
        let mut failed = vec![0.0; self.count];
        failed[self.rank] = setup.is_err() as u8 as f64;
        gastereo_core::collective::sum(&mut failed);
        let Some(first) = failed.iter().position(|&f| f > 0.0) else { return setup };
        if let (true, Err(e)) = (first == self.rank, &setup) {
            let who = if first == 0 { String::new() } else { format!("rank {first} of {}: ", self.count) };
            eprintln!("error: {who}{e}");
        }
        std::process::exit(2)
    }
}

/// What a run needs before its first step, and what it has to say of it.
struct Prepared {
    state: State,
    dir: PathBuf,
    data: Arc<dyn Dataset>,
    exec: Box<dyn Executor>,
    notes: Vec<String>,
}

fn prepare(args: &TrainArgs, ranks: Ranks) -> Result<Prepared> {
    let shared = |batch: usize| match batch.is_multiple_of(ranks.count) {
        true => Ok(()),
        false => {
            let n = ranks.count;
            Err(Error::Invalid(format!("--batch {batch} is the batch of all {n} ranks: it needs a multiple of {n}")))
        }
    };
    let (state, dir, note) = match &args.resume {
        Some(dir) => (State::load(dir)?, dir.clone(), None),
        None => {
            // Before the run's folder is made.
            shared(args.batch.max(1))?;
            new_state(args, ranks.speaks())?
        }
    };
    let done = state.optimizer.step;
    if done >= args.steps {
        return Err(Error::Invalid(format!("{} is at step {done} already; --steps is the run's total", dir.display())));
    }
    let s = state.settings.clone();
    shared(s.batch)?;
    let data = dataset(&s.data, &s)?;
    let gpu = GpuOptions { index: (ranks.count > 1).then_some(ranks.local), ..GpuOptions::default() };
    let (exec, why) = executor(args.device, (ranks.threads(args.threads), args.precision), &gpu)?;
    let place = match ranks.count {
        1 => String::new(),
        n => format!(" on {n} ranks ({} per rank; rank 0's backend)", s.batch / n),
    };
    let training = format!(
        "training {} on {} ({}), crop {}×{}, batch {}×{}{place}, steps {}..{}",
        s.arch,
        data.describe(),
        exec.name(),
        s.crop.0,
        s.crop.1,
        s.batch,
        s.accumulate,
        done + 1,
        args.steps
    );
    let notes = note.into_iter().chain([training]).chain(why).collect();
    Ok(Prepared { state, dir, data, exec, notes })
}

pub fn run(args: TrainArgs) -> Result<()> {
    #[cfg(feature = "mpi")]
    {
        let (_universe, mpi) = gastereo_train::mpi::init()?;
        if gastereo_core::collective::Collective::ranks(&mpi) > 1 {
            return crate::distributed::run(args, mpi);
        }
    }
    run_as(args, Ranks::ALONE)
}

/// `train` as one of `ranks` (its collective installed) or alone.
pub fn run_as(args: TrainArgs, ranks: Ranks) -> Result<()> {
    let Prepared { mut state, dir, data, mut exec, notes } = ranks.agreed(prepare(&args, ranks))?;
    let say = |line: &str| {
        if ranks.speaks() {
            eprintln!("{line}");
        }
    };
    notes.iter().for_each(|n| say(n));
    let done = state.optimizer.step;
    let interrupt = Arc::new(AtomicBool::new(false));
    let flag = interrupt.clone();
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        if ranks.speaks() {
            eprintln!("\ninterrupted: writing a checkpoint after this step (Ctrl-C again to quit at once)");
        }
    })
    .map_err(|e| Error::Invalid(format!("cannot catch Ctrl-C: {e}")))?;
    let bar = match ranks.speaks() {
        true => indicatif::ProgressBar::new(args.steps),
        false => indicatif::ProgressBar::hidden(),
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} step {pos}/{len}  {msg}  eta {eta}")
            .expect("a valid template"),
    );
    bar.set_position(done);
    // Without a terminal (a job's log) the bar is hidden: a plain line every minute instead.
    let (started, mut last_line) = (std::time::Instant::now(), std::time::Instant::now());
    let mut on_step = |l: &gastereo_train::run::StepLog| {
        let mut rate = format!("{:.2} steps/s ({:.1} s/step)", 1.0 / l.seconds.max(1e-9), l.seconds);
        if let Some((all, gradients)) = l.communication {
            let share = 100.0 * all / l.seconds.max(1e-9);
            rate += &format!(", communication {all:.2} s ({share:.0} %; the gradients' all-reduce {gradients:.3} s)");
        }
        bar.set_message(format!("loss {:.3}  EPE {:.2} px  {rate}", l.loss, l.epe));
        bar.set_position(l.step);
        if ranks.speaks() && bar.is_hidden() && (last_line.elapsed().as_secs() >= 60 || l.step == args.steps) {
            last_line = std::time::Instant::now();
            let per_step = started.elapsed().as_secs_f64() / (l.step - done).max(1) as f64;
            let left = std::time::Duration::from_secs_f64(per_step * (args.steps - l.step) as f64);
            eprintln!(
                "step {}/{}: loss {:.3}, EPE {:.2} px, {rate}, about {:#} left",
                l.step,
                args.steps,
                l.loss,
                l.epe,
                indicatif::HumanDuration(left)
            );
        }
    };
    let curves = dir.join("curves.png");
    let log = dir.join("log.jsonl");
    let mut on_save = |_: &State| crate::curves::draw(&log, &curves);
    let stop = train(exec.as_mut(), &mut state, data, &dir, args.steps, &interrupt, &mut on_step, &mut on_save);
    bar.finish();
    let stop = stop?;
    let peak =
        exec.peak_bytes().map(|b| format!(", peak {:.2} GiB", b as f64 / (1u64 << 30) as f64)).unwrap_or_default();
    match stop {
        Stop::Finished => {
            say(&format!("step {} done{peak}: {}", state.optimizer.step, dir.join("model.safetensors").display()))
        }
        Stop::Interrupted => say(&format!(
            "stopped at step {}: `gastereo train --resume {} --steps {}` continues",
            state.optimizer.step,
            dir.display(),
            args.steps
        )),
    }
    Ok(())
}

#[derive(clap::Args)]
pub struct SynthArgs {
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 8)]
    count: u64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value = "240x576")]
    size: String,
    #[arg(long, default_value_t = 192)]
    max_disp: usize,
    /// Each scene rendered smaller by a factor drawn in [1, ZOOM] and up-sampled back (as
    /// `train --zoom` makes them).
    #[arg(long, default_value_t = 1.0)]
    zoom: f32,
    // The shares as `train` takes them.
    #[command(flatten)]
    mix: MixArgs,
}

/// Writes `count` scenes as PNG pairs with PFM ground truth and a list file.
pub fn synth_cmd(args: SynthArgs) -> Result<()> {
    let (height, width) = parse_size(&args.size)?;
    let mix = args.mix.mix()?;
    gastereo_io::outputs::check_folder("--out", &args.out)?;
    std::fs::create_dir_all(&args.out).map_err(|e| Error::file(&args.out, e))?;
    let ds = Synthetic { seed: args.seed, height, width, max_disp: args.max_disp as f32, zoom: args.zoom, mix };
    let mut list = String::new();
    let bar = indicatif::ProgressBar::new(args.count);
    for i in 0..args.count {
        let s = ds.get(i)?;
        let name = format!("{i:06}");
        for (side, planes) in [("left", &s.left), ("right", &s.right)] {
            let path = args.out.join(format!("{name}_{side}.png"));
            let mut img = image::RgbImage::new(width as u32, height as u32);
            for (k, px) in img.pixels_mut().enumerate() {
                px.0 = [0, 1, 2].map(|c| (planes[c * height * width + k] * 255.0).round().clamp(0.0, 255.0) as u8);
            }
            img.save(&path).map_err(|e| Error::file(&path, e))?;
        }
        let disp = gastereo_core::Tensor::from_vec(&[height, width], s.disp.clone());
        disparity::write(&args.out.join(format!("{name}_disp.pfm")), &disp)?;
        gastereo_io::colormap::write_png(
            &args.out.join(format!("{name}_disp_color.png")),
            &disp,
            args.max_disp as f32,
        )?;
        list.push_str(&format!("{name}_left.png {name}_right.png {name}_disp.pfm\n"));
        bar.inc(1);
    }
    bar.finish();
    let path = args.out.join("list.txt");
    std::fs::write(&path, list).map_err(|e| Error::file(&path, e))?;
    eprintln!("{} scenes in {} (list.txt)", args.count, args.out.display());
    Ok(())
}
