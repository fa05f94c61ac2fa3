//! Kernel benchmarks: conv3d (forward; also in bindings of 3 channels) and SGA (forward, four directions), timed with GPU
//! timestamps where the adapter has them (wall clock otherwise), with the adapter's name.
//!
//!     cargo bench --bench kernels                   # small shapes, fine on lavapipe
//!     GASTEREO_BENCH=kitti cargo bench --bench kernels   # GA-Net-deep's shapes at 384×1248

use gastereo_core::{ConvParams, SeededRng};
use gastereo_gpu::{conv, sga, Gpu, GpuOptions};
use std::time::Instant;

struct Shapes {
    label: &'static str,
    /// conv3d input (N, C, D, H, W) and output channels.
    conv: [usize; 5],
    conv_out: usize,
    /// SGA cost (N, C, D, H, W).
    sga: [usize; 5],
    samples: usize,
}

fn shapes() -> Shapes {
    match std::env::var("GASTEREO_BENCH").as_deref() {
        // The 1/3-resolution stage of GA-Net-deep at 384×1248: 32 channels, 65 disparities, 128×416.
        Ok("kitti") => Shapes {
            label: "kitti 384x1248, 1/3 scale",
            conv: [1, 32, 65, 128, 416],
            conv_out: 32,
            sga: [1, 32, 65, 128, 416],
            samples: 20,
        },
        _ => Shapes { label: "small", conv: [1, 32, 17, 32, 64], conv_out: 32, sga: [1, 8, 33, 32, 64], samples: 15 },
    }
}

/// Median seconds of `samples` runs of `work` after two warm-ups.
fn time(gpu: &Gpu, samples: usize, mut work: impl FnMut()) -> (f64, &'static str) {
    for _ in 0..2 {
        work();
        gpu.finish().unwrap();
    }
    let mut seconds = Vec::new();
    let mut clock = "GPU timestamps";
    for _ in 0..samples {
        if gpu.start_timing() {
            work();
            seconds.push(gpu.stop_timing().unwrap().seconds);
        } else {
            clock = "wall clock";
            let t = Instant::now();
            work();
            gpu.finish().unwrap();
            seconds.push(t.elapsed().as_secs_f64());
        }
    }
    seconds.sort_by(f64::total_cmp);
    (seconds[seconds.len() / 2], clock)
}

fn main() {
    let gpu = Gpu::new(&GpuOptions::default()).expect("a GPU adapter");
    let s = shapes();
    println!("adapter: {} ({:?}, {:?}); shapes: {}", gpu.name(), gpu.info().device_type, gpu.info().backend, s.label);
    let mut rng = SeededRng::new(1);

    let [n, c, d, h, w] = s.conv;
    let x = gpu.upload(&rng.uniform(&s.conv, -1.0, 1.0)).unwrap();
    let wt = gpu.upload(&rng.uniform(&[s.conv_out, c, 3, 3, 3], -0.1, 0.1)).unwrap();
    let p = ConvParams::conv3d(1, 1);
    let flops = 2.0 * (n * s.conv_out * c * 27 * d * h * w) as f64;
    let (secs, clock) = time(&gpu, s.samples, || drop(conv::conv(&gpu, &x, &wt, p).unwrap()));
    println!(
        "conv3d {:?} -> {} ch, k3 s1 p1: {:.3} ms, {:.1} GFLOP/s ({clock}, median of {})",
        s.conv,
        s.conv_out,
        secs * 1e3,
        flops / secs * 1e-9,
        s.samples
    );
    // The same with bindings of 3 channels, as GA-Net's 1/3-scale volumes at Middlebury size get
    // on 128 MiB bindings: chunks of 3 output × 3 input channels.
    let slab = (d * h * w * 4) as u64;
    let narrow = Gpu::new(&GpuOptions { max_binding_bytes: Some(3 * slab), ..Default::default() }).unwrap();
    let (xn, wn) =
        (narrow.upload(&gpu.download(&x).unwrap()).unwrap(), narrow.upload(&gpu.download(&wt).unwrap()).unwrap());
    let (secs, clock) = time(&narrow, s.samples, || drop(conv::conv(&narrow, &xn, &wn, p).unwrap()));
    println!(
        "conv3d, same, in 3-channel bindings: {:.3} ms, {:.1} GFLOP/s ({clock}, median of {})",
        secs * 1e3,
        flops / secs * 1e-9,
        s.samples
    );
    let [n, c, d, h, w] = s.sga;
    let cost = gpu.upload(&rng.uniform(&s.sga, -1.0, 1.0)).unwrap();
    let guidance = gpu.upload(&rng.uniform(&[n, 20 * c, h, w], -0.2, 0.2)).unwrap();
    let (secs, clock) = time(&gpu, s.samples, || drop(sga::sga(&gpu, &cost, &guidance).unwrap()));
    // Per direction: the cost read, the running max read and written, the mask written, 5 weights.
    let bytes = 4.0 * 4.0 * (n * c * h * w) as f64 * (4.0 * d as f64 + 5.0);
    println!(
        "sga {:?}, 4 directions: {:.3} ms, {:.1} GB/s effective ({clock}, median of {})",
        s.sga,
        secs * 1e3,
        bytes / secs * 1e-9,
        s.samples
    );
}
