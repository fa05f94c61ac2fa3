//! An adaptation from a request to the adapted model, as the command and the Python package ask
//! for it: the output checked first, the pairs found and read (every one, before the long work),
//! prepared by the starting model, then the run ([`crate::run`]), new or resumed from the run's
//! folder beside the output.

use crate::loss::{Loss, Weights};
use crate::pairs::{self, PairFiles};
use crate::prepared::{prepare_pair, Prepared};
use crate::run::{adapt, Ended, Plan};
use gastereo_core::{Error, Executor, Result};
use gastereo_cpu::Precision;
use gastereo_data::synth::Mix;
use gastereo_infer::engine::{executor, Device};
use gastereo_infer::{Model, Options};
use gastereo_models::weights::{load_pth, load_safetensors, Checkpoint};
use gastereo_models::{ganet, Arch};
use gastereo_train::checkpoint::{Settings, State};
use gastereo_train::init::bind_for_training;
use gastereo_train::optim::{Kind, Optimizer, Schedule};
use gastereo_train::run::StepLog;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// What to adapt, on what, and how long (the command's flags).
#[derive(Clone, Debug)]
pub struct Request {
    /// The pairs ([`crate::pairs::find`]); `None` with `resume`, which takes the run's own.
    pub data: Option<PathBuf>,
    /// The adapted model; the run's folder is beside it ([`run_dir`]).
    pub output: PathBuf,
    /// The starting weights; `None`, the built-in model.
    pub model: Option<PathBuf>,
    /// Continue the run of `output` with its recorded settings.
    pub resume: bool,
    /// The run's total steps.
    pub steps: u64,
    pub minutes: Option<f64>,
    /// `None`: the largest crop within [`CROP_PIXELS`] that the smallest pair allows.
    pub crop: Option<(usize, usize)>,
    pub batch: usize,
    pub lr: f32,
    pub seed: u64,
    pub save_every: u64,
    pub weights: Weights,
    /// The confidence from which the starting model's disparity anchors the adapted one.
    pub confidence: f32,
    pub device: Device,
    pub threads: usize,
    pub precision: Precision,
}

impl Default for Request {
    fn default() -> Self {
        Request {
            data: None,
            output: PathBuf::new(),
            model: None,
            resume: false,
            steps: 200,
            minutes: None,
            crop: None,
            batch: 1,
            lr: 3e-5,
            seed: 0,
            save_every: 50,
            weights: Weights::default(),
            confidence: 0.5,
            device: Device::Auto,
            threads: 0,
            precision: Precision::F32,
        }
    }
}

/// What the run records besides `train`'s settings, to resume and to say what the model is.
struct Recorded {
    model: Option<PathBuf>,
    weights: Weights,
    confidence: f32,
}

const BUILT_IN: &str = "built-in";

impl Recorded {
    fn to_meta(&self, meta: &mut BTreeMap<String, String>) {
        let w = &self.weights;
        let model = self.model.as_ref().map_or(BUILT_IN.to_string(), |p| p.display().to_string());
        let values = [
            ("model", model),
            ("photometric", w.photometric.to_string()),
            ("smoothness", w.smoothness.to_string()),
            ("anchor", w.anchor.to_string()),
            ("ssim", w.ssim.to_string()),
            ("edge", w.edge.to_string()),
            ("confidence", self.confidence.to_string()),
        ];
        meta.extend(values.into_iter().map(|(k, v)| (format!("adapt.{k}"), v)));
    }

    fn from_meta(meta: &BTreeMap<String, String>, path: &Path) -> Result<Recorded> {
        let get = |k: &str| {
            meta.get(&format!("adapt.{k}")).ok_or_else(|| Error::file(path, format!("not an adapt run (no adapt.{k})")))
        };
        let num = |k: &str| get(k)?.parse::<f64>().map_err(|_| Error::file(path, format!("adapt.{k} is not a number")));
        let model = get("model")?;
        Ok(Recorded {
            model: (model != BUILT_IN).then(|| PathBuf::from(model)),
            weights: Weights {
                photometric: num("photometric")?,
                smoothness: num("smoothness")?,
                anchor: num("anchor")?,
                ssim: num("ssim")?,
                edge: num("edge")?,
            },
            confidence: num("confidence")? as f32,
        })
    }
}

/// The run's folder beside the output: `adapted.safetensors` → `adapted.run`.
fn run_dir(output: &Path) -> PathBuf {
    output.with_extension("run")
}

fn starting_weights(model: Option<&Path>) -> Result<Checkpoint> {
    match model {
        None => gastereo_infer::default_model::load(),
        Some(p) if !p.exists() => Err(Error::missing(p)),
        Some(p) if p.extension().is_some_and(|e| e == "pth") => load_pth(p),
        Some(p) => load_safetensors(p),
    }
}

/// Every pair read and checked, then prepared by the starting model, each said as it is done.
fn prepare_all(found: &[PairFiles], req: &Request, rec: &Recorded, say: &mut dyn FnMut(&str)) -> Result<Vec<Prepared>> {
    // Every pair is read before the long work starts, so that a bad one stops the run at once.
    let views = found.iter().map(pairs::read).collect::<Result<Vec<_>>>()?;
    let options = Options {
        model: rec.model.clone(),
        device: req.device,
        threads: req.threads,
        precision: req.precision,
        confidence: true,
        ..Options::default()
    };
    let mut model = Model::open(&options)?;
    say(&format!("the starting model: {} ({}, {})", model.name, model.arch, model.settings));
    let mut prepared = Vec::new();
    for (k, (pair, (l, r))) in found.iter().zip(&views).enumerate() {
        let p = prepare_pair(&mut model, pair, l, r, rec.confidence)?;
        say(&format!("pair {}/{} {}", k + 1, found.len(), p.describe()));
        prepared.push(p);
    }
    Ok(prepared)
}

/// The default crop's largest area, in pixels.
const CROP_PIXELS: usize = 300_000;

/// `--crop` (by default the largest within [`CROP_PIXELS`]) shrunk to the smallest prepared
/// pair, in the architecture's multiples.
fn fitted_crop(asked: Option<(usize, usize)>, pairs: &[Prepared], arch: Arch) -> Result<(usize, usize)> {
    let m = arch.multiple();
    let (min_h, min_w) = pairs.iter().fold((usize::MAX, usize::MAX), |(h, w), p| (h.min(p.height), w.min(p.width)));
    let (mut h, mut w) = asked.unwrap_or((min_h, min_w));
    (h, w) = ((h.min(min_h) / m) * m, (w.min(min_w) / m) * m);
    while asked.is_none() && h * w > CROP_PIXELS {
        if h > w {
            h -= m
        } else {
            w -= m
        }
    }
    let smallest = pairs.iter().find(|p| p.height == min_h || p.width == min_w).expect("pairs");
    let crop = (h, w);
    if crop.0 == 0 || crop.1 == 0 {
        return Err(Error::Invalid(format!(
            "{}: {}×{} at the size the model runs it, smaller than the {m}×{m} that {arch} needs",
            smallest.name, smallest.width, smallest.height
        )));
    }
    Ok(crop)
}

/// A new run's state from the starting weights, its crop fitted to the prepared pairs.
fn new_state(req: &Request, rec: &Recorded, pairs: &[Prepared], data: &Path) -> Result<State> {
    let ckpt = starting_weights(rec.model.as_deref())?;
    let what = rec.model.as_ref().map_or("the built-in model".to_string(), |p| p.display().to_string());
    let arch = ckpt.arch.ok_or_else(|| {
        Error::weights(&ckpt.path, "records no architecture: `gastereo convert --arch` makes weights that do")
    })?;
    let max_disp = gastereo_infer::scale::model_planes(&ckpt);
    let crop = fitted_crop(req.crop, pairs, arch)?;
    let graph = ganet::build_training(arch, max_disp, 1, arch.multiple(), arch.multiple())?.graph;
    let given = ckpt.tensors.clone().into_iter().collect();
    let (weights, _) = bind_for_training(given, &graph, arch.training_only(), req.seed, &what)?;
    let settings = Settings {
        arch,
        max_disp,
        data: data.display().to_string(),
        crop,
        batch: req.batch.max(1),
        accumulate: 1,
        optimizer: Kind::ADAM,
        lr: Schedule { base: req.lr, drops: vec![] },
        seed: req.seed,
        save_every: req.save_every,
        augment: false,
        zoom: 1.0,
        mix: Mix::default(),
    };
    // The starting model's settings (range finding, filters) and description, but not how it was
    // trained: the run's own settings take `train.*`.
    let mut meta: BTreeMap<String, String> =
        ckpt.meta.iter().filter(|(k, _)| !k.starts_with("train.")).map(|(k, v)| (k.clone(), v.clone())).collect();
    let name = meta.get("name").cloned().unwrap_or_else(|| what.clone());
    meta.insert("name".into(), format!("{name}, adapted"));
    rec.to_meta(&mut meta);
    meta.insert(
        "adapted".into(),
        format!("{what} adapted by `gastereo adapt` (self-supervised) on the pairs of {}", data.display()),
    );
    Ok(State { settings, weights, optimizer: Optimizer::new(Kind::ADAM), meta })
}

/// A run ready to go: its state, its pairs, its device.
pub struct Job {
    pub state: State,
    pub pairs: Vec<Prepared>,
    pub executor: Box<dyn Executor>,
    /// "adapting ganet-1r2 on 3 pairs (native CPU (2 threads)), crop …"
    pub summary: String,
    /// Why the device was chosen, where that needs saying.
    pub note: Option<String>,
    dir: PathBuf,
    request: Request,
    weights: Weights,
    started: Instant,
}

impl Job {
    /// Checks `req`, finds, reads and prepares its pairs, and sets the run up; `say` hears each
    /// step of that (the starting model, each pair).
    pub fn start(req: &Request, say: &mut dyn FnMut(&str)) -> Result<Job> {
        // Where the results go is checked before anything is read or run.
        gastereo_io::outputs::check_file("--output", &req.output)?;
        let dir = run_dir(&req.output);
        let resumed = match req.resume {
            true => Some(State::load(&dir)?),
            false => {
                if gastereo_train::checkpoint::checkpoint_path(&dir).exists() {
                    return Err(Error::file(&dir, "holds an adapt run already: resume it, or choose another output"));
                }
                None
            }
        };
        let (data, rec) = match &resumed {
            Some(s) => (PathBuf::from(&s.settings.data), Recorded::from_meta(&s.meta, &dir)?),
            None => (
                req.data.clone().ok_or_else(|| Error::Invalid("adapt needs the pairs to adapt on (--data)".into()))?,
                Recorded { model: req.model.clone(), weights: req.weights, confidence: req.confidence },
            ),
        };
        if !(0.0..=1.0).contains(&rec.confidence) {
            return Err(Error::Invalid(format!("--confidence {}: a confidence, 0 to 1", rec.confidence)));
        }
        let found = pairs::find(&data)?;
        let started = Instant::now();
        let prepared = prepare_all(&found, req, &rec, say)?;
        let state = match resumed {
            Some(s) => s,
            None => {
                let state = new_state(req, &rec, &prepared, &data)?;
                std::fs::create_dir_all(&dir).map_err(|e| Error::file(&dir, e))?;
                state
            }
        };
        let done = state.optimizer.step;
        if done >= req.steps {
            return Err(Error::Invalid(format!(
                "{} is at step {done} already; the steps are the run's total",
                dir.display()
            )));
        }
        let (executor, note) = executor(req.device, (req.threads, req.precision), &Default::default())?;
        let s = &state.settings;
        let summary = format!(
            "adapting {} on {} pair{} ({}), crop {}×{}, batch {}, steps {}..{}{}",
            s.arch,
            prepared.len(),
            if prepared.len() == 1 { "" } else { "s" },
            executor.name(),
            s.crop.0,
            s.crop.1,
            s.batch,
            done + 1,
            req.steps,
            req.minutes.map(|m| format!(", at most {m} minutes")).unwrap_or_default()
        );
        let weights = rec.weights;
        Ok(Job { state, pairs: prepared, executor, summary, note, dir, request: req.clone(), weights, started })
    }

    /// Runs to the request's steps or minutes, or until `interrupt` is set; `on_step` sees every
    /// step.
    pub fn run(&mut self, interrupt: &AtomicBool, on_step: &mut dyn FnMut(&StepLog, &Loss)) -> Result<Ended> {
        let deadline = self.request.minutes.map(|m| self.started + Duration::from_secs_f64(m * 60.0));
        let plan = Plan {
            dir: &self.dir,
            output: &self.request.output,
            steps: self.request.steps,
            deadline,
            weights: self.weights,
        };
        adapt(self.executor.as_mut(), &mut self.state, &self.pairs, &plan, interrupt, on_step)
    }

    /// Minutes since the job started (preparing its pairs included).
    pub fn minutes(&self) -> f64 {
        self.started.elapsed().as_secs_f64() / 60.0
    }
}
