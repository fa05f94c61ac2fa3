//! `gastereo.adapt`: the command's `adapt` (`gastereo_adapt::job`), returning the adapted model.

use crate::errors::guarded;
use crate::model::{options, Model};
use gastereo_adapt::job::{Job, Request};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

/// Adapts the built-in model (or `model`) to the unlabeled pairs of `pairs` (a folder or a list
/// file, as `gastereo adapt --data` takes them; ground truth is never read), self-supervised, and
/// returns the adapted `Model`, written to `output` (safetensors; the run's checkpoint and log in
/// the folder beside it named as it with `.run`, which `resume=True` continues).
///
/// `progress(step, steps, loss)` is called after every step. Ctrl-C (KeyboardInterrupt) stops the
/// run after a checkpoint, then raises.
#[pyfunction]
#[pyo3(signature = (pairs, output, *, model=None, steps=None, minutes=None, lr=None, seed=0, device="auto", threads=None, precision="f32", resume=false, progress=None))]
#[allow(clippy::too_many_arguments)]
pub fn adapt(
    py: Python<'_>,
    pairs: Option<PathBuf>,
    output: PathBuf,
    model: Option<PathBuf>,
    steps: Option<u64>,
    minutes: Option<f64>,
    lr: Option<f32>,
    seed: u64,
    device: &str,
    threads: Option<usize>,
    precision: &str,
    resume: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<Model> {
    let opened = options(None, None, None, device, threads, precision)?;
    if pairs.is_none() && !resume {
        return Err(PyValueError::new_err("adapt needs the pairs to adapt on (or resume=True)"));
    }
    let defaults = Request::default();
    let request = Request {
        data: pairs,
        output: output.clone(),
        model,
        resume,
        steps: steps.unwrap_or(defaults.steps),
        minutes,
        lr: lr.unwrap_or(defaults.lr),
        seed,
        device: opened.device,
        threads: opened.threads,
        precision: opened.precision,
        ..defaults
    };
    let interrupt = AtomicBool::new(false);
    let mut raised: Option<PyErr> = None;
    py.detach(|| {
        guarded(|| {
            let mut job = Job::start(&request, &mut |_| {})?;
            let mut on_step = |l: &gastereo_train::run::StepLog, _: &gastereo_adapt::loss::Loss| {
                Python::attach(|py| {
                    let called = match &progress {
                        Some(f) => f.call1(py, (l.step, request.steps, l.loss)).map(|_| ()),
                        None => Ok(()),
                    };
                    if let Err(e) = called.and_then(|_| py.check_signals()) {
                        raised.get_or_insert(e);
                        interrupt.store(true, Ordering::SeqCst);
                    }
                })
            };
            job.run(&interrupt, &mut on_step).map(|_| ())
        })
    })?;
    if let Some(e) = raised {
        return Err(e);
    }
    Model::new(py, Some(output), None, None, device, threads, precision)
}
