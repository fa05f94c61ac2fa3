//! The one interface every backend offers: weights kept on the device, a graph run forward. The
//! engine (and the trainer) hold one `Box<dyn Executor>`, whichever backend it is.

use crate::graph::Graph;
use crate::{Result, Tensor};
use std::collections::HashMap;
use std::future::Future;
use std::pin::Pin;

/// A run's result as a future: see [`Executor::run_async`].
pub type Running<'a> = Pin<Box<dyn Future<Output = Result<Vec<Tensor>>> + 'a>>;

/// Told the fraction of a run's FLOPs done (0…1) as the work completes.
pub type Progress<'a> = dyn FnMut(f64) + Send + 'a;

pub trait Executor: Send {
    /// Where it runs: "NVIDIA H100 …", "llvmpipe (…)", "native CPU (2 threads)", "CPU reference".
    fn name(&self) -> String;

    /// Keeps `weights` (by the graph's parameter names) for every later run.
    fn load(&mut self, weights: &HashMap<String, Tensor>) -> Result<()>;

    /// Runs `graph` on `inputs` and the loaded weights; `progress` is told the fraction of the
    /// graph's FLOPs done (0…1) as the work completes.
    fn run(
        &mut self,
        graph: &Graph,
        inputs: &HashMap<String, Tensor>,
        progress: Option<&mut Progress<'_>>,
    ) -> Result<Vec<Tensor>>;

    /// [`Executor::run`] for hosts that must not block while the device works (a browser, whose
    /// GPU results arrive through its event loop). Backends that compute on the calling thread
    /// return their finished result.
    fn run_async<'a>(
        &'a mut self,
        graph: &'a Graph,
        inputs: &'a HashMap<String, Tensor>,
        progress: Option<&'a mut Progress<'a>>,
    ) -> Running<'a> {
        Box::pin(std::future::ready(self.run(graph, inputs, progress)))
    }

    /// The most memory the runs have held at once so far, in bytes, where the backend knows it.
    fn peak_bytes(&self) -> Option<u64>;
}

/// Runs `f` on `weights` with a run's `inputs` added, then takes the inputs out again: the
/// weights stay loaded between runs, the inputs are each run's own.
pub fn with_inputs<T, R>(
    weights: &mut HashMap<String, T>,
    inputs: Vec<(String, T)>,
    f: impl FnOnce(&HashMap<String, T>) -> R,
) -> R {
    let names: Vec<String> = inputs.iter().map(|(k, _)| k.clone()).collect();
    weights.extend(inputs);
    let out = f(weights);
    for k in &names {
        weights.remove(k);
    }
    out
}
