//! The training loop: batches from the background loader, one optimizer step each (of
//! `accumulate` passes), a line of `log.jsonl` per step and a checkpoint every `save_every` steps,
//! at the end and on interruption. In a data-parallel run (a [`collective`] installed) every rank
//! runs it on its share of each batch; rank 0 alone writes, and the ranks stop together.

use crate::autodiff::with_backward;
use crate::checkpoint::State;
use crate::step::{step, Batch};
use gastereo_core::{collective, Error, Executor, Result, Tensor};
use gastereo_data::loader::{Loader, Plan};
use gastereo_data::{Dataset, Sample};
use gastereo_models::ganet;
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// One step as logged.
#[derive(Clone, Debug)]
pub struct StepLog {
    pub step: u64,
    pub loss: f64,
    pub terms: Vec<f64>,
    pub epe: f64,
    pub lr: f32,
    pub seconds: f64,
    /// In a data-parallel run, the step's seconds in collective calls (waiting for the other
    /// ranks included), and of those the gradients' all-reduce.
    pub communication: Option<(f64, f64)>,
}

impl StepLog {
    pub fn json(&self) -> String {
        let num = |v: f64| if v.is_finite() { format!("{v}") } else { "null".into() };
        let terms: Vec<String> = self.terms.iter().map(|&t| num(t)).collect();
        let communication = self
            .communication
            .map(|(all, gradients)| format!(",\"communication\":{all:.3},\"gradients\":{gradients:.4}"))
            .unwrap_or_default();
        format!(
            "{{\"step\":{},\"loss\":{},\"terms\":[{}],\"epe\":{},\"lr\":{},\"seconds\":{:.3}{communication}}}",
            self.step,
            num(self.loss),
            terms.join(","),
            num(self.epe),
            self.lr,
            self.seconds
        )
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    Finished,
    Interrupted,
}

/// Samples (standardized and cropped) as a batch.
pub fn batch_of(samples: &[Sample]) -> Batch {
    let (n, h, w) = (samples.len(), samples[0].height, samples[0].width);
    let cat = |f: &dyn Fn(&Sample) -> &[f32]| samples.iter().flat_map(|s| f(s).iter().copied()).collect::<Vec<f32>>();
    Batch {
        left: Tensor::from_vec(&[n, 3, h, w], cat(&|s| &s.left)),
        right: Tensor::from_vec(&[n, 3, h, w], cat(&|s| &s.right)),
        target: Tensor::from_vec(&[n, h, w], cat(&|s| &s.disp)),
    }
}

/// Keeps the lines of `log.jsonl` up to `step` (a run stopped between a log line and its
/// checkpoint logged steps it will redo).
pub fn trim_log(path: &Path, step: u64) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(()) };
    let keep: String = text
        .lines()
        .filter(|l| {
            let s = l.strip_prefix("{\"step\":").and_then(|r| r.split(',').next()).and_then(|s| s.parse::<u64>().ok());
            s.is_some_and(|s| s <= step)
        })
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(path, keep).map_err(|e| Error::file(path, e))
}

/// Whether any rank's flag is set (this one's alone in a single process).
fn any_rank(flag: bool) -> bool {
    let mut v = [flag as u8 as f64];
    collective::sum(&mut v);
    v[0] > 0.0
}

/// Trains `state` on `exec` until its step count reaches `steps`, writing into `dir`; stops early
/// (after a checkpoint) once `interrupt` is set, on any rank. `on_step` sees every step; `on_save`
/// runs after every checkpoint (rank 0's). A loss that is not finite stops the run with an error
/// naming the step and leaves the last checkpoint as it was.
#[allow(clippy::too_many_arguments)]
pub fn train(
    exec: &mut dyn Executor,
    state: &mut State,
    dataset: Arc<dyn Dataset>,
    dir: &Path,
    steps: u64,
    interrupt: &AtomicBool,
    on_step: &mut dyn FnMut(&StepLog),
    on_save: &mut dyn FnMut(&State) -> Result<()>,
) -> Result<Stop> {
    let s = state.settings.clone();
    let ranks = collective::current();
    let share = ranks.as_ref().map_or((0, 1), |c| (c.rank(), c.ranks()));
    if !s.batch.is_multiple_of(share.1) {
        return Err(Error::Invalid(format!("--batch {} is not a multiple of the {} ranks", s.batch, share.1)));
    }
    let writes = share.0 == 0;
    let (h, w) = s.crop;
    let forward = ganet::build_training(s.arch, s.max_disp, s.batch / share.1, h, w)?;
    let tg = with_backward(forward, s.max_disp as f64)?;
    let log_path = dir.join("log.jsonl");
    let done = state.optimizer.step;
    let mut log = match writes {
        true => {
            trim_log(&log_path, done)?;
            let file = std::fs::OpenOptions::new().create(true).append(true).open(&log_path);
            Some(file.map_err(|e| Error::file(&log_path, e))?)
        }
        false => None,
    };
    let k = s.accumulate.max(1) as u64;
    let plan = Plan { batch: s.batch, crop: s.crop, seed: s.seed, augment: s.augment, share };
    let mut loader = Loader::start(dataset, plan, done * k + 1, 2);
    for n in done + 1..=steps {
        let started = std::time::Instant::now();
        let waited = ranks.as_ref().map(|c| c.seconds());
        let batches: Vec<Batch> = (0..k).map(|_| loader.next_batch().map(|b| batch_of(&b))).collect::<Result<_>>()?;
        let lr = s.lr.at(n);
        let report = step(exec, &tg, &batches, &mut state.weights, &mut state.optimizer, lr, s.max_disp as f64)
            .map_err(|e| Error::Invalid(format!("step {n}: {e}; the last checkpoint in {} is kept", dir.display())))?;
        let entry = StepLog {
            step: n,
            loss: report.loss,
            terms: report.terms,
            epe: report.epe,
            lr,
            seconds: started.elapsed().as_secs_f64(),
            communication: ranks
                .as_ref()
                .zip(waited)
                .map(|(c, before)| (c.seconds() - before, report.gradients_seconds.unwrap_or(0.0))),
        };
        if let Some(log) = log.as_mut() {
            writeln!(log, "{}", entry.json()).map_err(|e| Error::file(&log_path, e))?;
        }
        on_step(&entry);
        let stop = any_rank(interrupt.load(Ordering::SeqCst));
        if writes && (stop || n == steps || n % s.save_every.max(1) == 0) {
            state.save(dir)?;
            on_save(state)?;
        }
        if stop {
            return Ok(Stop::Interrupted);
        }
    }
    Ok(Stop::Finished)
}
