//! Runs a [`Graph`] on the GPU. Every kernel goes into the one open command encoder, submitted when
//! a result is read back (or, to report progress, about every percent of the work); every value
//! returns its buffer to the pool after its last use, so the pool's peak is the graph's peak memory
//! for this input size.

use crate::kernels::GpuKernels;
use crate::runtime::{Gpu, GpuTensor};
use gastereo_core::executor::{with_inputs, Progress, Running};
use gastereo_core::fusion::{rewrite, Fusions};
use gastereo_core::graph::Graph;
use gastereo_core::interpreter;
use gastereo_core::{Executor, Result, Tensor};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// Evaluates `graph` with `feeds` holding its inputs and weights (already on the device) by name.
pub fn run(gpu: &Gpu, graph: &Graph, feeds: &HashMap<String, GpuTensor>) -> Result<Vec<GpuTensor>> {
    record(gpu, graph, feeds, None)
}

/// [`run`], waiting for the device and telling `progress` the fraction of the graph's FLOPs done
/// (0…1) as it goes: the work is submitted in about a hundred parts.
pub fn run_with_progress(
    gpu: &Gpu,
    graph: &Graph,
    feeds: &HashMap<String, GpuTensor>,
    progress: &mut Progress<'_>,
) -> Result<Vec<GpuTensor>> {
    let mut parts = Parts { finished: Arc::default(), told: 0.0, pending: Vec::new(), progress };
    let out = record(gpu, graph, feeds, Some(&mut parts))?;
    for index in std::mem::take(&mut parts.pending) {
        gpu.wait_for(index)?;
        parts.tell();
    }
    Ok(out)
}

/// The submissions of a run with progress. Some adapters run a submission before `submit`
/// returns (lavapipe), others long after (SwiftShader, real GPUs): each part's fraction is told
/// once it has completed, every part's, however many complete between two looks.
struct Parts<'a> {
    /// Fractions done of the parts completed and not told yet, in order (their completion
    /// callbacks push them).
    finished: Arc<Mutex<Vec<f64>>>,
    told: f64,
    pending: Vec<wgpu::SubmissionIndex>,
    progress: &'a mut Progress<'a>,
}

impl Parts<'_> {
    fn submit(&mut self, gpu: &Gpu, fraction: f64) -> Result<()> {
        let Some(index) = gpu.submit() else { return Ok(()) };
        let finished = self.finished.clone();
        gpu.when_done(move || finished.lock().unwrap_or_else(|e| e.into_inner()).push(fraction));
        self.pending.push(index);
        gpu.poll_now()?;
        self.tell();
        Ok(())
    }

    fn tell(&mut self) {
        let done = std::mem::take(&mut *self.finished.lock().unwrap_or_else(|e| e.into_inner()));
        for f in done {
            if f > self.told {
                self.told = f;
                (self.progress)(f);
            }
        }
    }
}

/// The rewrites the GPU runs graphs with: cost volumes and concatenations read by a convolution,
/// which it reads chunk by chunk (the other fusions would only run the plain ops).
pub const FUSIONS: Fusions = Fusions { sources: true, ..Fusions::NONE };

/// Records the graph's kernels (cost volumes and concatenations read by a convolution are never
/// built: see [`gastereo_core::fusion`]); with `parts`, submits whenever another percent of the
/// FLOPs is recorded.
fn record(
    gpu: &Gpu,
    graph: &Graph,
    feeds: &HashMap<String, GpuTensor>,
    mut parts: Option<&mut Parts>,
) -> Result<Vec<GpuTensor>> {
    let plan = rewrite(graph, FUSIONS);
    let last = plan.graph.nodes().len() - 1;
    let mut submitted = 0.0;
    let mut after = |_: &mut GpuKernels, i: usize, done: f64| -> Result<()> {
        if let Some(parts) = parts.as_deref_mut() {
            if done - submitted >= 0.01 || i == last {
                submitted = done;
                parts.submit(gpu, done)?;
            }
        }
        Ok(())
    };
    interpreter::run(&mut GpuKernels(gpu), &plan, feeds, &mut after)
}

/// The GPU behind the [`Executor`] interface: weights uploaded once, inputs with every run.
pub struct GpuExecutor {
    gpu: Gpu,
    weights: HashMap<String, GpuTensor>,
}

impl GpuExecutor {
    pub fn new(gpu: Gpu) -> Self {
        GpuExecutor { gpu, weights: HashMap::new() }
    }

    pub fn gpu(&self) -> &Gpu {
        &self.gpu
    }
}

impl Executor for GpuExecutor {
    fn name(&self) -> String {
        self.gpu.name().to_string()
    }

    fn load(&mut self, weights: &HashMap<String, Tensor>) -> Result<()> {
        for (k, t) in weights {
            self.weights.insert(k.clone(), self.gpu.upload(t)?);
        }
        Ok(())
    }

    fn run(
        &mut self,
        graph: &Graph,
        inputs: &HashMap<String, Tensor>,
        progress: Option<&mut Progress<'_>>,
    ) -> Result<Vec<Tensor>> {
        pollster::block_on(self.run_async(graph, inputs, progress.map(|p| p as &mut Progress)))
    }

    /// Records the graph, then awaits its results' copies (in a browser, through its event loop).
    /// With `progress` it waits for each part, which a browser cannot: it gets none there.
    fn run_async<'a>(
        &'a mut self,
        graph: &'a Graph,
        inputs: &'a HashMap<String, Tensor>,
        progress: Option<&'a mut Progress<'a>>,
    ) -> Running<'a> {
        Box::pin(async move {
            let inputs = inputs.iter().map(|(k, t)| Ok((k.clone(), self.gpu.upload(t)?))).collect::<Result<_>>()?;
            let gpu = &self.gpu;
            let outputs = with_inputs(&mut self.weights, inputs, |feeds| match progress {
                Some(p) => run_with_progress(gpu, graph, feeds, p),
                None => run(gpu, graph, feeds),
            })?;
            let mut out = Vec::with_capacity(outputs.len());
            for t in &outputs {
                out.push(self.gpu.download_async(t).await?);
            }
            Ok(out)
        })
    }

    fn peak_bytes(&self) -> Option<u64> {
        Some(self.gpu.peak_bytes())
    }
}
