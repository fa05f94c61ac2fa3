//! One test suite for every backend: each op of [`Kernels`], forward and backward, and each fused
//! op, as a small graph on seeded inputs of odd sizes, run by the backend (with the fusions it
//! asks for) and by the CPU reference (plain), and compared. A backend crate runs it from its
//! own tests (`cargo test -p gastereo-cpu`, `-p gastereo-gpu`).

mod cases;
mod synchronized;

use gastereo_core::fusion::{rewrite, Fusions};
use gastereo_core::graph::Graph;
use gastereo_core::kernels::Kernels;
use gastereo_core::{interpreter, Result, Tensor};
use gastereo_ref::kernels::RefKernels;
use std::collections::HashMap;

/// One graph to run on both sides, and how close the backend must come: |got − want| ≤
/// `tolerance` · (1 + |want|).
pub struct Case {
    pub name: String,
    pub graph: Graph,
    pub feeds: HashMap<String, Tensor>,
    pub tolerance: f32,
}

/// A backend as the suite drives it: its kernels, the rewrites it runs graphs with, and the
/// moves of host tensors to it and back.
pub struct Backend<'a, K: Kernels> {
    pub kernels: K,
    pub fusions: Fusions,
    pub upload: &'a (dyn Fn(&Tensor) -> Result<K::Tensor> + Sync),
    pub download: &'a (dyn Fn(&K::Tensor) -> Result<Tensor> + Sync),
}

/// The largest error of `got` against `want`, in units of the tolerance's scale (1 + |want|).
fn error(got: &Tensor, want: &Tensor) -> f32 {
    got.data().iter().zip(want.data()).map(|(g, w)| (g - w).abs() / (1.0 + w.abs())).fold(0.0, f32::max)
}

/// Runs `case` on the reference and on `backend`; says how they differ, if they do.
fn check<K: Kernels>(backend: &mut Backend<K>, case: &Case) -> Result<Option<String>> {
    let plain = rewrite(&case.graph, Fusions::NONE);
    let want = interpreter::run(&mut RefKernels::<f32>::default(), &plain, &case.feeds, &mut |_, _, _| Ok(()))?;
    let plan = rewrite(&case.graph, backend.fusions);
    let feeds =
        case.feeds.iter().map(|(k, t)| Ok((k.clone(), (backend.upload)(t)?))).collect::<Result<HashMap<_, _>>>()?;
    let got = interpreter::run(&mut backend.kernels, &plan, &feeds, &mut |_, _, _| Ok(()))?;
    let mut worst = 0.0f32;
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        let g = (backend.download)(g)?;
        if g.shape() != w.shape() {
            return Ok(Some(format!("{}: output {k} is {:?}, the reference's {:?}", case.name, g.shape(), w.shape())));
        }
        worst = worst.max(error(&g, w));
    }
    println!("BACKENDCHECK {}: max error {worst:.2e} (tolerance {:.0e})", case.name, case.tolerance);
    Ok((worst > case.tolerance || worst.is_nan())
        .then(|| format!("{}: error {worst:.2e} > {:.0e}", case.name, case.tolerance)))
}

/// Runs every case on `backend`; returns the failures (a case that cannot run is one).
/// Runs every case on `backend`, and the synchronized kernels of a data-parallel run; returns the
/// failures (a case that cannot run is one).
pub fn run_all<K: Kernels>(backend: &mut Backend<K>) -> Vec<String> {
    let mut failures: Vec<String> = cases::all()
        .iter()
        .filter_map(|case| check(backend, case).unwrap_or_else(|e| Some(format!("{}: {e}", case.name))))
        .collect();
    failures.extend(synchronized::check(backend).unwrap_or_else(|e| Some(format!("synchronized kernels: {e}"))));
    failures
}
