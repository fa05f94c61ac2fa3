//! Whole-model benchmark: a GA-Net architecture with deterministic weights on a random pair of
//! the given size, on the default adapter; prints the time (wall clock and GPU timestamps), the
//! peak device memory, the adapter and the slowest kernels.
//!
//!     cargo bench --bench models -- ganet-deep 384 1248      # arch, height, width (multiples of 48)

use gastereo_core::SeededRng;
use gastereo_gpu::{executor, Gpu, GpuOptions};
use gastereo_models::synthetic::synthetic_weights;
use gastereo_models::{ganet, Arch};
use std::collections::HashMap;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let arch: Arch = args.first().map_or("ganet11", |s| s.as_str()).parse().expect("an architecture");
    let dim = |i: usize, default: usize| args.get(i).map_or(default, |s| s.parse().expect("a size"));
    let (h, w) = (dim(1, 96), dim(2, 192));
    let graph = ganet::build(arch, 192, 1, h, w).expect("a valid size");
    let gpu = Gpu::new(&GpuOptions::default()).expect("a GPU adapter");
    let mut feeds: HashMap<_, _> =
        synthetic_weights(&graph, 1).into_iter().map(|(k, t)| (k, gpu.upload(&t).unwrap())).collect();
    let mut rng = SeededRng::new(2);
    for name in ["left", "right"] {
        feeds.insert(name.to_string(), gpu.upload(&rng.normal(&[1, 3, h, w], 1.0)).unwrap());
    }
    gpu.finish().unwrap();
    let timed = gpu.start_timing();
    let start = Instant::now();
    let out = executor::run(&gpu, &graph, &feeds).unwrap();
    let disp = gpu.download(&out[0]).unwrap();
    let wall = start.elapsed().as_secs_f64();
    let times = timed.then(|| gpu.stop_timing().unwrap());
    let kernels = times.as_ref().map_or("no timestamps".into(), |t| format!("{:.2} s in kernels", t.seconds));
    let finite = disp.data().iter().all(|v| v.is_finite());
    println!(
        "{arch} {w}x{h}: {wall:.2} s wall ({kernels}), peak device memory {:.2} GiB, output finite: {finite}, on {}",
        gpu.peak_bytes() as f64 / (1u64 << 30) as f64,
        gpu.name()
    );
    for (kernel, seconds, passes) in times.iter().flat_map(|t| t.by_kernel.iter().take(12)) {
        println!("  {kernel:<40} {seconds:>9.3} s  {passes:>6} passes");
    }
}
