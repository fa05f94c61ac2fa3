//! The adaptation loop: each step a batch of random crops of the prepared pairs, the forward
//! graph for the disparity, the loss of [`crate::loss`] and its gradient on the host, then the
//! backward graph from that gradient and the optimizer. The batch norms are frozen (their
//! running statistics, no update), so that the model trains as it runs. A line of `log.jsonl` per step; a
//! checkpoint (and the adapted model at the output) every `save_every` steps, at the end, at the
//! time limit and on interruption, as `train` has them, so that a run resumes where it stopped.

use crate::loss::{loss, Anchor, Loss, Weights};
use crate::prepared::Prepared;
use gastereo_core::files::atomically;
use gastereo_core::{Error, Executor, Result, SeededRng, Tensor};
use gastereo_models::ganet;
use gastereo_train::autodiff::{with_given_gradient, GivenGradient, DISPARITY_GRADIENT};
use gastereo_train::checkpoint::State;
use gastereo_train::run::{trim_log, StepLog};
use rayon::prelude::*;
use std::collections::HashMap;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Why a run stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ended {
    Steps,
    TimeLimit,
    Interrupted,
}

/// Where a run writes and when it stops.
pub struct Plan<'a> {
    /// The run's folder: checkpoint, model, log.
    pub dir: &'a Path,
    /// The adapted model, rewritten at every checkpoint.
    pub output: &'a Path,
    pub steps: u64,
    pub deadline: Option<Instant>,
    pub weights: Weights,
}

/// How far inside a crop a pixel's match must lie for the pixel to count: the starting model
/// errs by tens of pixels in a crop's first columns past its unmatched band (tried on held-out
/// set L: 28 to 62 px there against 0.4 to 3 px further in).
const MARGIN: f32 = 24.0;

/// One step's crops: the network's inputs and where each crop lies in its pair.
struct Crops {
    inputs: HashMap<String, Tensor>,
    /// Per crop: its pair, and its top row and left column there.
    windows: Vec<(usize, usize, usize)>,
}

/// Step `n`'s crops of size `crop` (a pair and a window each, drawn from the run's seed and the
/// step alone, so that a resumed run draws what it would have).
fn crops(pairs: &[Prepared], crop: (usize, usize), batch: usize, seed: u64, n: u64) -> Crops {
    let mut rng = SeededRng::new(seed ^ n.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let (h, w) = crop;
    let (mut left, mut right, mut windows) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..batch {
        let k = rng.usize(0..=pairs.len() - 1);
        let p = &pairs[k];
        let (y0, x0) = (rng.usize(0..=p.height - h), rng.usize(0..=p.width - w));
        for (out, src) in [(&mut left, &p.standardized[0]), (&mut right, &p.standardized[1])] {
            for c in 0..3 {
                for y in 0..h {
                    let at = (c * p.height + y0 + y) * p.width + x0;
                    out.extend_from_slice(&src[at..at + w]);
                }
            }
        }
        windows.push((k, y0, x0));
    }
    let image = [batch, 3, h, w];
    Crops {
        inputs: HashMap::from([
            ("left".to_string(), Tensor::from_vec(&image, left)),
            ("right".to_string(), Tensor::from_vec(&image, right)),
        ]),
        windows,
    }
}

/// The loss of one crop's disparity `d` (h × w at `(y0, x0)` of pair `p`), within the crop's whole
/// rows (so that SSIM's windows and the warp see the views beyond it) over the crop's pixels
/// whose match, by the starting model, lies [`MARGIN`] pixels inside the crop: nearer its left
/// edge the network cannot see the match, as it cannot at the image's own left border.
fn crop_loss(
    p: &Prepared,
    (y0, x0): (usize, usize),
    d: &[f32],
    (h, w): (usize, usize),
    weights: &Weights,
) -> Result<Loss> {
    let wd = p.width;
    let rows = |src: &[f32], channels: usize| {
        let mut out = Vec::with_capacity(channels * h * wd);
        for c in 0..channels {
            out.extend_from_slice(&src[(c * p.height + y0) * wd..(c * p.height + y0 + h) * wd]);
        }
        out
    };
    let (mut disp, mut counted) = (vec![0.0f32; h * wd], vec![0.0f32; h * wd]);
    for y in 0..h {
        disp[y * wd + x0..y * wd + x0 + w].copy_from_slice(&d[y * w..(y + 1) * w]);
        for x in 0..w {
            let matched = x as f32 >= p.anchor[(y0 + y) * wd + x0 + x] + MARGIN;
            counted[y * wd + x0 + x] = matched as u8 as f32;
        }
    }
    let trusted: Vec<f32> = rows(&p.trusted, 1).iter().zip(&counted).map(|(t, c)| t * c).collect();
    let (image, map) = ([1, 3, h, wd], [1, h, wd]);
    let anchor =
        Anchor { disparity: Tensor::from_vec(&map, rows(&p.anchor, 1)), mask: Tensor::from_vec(&map, trusted) };
    let mut l = loss(
        &Tensor::from_vec(&image, rows(&p.views[0], 3)),
        &Tensor::from_vec(&image, rows(&p.views[1], 3)),
        &Tensor::from_vec(&map, disp),
        &Tensor::from_vec(&map, counted),
        &anchor,
        weights,
    )?;
    let g = l.gradient.data();
    let crop: Vec<f32> = (0..h).flat_map(|y| g[y * wd + x0..y * wd + x0 + w].to_vec()).collect();
    l.gradient = Tensor::from_vec(&[1, h, w], crop);
    Ok(l)
}

/// The batch's loss: the mean of its crops' (their gradients side by side, each its share).
fn batch_loss(pairs: &[Prepared], c: &Crops, disparity: &Tensor, weights: &Weights) -> Result<Loss> {
    let (n, h, w) = (disparity.dim(0), disparity.dim(1), disparity.dim(2));
    let per_crop = |b: usize| {
        let (k, y0, x0) = c.windows[b];
        crop_loss(&pairs[k], (y0, x0), &disparity.data()[b * h * w..(b + 1) * h * w], (h, w), weights)
    };
    let losses = (0..n).into_par_iter().map(per_crop).collect::<Result<Vec<_>>>()?;
    let mean = |f: &dyn Fn(&Loss) -> f64| losses.iter().map(f).sum::<f64>() / n as f64;
    let gradient: Vec<f32> = losses.iter().flat_map(|l| l.gradient.data().iter().map(|g| g / n as f32)).collect();
    Ok(Loss {
        photometric: mean(&|l| l.photometric),
        smoothness: mean(&|l| l.smoothness),
        anchor: mean(&|l| l.anchor),
        total: mean(&|l| l.total),
        gradient: Tensor::from_vec(&[n, h, w], gradient),
    })
}

/// One optimizer step on `c` at rate `lr`; a loss that is not finite leaves `state` as it was.
fn step(
    exec: &mut dyn Executor,
    g: &GivenGradient,
    pairs: &[Prepared],
    c: Crops,
    state: &mut State,
    w: &Weights,
    lr: f32,
) -> Result<Loss> {
    exec.load(&state.weights)?;
    let disparity = exec.run(&g.forward, &c.inputs, None)?.pop().expect("the disparity");
    let l = batch_loss(pairs, &c, &disparity, w)?;
    if !l.total.is_finite() {
        let terms = (l.photometric, l.smoothness, l.anchor);
        return Err(Error::Invalid(format!("the loss is {} (photometric, smoothness, anchor: {terms:?})", l.total)));
    }
    let mut inputs = c.inputs;
    inputs.insert(DISPARITY_GRADIENT.to_string(), l.gradient.clone());
    let mut out: Vec<Option<Tensor>> = exec.run(&g.graph, &inputs, None)?.into_iter().map(Some).collect();
    let mut take = |k: usize| out[k].take().expect("each output is read once");
    let grads: HashMap<String, Tensor> = g.grads.iter().map(|(n, k)| (n.clone(), take(*k))).collect();
    state.optimizer.update(&mut state.weights, &grads, lr)?;
    Ok(l)
}

/// The checkpoint in the run's folder, then the adapted model at the output.
fn save(state: &State, plan: &Plan) -> Result<()> {
    state.save(plan.dir)?;
    let model = plan.dir.join("model.safetensors");
    atomically(plan.output, |tmp| std::fs::copy(&model, tmp).map(|_| ()).map_err(|e| Error::file(tmp, e)))
}

/// Adapts `state` on `pairs` until its step count reaches `plan.steps`, the deadline passes or
/// `interrupt` is set (each after a checkpoint). `on_step` sees every step.
pub fn adapt(
    exec: &mut dyn Executor,
    state: &mut State,
    pairs: &[Prepared],
    plan: &Plan,
    interrupt: &AtomicBool,
    on_step: &mut dyn FnMut(&StepLog, &Loss),
) -> Result<Ended> {
    let s = state.settings.clone();
    // Batch norms frozen: a few crops' statistics are not the model's, and inference uses the
    // running ones.
    let t = ganet::build_training_with(s.arch, s.max_disp, s.batch, s.crop.0, s.crop.1, true)?;
    let g = with_given_gradient(t)?;
    let log_path = plan.dir.join("log.jsonl");
    trim_log(&log_path, state.optimizer.step)?;
    let file = std::fs::OpenOptions::new().create(true).append(true).open(&log_path);
    let mut log = file.map_err(|e| Error::file(&log_path, e))?;
    for n in state.optimizer.step + 1..=plan.steps {
        let started = Instant::now();
        let lr = s.lr.at(n);
        let c = crops(pairs, s.crop, s.batch, s.seed, n);
        let l = step(exec, &g, pairs, c, state, &plan.weights, lr).map_err(|e| {
            Error::Invalid(format!("step {n}: {e}; the last checkpoint in {} is kept", plan.dir.display()))
        })?;
        let entry = StepLog {
            step: n,
            loss: l.total,
            terms: vec![l.photometric, l.smoothness, l.anchor],
            epe: f64::NAN,
            lr,
            seconds: started.elapsed().as_secs_f64(),
            communication: None,
        };
        writeln!(log, "{}", entry.json()).map_err(|e| Error::file(&log_path, e))?;
        on_step(&entry, &l);
        let ended = match () {
            _ if interrupt.load(Ordering::SeqCst) => Some(Ended::Interrupted),
            _ if plan.deadline.is_some_and(|d| Instant::now() >= d) => Some(Ended::TimeLimit),
            _ if n == plan.steps => Some(Ended::Steps),
            _ => None,
        };
        if ended.is_some() || n % s.save_every.max(1) == 0 {
            save(state, plan)?;
        }
        if let Some(ended) = ended {
            return Ok(ended);
        }
    }
    Ok(Ended::Steps)
}
