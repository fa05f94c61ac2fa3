//! The backend suite (`gastereo-backend-tests`) on the native CPU backend, with every fusion, on
//! 1 and 3 threads.

use gastereo_backend_tests::{run_all, Backend};
use gastereo_core::fusion::Fusions;
use gastereo_core::{Result, Tensor};
use gastereo_cpu::kernels::CpuKernels;
use gastereo_cpu::Cpu;

#[test]
fn every_op_and_fusion_matches_the_reference() {
    let same = |t: &Tensor| -> Result<Tensor> { Ok(t.clone()) };
    for threads in [1, 3] {
        let mut backend = Backend { kernels: CpuKernels, fusions: Fusions::ALL, upload: &same, download: &same };
        let failures = Cpu::new(threads).install(|| run_all(&mut backend));
        assert!(failures.is_empty(), "on {threads} threads:\n{}", failures.join("\n"));
    }
}
