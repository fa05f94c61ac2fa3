//! `gastereo devices`: where models can run.

use gastereo_core::Result;

pub fn run() -> Result<()> {
    let found = gastereo_gpu::adapters();
    if found.is_empty() {
        println!("no GPU adapter (on Linux without a GPU, mesa-vulkan-drivers adds lavapipe)");
    }
    for a in found {
        println!(
            "--device gpu   {}  ({:?}, {:?}, driver {} {})",
            a.name, a.device_type, a.backend, a.driver, a.driver_info
        );
    }
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("--device cpu   native CPU backend, {threads} threads (--threads N for fewer)");
    println!("--device ref   CPU reference, 1 thread (for checking the others; slow)");
    Ok(())
}
