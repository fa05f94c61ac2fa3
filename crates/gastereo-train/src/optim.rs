//! The optimizers, exactly as PyTorch's `torch.optim.Adam` (no AMSGrad, no weight decay) and
//! `torch.optim.SGD` (momentum, no dampening), in f32 on the host: the update order is fixed, so a
//! run resumed from a checkpoint continues bit-identically.

use gastereo_core::{Error, Result, Tensor};
use std::collections::HashMap;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    Adam { beta1: f32, beta2: f32, eps: f32 },
    Sgd { momentum: f32 },
}

impl Kind {
    /// The official settings: β 0.9 / 0.999, ε 1e-8.
    pub const ADAM: Kind = Kind::Adam { beta1: 0.9, beta2: 0.999, eps: 1e-8 };
}

/// An optimizer's state: its step count and, per parameter, its moment buffers (Adam: the first
/// and second moments; SGD: the momentum buffer).
#[derive(Clone, Debug)]
pub struct Optimizer {
    pub kind: Kind,
    pub step: u64,
    pub buffers: HashMap<String, Vec<Tensor>>,
}

impl Optimizer {
    pub fn new(kind: Kind) -> Optimizer {
        Optimizer { kind, step: 0, buffers: HashMap::new() }
    }

    /// One step at learning rate `lr`: every weight with a gradient moves; the others (not in the
    /// graph, as PyTorch's parameters whose gradient is None) keep their values and buffers.
    pub fn update(
        &mut self,
        weights: &mut HashMap<String, Tensor>,
        grads: &HashMap<String, Tensor>,
        lr: f32,
    ) -> Result<()> {
        self.step += 1;
        let t = self.step as i32;
        let mut names: Vec<&String> = grads.keys().collect();
        names.sort();
        for name in names {
            let g = &grads[name];
            let w = weights
                .get_mut(name)
                .ok_or_else(|| Error::Invalid(format!("a gradient for {name}, which is not a weight")))?;
            if w.shape() != g.shape() {
                return Err(Error::shape(
                    "optimizer",
                    format!("{name} is {:?}, its gradient {:?}", w.shape(), g.shape()),
                ));
            }
            let count = match self.kind {
                Kind::Adam { .. } => 2,
                Kind::Sgd { .. } => 1,
            };
            let fresh = !self.buffers.contains_key(name);
            let bufs = self.buffers.entry(name.clone()).or_insert_with(|| vec![Tensor::zeros(g.shape()); count]);
            match self.kind {
                Kind::Adam { beta1, beta2, eps } => {
                    let (m, v) = bufs.split_at_mut(1);
                    let (m, v) = (m[0].data_mut(), v[0].data_mut());
                    let step_size = lr / (1.0 - beta1.powi(t));
                    let bias2_sqrt = (1.0 - beta2.powi(t)).sqrt();
                    for (((p, &g), m), v) in w.data_mut().iter_mut().zip(g.data()).zip(m).zip(v) {
                        // torch: exp_avg.lerp_(grad, 1 − β1); exp_avg_sq.mul_(β2).addcmul_(grad, grad, 1 − β2)
                        *m += (g - *m) * (1.0 - beta1);
                        *v = *v * beta2 + (1.0 - beta2) * g * g;
                        *p -= step_size * (*m / (v.sqrt() / bias2_sqrt + eps));
                    }
                }
                Kind::Sgd { momentum } => {
                    let buf = bufs[0].data_mut();
                    for ((p, &g), b) in w.data_mut().iter_mut().zip(g.data()).zip(buf) {
                        *b = if fresh { g } else { momentum * *b + g };
                        *p -= lr * *b;
                    }
                }
            }
        }
        Ok(())
    }
}

/// A step schedule: the base rate times the factor of every drop at or before the step.
#[derive(Clone, Debug, PartialEq)]
pub struct Schedule {
    pub base: f32,
    /// (step, factor), applied once the step count reaches `step`.
    pub drops: Vec<(u64, f32)>,
}

impl Schedule {
    /// The rate of step `step` (1-based).
    pub fn at(&self, step: u64) -> f32 {
        self.drops.iter().filter(|&&(s, _)| step > s).fold(self.base, |lr, &(_, f)| lr * f)
    }
}
