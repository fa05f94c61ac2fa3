//! The kernels that sum over the ranks of a data-parallel run: batch norm in training (the
//! official `sync_bn`: statistics, and the input's gradient, over the global batch) and the
//! loss (its mean over every rank's valid pixels). Under [`Mirror`], two simulated ranks that
//! hold the same batch, each must compute what the reference computes on that batch twice over:
//! the same output and statistics, half the loss, half γ's and β's gradients (this rank's share).

use crate::{error, Backend};
use gastereo_core::collective::{self, Mirror};
use gastereo_core::fusion::{rewrite, Fusions};
use gastereo_core::graph::Graph;
use gastereo_core::kernels::Kernels;
use gastereo_core::ops::Op;
use gastereo_core::{interpreter, BatchNormParams, Result, SeededRng, Tensor};
use gastereo_ref::kernels::RefKernels;
use std::collections::HashMap;
use std::sync::Arc;

const BN: BatchNormParams = BatchNormParams { eps: 1e-5, momentum: 0.1 };
const MAX_DISP: f64 = 8.0;
const TOL: f32 = 1e-4;

/// The inputs with a batch axis, each sample's shape and its range: x and its output gradient
/// (N, 3, 4, 5), prediction and target (N, 4, 5).
const BATCHED: [(&str, &[usize], f32, f32); 4] = [
    ("x", &[3, 4, 5], -1.0, 1.0),
    ("gy", &[3, 4, 5], -1.0, 1.0),
    ("pred", &[4, 5], 0.0, 10.0),
    ("target", &[4, 5], -2.0, 12.0),
];

fn batch_of(n: usize, sample: &[usize]) -> Vec<usize> {
    [&[n], sample].concat()
}

/// Batch norm forward and backward and the loss and its gradient, for a batch of `n`: outputs
/// y, running mean, running var, gx, gγ, gβ, [loss, count], gpred.
fn graph(n: usize) -> Graph {
    let mut g = Graph::default();
    let [x, gy, pred, target] = BATCHED.map(|(name, sample, _, _)| g.input(name, &batch_of(n, sample)));
    let stats = ["weight", "bias", "running_mean", "running_var"].map(|name| g.input(name, &[3]));
    let [y, mean, var] = g.batch_norm_train(x, stats, BN).expect("valid shapes");
    let grads = g.gradient(
        Op::BatchNormTrainBackward(BN),
        &[x, stats[0], stats[1], stats[2], stats[3], gy],
        vec![vec![n, 3, 4, 5], vec![3], vec![3]],
    );
    let loss = g.smooth_l1(pred, target, MAX_DISP).expect("same shapes");
    let gpred = g.gradient(
        Op::SmoothL1Backward { max_disp: MAX_DISP, weight: 0.7 },
        &[pred, target, loss],
        vec![vec![n, 4, 5]],
    );
    g.set_outputs(&[[y, mean, var].as_slice(), &grads, &[loss], &gpred].concat());
    g
}

/// Seeded feeds for a batch of 2, and the same batch twice over.
fn feeds() -> (HashMap<String, Tensor>, HashMap<String, Tensor>) {
    let mut rng = SeededRng::new(31);
    let (mut one, mut twice) = (HashMap::new(), HashMap::new());
    for (name, sample, lo, hi) in BATCHED {
        let t = rng.uniform(&batch_of(2, sample), lo, hi);
        twice.insert(name.to_string(), Tensor::from_vec(&batch_of(4, sample), [t.data(), t.data()].concat()));
        one.insert(name.to_string(), t);
    }
    for (name, lo, hi) in
        [("weight", 0.5, 1.5), ("bias", -0.5, 0.5), ("running_mean", -0.5, 0.5), ("running_var", 0.5, 2.0)]
    {
        let t = rng.uniform(&[3], lo, hi);
        one.insert(name.to_string(), t.clone());
        twice.insert(name.to_string(), t);
    }
    (one, twice)
}

/// What rank 0 of the mirrored run must get, from the reference's outputs on the doubled batch.
fn expected(twice: Vec<Tensor>) -> Vec<Tensor> {
    let first_half =
        |t: &Tensor| Tensor::from_vec(&batch_of(t.shape()[0] / 2, &t.shape()[1..]), t.data()[..t.numel() / 2].to_vec());
    let halved = |t: &Tensor| Tensor::from_vec(t.shape(), t.data().iter().map(|v| v / 2.0).collect());
    let loss = Tensor::from_vec(&[2], vec![twice[6].data()[0] / 2.0, twice[6].data()[1]]);
    vec![
        first_half(&twice[0]),
        twice[1].clone(),
        twice[2].clone(),
        first_half(&twice[3]),
        halved(&twice[4]),
        halved(&twice[5]),
        loss,
        first_half(&twice[7]),
    ]
}

const NAMES: [&str; 8] = ["y", "running mean", "running var", "gx", "gγ", "gβ", "loss", "gpred"];

/// The lengths of the sums the reference takes under [`Mirror`] on the graph of a batch of 2.
fn reference_sums() -> Result<Vec<usize>> {
    let (one, _) = feeds();
    let mirror = Arc::new(Mirror::new(2));
    let _on = collective::install(mirror.clone());
    interpreter::run(&mut RefKernels::<f32>::default(), &rewrite(&graph(2), Fusions::NONE), &one, &mut |_, _, _| {
        Ok(())
    })?;
    let lengths = mirror.lengths.lock().expect("not poisoned").clone();
    Ok(lengths)
}

/// Runs the mirrored batch on `backend`; says how it differs, if it does.
pub(crate) fn check<K: Kernels>(backend: &mut Backend<K>) -> Result<Option<String>> {
    let (one, twice) = feeds();
    let plain = rewrite(&graph(4), Fusions::NONE);
    let reference = interpreter::run(&mut RefKernels::<f32>::default(), &plain, &twice, &mut |_, _, _| Ok(()))?;
    let want = expected(reference);
    let mirror = Arc::new(Mirror::new(2));
    let got = {
        let _on = collective::install(mirror.clone());
        let plan = rewrite(&graph(2), backend.fusions);
        let feeds =
            one.iter().map(|(k, t)| Ok((k.clone(), (backend.upload)(t)?))).collect::<Result<HashMap<_, _>>>()?;
        let out = interpreter::run(&mut backend.kernels, &plan, &feeds, &mut |_, _, _| Ok(()))?;
        out.iter().map(|t| (backend.download)(t)).collect::<Result<Vec<_>>>()?
    };
    let sums = mirror.lengths.lock().expect("not poisoned").clone();
    if sums.is_empty() {
        return Ok(Some("synchronized kernels: no sum went through the collective".into()));
    }
    let reference = reference_sums()?;
    if sums != reference {
        return Ok(Some(format!("synchronized kernels: sums of lengths {sums:?}, the reference's {reference:?}")));
    }
    let calls = sums.len();
    let mut worst = (0.0f32, "");
    for ((g, w), name) in got.iter().zip(&want).zip(NAMES) {
        if g.shape() != w.shape() {
            return Ok(Some(format!("synchronized {name}: {:?}, expected {:?}", g.shape(), w.shape())));
        }
        let e = error(g, w);
        if e > worst.0 || e.is_nan() {
            worst = (e, name);
        }
    }
    println!("BACKENDCHECK synchronized batch norm and loss ({calls} sums): max error {:.2e} ({})", worst.0, worst.1);
    Ok((worst.0 > TOL || worst.0.is_nan())
        .then(|| format!("synchronized batch norm and loss: {} error {:.2e} > {TOL:.0e}", worst.1, worst.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_synchronizes_as_on_the_whole_batch() {
        let same = |t: &Tensor| -> Result<Tensor> { Ok(t.clone()) };
        let mut backend =
            Backend { kernels: RefKernels::<f32>::default(), fusions: Fusions::NONE, upload: &same, download: &same };
        assert_eq!(check(&mut backend).unwrap(), None);
    }
}
