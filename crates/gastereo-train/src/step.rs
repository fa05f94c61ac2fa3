//! One training step on any executor: forward, the official loss and backward as one graph, then
//! the optimizer on the host. In a data-parallel run (a [`collective`] installed) each rank
//! passes its share of the batch; the losses, the gradients and the running statistics are then
//! made the whole batch's, the same on every rank, before the update.

use crate::autodiff::TrainGraph;
use crate::optim::Optimizer;
use gastereo_core::{collective, Error, Executor, Result, Tensor};
use std::collections::HashMap;

/// Standardized, cropped images (N, 3, H, W) and the ground truth (N, H, W).
#[derive(Clone, Debug)]
pub struct Batch {
    pub left: Tensor,
    pub right: Tensor,
    pub target: Tensor,
}

/// What one forward and backward pass gave.
#[derive(Clone, Debug)]
pub struct Pass {
    /// Σ weight · loss over the heads.
    pub loss: f64,
    /// Each head's loss, the inference head last.
    pub terms: Vec<f64>,
    /// The inference head's end-point error over valid pixels (NaN with none), of every rank's
    /// batch in a data-parallel run.
    pub epe: f64,
    pub grads: HashMap<String, Tensor>,
    /// The running statistics after the batch.
    pub running: HashMap<String, Tensor>,
}

/// Σ|d − gt| and the count of the pixels the loss counts (0 < gt < max_disp).
fn errors(disp: &Tensor, target: &Tensor, max_disp: f64) -> (f64, f64) {
    disp.data().iter().zip(target.data()).fold((0.0, 0.0), |(s, c), (&d, &t)| {
        if t > 0.0 && (t as f64) < max_disp {
            (s + (d - t).abs() as f64, c + 1.0)
        } else {
            (s, c)
        }
    })
}

/// Forward and backward of `batch` with the executor's loaded weights.
pub fn pass(exec: &mut dyn Executor, tg: &TrainGraph, batch: &Batch, max_disp: f64) -> Result<Pass> {
    let inputs = HashMap::from([
        ("left".to_string(), batch.left.clone()),
        ("right".to_string(), batch.right.clone()),
        ("target".to_string(), batch.target.clone()),
    ]);
    let mut out: Vec<Option<Tensor>> = exec.run(&tg.graph, &inputs, None)?.into_iter().map(Some).collect();
    let mut take = |k: usize| out[k].take().expect("each output is read once");
    let mut terms: Vec<f64> = tg.heads.iter().map(|h| take(h.loss).data()[0] as f64).collect();
    let last = tg.heads.last().expect("a model has a head");
    let (sum, count) = errors(&take(last.disparity), &batch.target, max_disp);
    // Each rank's loss terms are its share of the whole batch's (its sum over all ranks' count).
    terms.extend([sum, count]);
    collective::sum(&mut terms);
    let (sum, count) = (terms[terms.len() - 2], terms[terms.len() - 1]);
    terms.truncate(tg.heads.len());
    let loss = tg.heads.iter().zip(&terms).map(|(h, l)| h.weight * l).sum();
    let epe = sum / count;
    let grads = tg.grads.iter().map(|(n, k)| (n.clone(), take(*k))).collect();
    let running = tg.running.iter().map(|(n, k)| (n.clone(), take(*k))).collect();
    Ok(Pass { loss, terms, epe, grads, running })
}

/// The mean loss, its terms and the EPE of a step's passes.
#[derive(Clone, Debug)]
pub struct StepReport {
    pub loss: f64,
    pub terms: Vec<f64>,
    pub epe: f64,
    /// In a data-parallel run, the seconds of the gradients' all-reduce (and the running
    /// statistics' broadcast).
    pub gradients_seconds: Option<f64>,
}

/// One optimizer step at rate `lr` over `batches` (gradient accumulation: the gradients are
/// averaged; each pass updates the running statistics in turn, as PyTorch's forwards do). A loss
/// that is not finite leaves `weights` and `opt` untouched and is an error.
pub fn step(
    exec: &mut dyn Executor,
    tg: &TrainGraph,
    batches: &[Batch],
    weights: &mut HashMap<String, Tensor>,
    opt: &mut Optimizer,
    lr: f32,
    max_disp: f64,
) -> Result<StepReport> {
    let mut grads: HashMap<String, Tensor> = HashMap::new();
    let mut running: HashMap<String, Tensor> = HashMap::new();
    let mut reports: Vec<StepReport> = Vec::new();
    for batch in batches {
        let mut current = weights.clone();
        current.extend(running.drain());
        exec.load(&current)?;
        let p = pass(exec, tg, batch, max_disp)?;
        if !p.loss.is_finite() {
            return Err(Error::Invalid(format!("the loss is {} (terms {:?})", p.loss, p.terms)));
        }
        for (name, g) in p.grads {
            match grads.get_mut(&name) {
                Some(sum) => sum.data_mut().iter_mut().zip(g.data()).for_each(|(s, v)| *s += v),
                None => {
                    grads.insert(name, g);
                }
            }
        }
        running = p.running;
        reports.push(StepReport { loss: p.loss, terms: p.terms, epe: p.epe, gradients_seconds: None });
    }
    let gradients_seconds = collective::current().map(|c| {
        let before = c.seconds();
        all_ranks(c.as_ref(), &mut grads, &mut running);
        c.seconds() - before
    });
    let k = batches.len() as f32;
    if batches.len() > 1 {
        grads.values_mut().for_each(|g| g.data_mut().iter_mut().for_each(|v| *v /= k));
    }
    opt.update(weights, &grads, lr)?;
    weights.extend(running);
    let mean = |f: &dyn Fn(&StepReport) -> f64| reports.iter().map(f).sum::<f64>() / reports.len() as f64;
    let terms = (0..reports[0].terms.len()).map(|t| mean(&|r| r.terms[t])).collect();
    Ok(StepReport { loss: mean(&|r| r.loss), terms, epe: mean(&|r| r.epe), gradients_seconds })
}

/// Floats per all-reduce of the gradients: large messages run at the network's rate, and a
/// bucket this size (16 MB) bounds the copy the reduction needs.
const BUCKET: usize = 1 << 22;

/// The gradients summed over the ranks and rank 0's running statistics (each rank's are alike to
/// a rounding, and the same backend gives the same bits; a rank on another backend might not),
/// in name order, so that every rank updates the same weights the same way.
fn all_ranks(
    c: &dyn collective::Collective,
    grads: &mut HashMap<String, Tensor>,
    running: &mut HashMap<String, Tensor>,
) {
    let mut flat = flatten(grads);
    flat.chunks_mut(BUCKET).for_each(|bucket| c.sum_f32(bucket));
    scatter(&flat, grads);
    let mut flat = flatten(running);
    c.broadcast_f32(&mut flat);
    scatter(&flat, running);
}

fn sorted_names(tensors: &HashMap<String, Tensor>) -> Vec<String> {
    let mut names: Vec<String> = tensors.keys().cloned().collect();
    names.sort();
    names
}

/// The tensors' values end to end, in name order.
fn flatten(tensors: &HashMap<String, Tensor>) -> Vec<f32> {
    sorted_names(tensors).iter().flat_map(|n| tensors[n].data().iter().copied()).collect()
}

/// Writes `flat` back into `tensors`, in name order.
fn scatter(flat: &[f32], tensors: &mut HashMap<String, Tensor>) {
    let mut at = 0;
    for name in sorted_names(tensors) {
        let t = tensors.get_mut(&name).expect("listed");
        let n = t.numel();
        t.data_mut().copy_from_slice(&flat[at..at + n]);
        at += n;
    }
}
