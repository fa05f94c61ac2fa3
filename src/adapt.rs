//! `gastereo adapt`: the built-in model (or `--model`) fitted to the user's own unlabeled pairs,
//! self-supervised (`gastereo_adapt`), into a model file `infer --model` runs with the starting
//! model's settings.

use gastereo::engine::Device;
use gastereo_adapt::job::{Job, Request};
use gastereo_adapt::loss::Weights;
use gastereo_adapt::run::Ended;
use gastereo_core::shapes::parse_size;
use gastereo_core::{Error, Result};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args)]
pub struct AdaptArgs {
    /// The pairs to adapt on: a list file of LEFT RIGHT lines, or a folder of Middlebury scenes
    /// (im0.png, im1.png), KITTI's image_2 and image_3, or left/ and right/ folders of images with
    /// the same names. Ground truth is never read.
    #[arg(long, required_unless_present = "resume")]
    data: Option<PathBuf>,
    /// The adapted model (safetensors), written at every checkpoint; the run's checkpoint and log
    /// go into the folder beside it named as it with `.run`.
    #[arg(short, long)]
    output: PathBuf,
    /// The starting weights; by default the built-in model.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Continues the run of --output with its recorded settings.
    #[arg(long, conflicts_with_all = ["data", "model"])]
    resume: bool,
    /// The run's total number of optimizer steps.
    #[arg(long, default_value_t = Request::default().steps)]
    steps: u64,
    /// Stops (with a checkpoint) once this many minutes have passed, whatever --steps says.
    #[arg(long)]
    minutes: Option<f64>,
    /// Crop HxW of the pairs at the size the model runs them (multiples of the architecture's 16 or
    /// 48), shrunk to fit the smallest pair; by default as large as the smallest pair allows within
    /// 0.3 MPixel (the context the network has at inference, at a step's cost).
    #[arg(long)]
    crop: Option<String>,
    #[arg(long, default_value_t = Request::default().batch)]
    batch: usize,
    #[arg(long, default_value_t = Request::default().lr)]
    lr: f32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, default_value_t = Request::default().save_every)]
    save_every: u64,
    /// The weight of the photometric term (the left view against the right warped by the disparity).
    #[arg(long, default_value_t = Weights::default().photometric)]
    photometric: f64,
    /// The weight of the edge-aware smoothness of the disparity.
    #[arg(long, default_value_t = Weights::default().smoothness)]
    smoothness: f64,
    /// The weight of the anchor: the starting model's own disparity where it was confident.
    #[arg(long, default_value_t = Weights::default().anchor)]
    anchor: f64,
    /// The confidence (0…1) from which the starting model's disparity anchors the adapted one.
    #[arg(long, default_value_t = Request::default().confidence)]
    confidence: f32,
    /// auto (a real GPU, else the native CPU backend), gpu, cpu or ref (the CPU reference).
    #[arg(long, default_value = "auto")]
    device: Device,
    /// Threads of the native CPU backend (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// The native CPU backend's convolutions: f32 or bf16.
    #[arg(long, default_value = "f32")]
    precision: gastereo_cpu::Precision,
}

impl AdaptArgs {
    fn request(&self) -> Result<Request> {
        Ok(Request {
            data: self.data.clone(),
            output: self.output.clone(),
            model: self.model.clone(),
            resume: self.resume,
            steps: self.steps,
            minutes: self.minutes,
            crop: self.crop.as_deref().map(parse_size).transpose()?,
            batch: self.batch,
            lr: self.lr,
            seed: self.seed,
            save_every: self.save_every,
            weights: Weights {
                photometric: self.photometric,
                smoothness: self.smoothness,
                anchor: self.anchor,
                ..Weights::default()
            },
            confidence: self.confidence,
            device: self.device,
            threads: self.threads,
            precision: self.precision,
        })
    }
}

pub fn run(args: AdaptArgs) -> Result<()> {
    let mut job = Job::start(&args.request()?, &mut |line| eprintln!("{line}"))?;
    eprintln!("{}", job.summary);
    if let Some(note) = &job.note {
        eprintln!("{note}");
    }
    let interrupt = Arc::new(AtomicBool::new(false));
    let flag = interrupt.clone();
    ctrlc::set_handler(move || {
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\ninterrupted: writing a checkpoint after this step (Ctrl-C again to quit at once)");
    })
    .map_err(|e| Error::Invalid(format!("cannot catch Ctrl-C: {e}")))?;
    let bar = indicatif::ProgressBar::new(args.steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} step {pos}/{len}  {msg}  eta {eta}")
            .expect("a valid template"),
    );
    bar.set_position(job.state.optimizer.step);
    let mut last_line = Instant::now();
    let mut on_step = |l: &gastereo_train::run::StepLog, _: &gastereo_adapt::loss::Loss| {
        let terms = format!(
            "loss {:.4} (photometric {:.4}, smoothness {:.3}, anchor {:.3})  {:.1} s/step",
            l.loss, l.terms[0], l.terms[1], l.terms[2], l.seconds
        );
        bar.set_message(terms.clone());
        bar.set_position(l.step);
        // Without a terminal (a job's log) the bar is hidden: a plain line every minute instead.
        if bar.is_hidden() && (last_line.elapsed().as_secs() >= 60 || l.step == args.steps) {
            last_line = Instant::now();
            eprintln!("step {}/{}: {terms}", l.step, args.steps);
        }
    };
    let ended = job.run(&interrupt, &mut on_step);
    bar.finish();
    let (step, minutes, out) = (job.state.optimizer.step, job.minutes(), args.output.display());
    match ended? {
        Ended::Steps => eprintln!("step {step} done in {minutes:.1} min: {out} (`gastereo infer --model {out}`)"),
        Ended::TimeLimit => eprintln!("stopped at step {step} after {minutes:.1} min (--minutes): {out}"),
        Ended::Interrupted => eprintln!(
            "stopped at step {step}: {out} holds it; `gastereo adapt -o {out} --resume --steps {}` continues",
            args.steps
        ),
    }
    Ok(())
}
