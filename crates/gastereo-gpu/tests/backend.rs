//! The backend suite (`gastereo-backend-tests`) on the GPU (lavapipe where there is no GPU), with
//! the fusions it computes itself, on the adapter's storage bindings and on bindings lowered to
//! 8 KiB, so that every op also runs split over bindings as on GA-Net's largest volumes.

use gastereo_backend_tests::{run_all, Backend};
use gastereo_gpu::executor::FUSIONS;
use gastereo_gpu::kernels::GpuKernels;
use gastereo_gpu::{Gpu, GpuOptions};

#[test]
fn every_op_and_fusion_matches_the_reference() {
    let validating = gastereo_gpu::runtime::validation::watch();
    for max_binding_bytes in [None, Some(8 << 10)] {
        let gpu =
            Gpu::new(&GpuOptions { max_binding_bytes, ..GpuOptions::default() }).expect("a GPU adapter (lavapipe)");
        let (upload, download) = (|t: &_| gpu.upload(t), |t: &_| gpu.download(t));
        let mut backend = Backend { kernels: GpuKernels(&gpu), fusions: FUSIONS, upload: &upload, download: &download };
        let failures = run_all(&mut backend);
        assert!(failures.is_empty(), "on {} (binding {max_binding_bytes:?}):\n{}", gpu.name(), failures.join("\n"));
        let messages = gastereo_gpu::runtime::validation::take();
        assert!(messages.is_empty(), "on {}: the validation layer reported\n{}", gpu.name(), messages.join("\n"));
        let validation = if validating { "on: no messages" } else { "off (no Khronos layer installed)" };
        println!("VALIDATION {} (binding {max_binding_bytes:?}): {validation}", gpu.name());
    }
}
