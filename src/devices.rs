//! `gastereo devices`: where models can run.

use gastereo_core::Result;
use gastereo_infer::devices::devices;
use gastereo_infer::Device;

pub fn run() -> Result<()> {
    let found = devices();
    if !found.iter().any(|d| d.device == Device::Gpu) {
        println!("no GPU adapter (on Linux without a GPU, mesa-vulkan-drivers adds lavapipe)");
    }
    for d in found {
        match (d.device, d.threads) {
            (Device::Gpu, _) => println!("--device gpu   {}  ({}, {}, driver {})", d.name, d.kind, d.backend, d.driver),
            (Device::Cpu, Some(n)) => {
                println!("--device cpu   {}, {n} threads (--threads N for fewer)", d.name);
                match gastereo_cpu::bf16::native() {
                    true => println!("               --precision bf16: in hardware (AVX-512 BF16)"),
                    false => println!("               --precision bf16: emulated (no AVX-512 BF16, or GASTEREO_PORTABLE_BF16 set): slower than f32"),
                }
            }
            _ => println!("--device ref   {}, 1 thread (for checking the others; slow)", d.name),
        }
    }
    Ok(())
}
