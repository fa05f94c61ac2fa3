//! The native CPU backend against the machine's own ceiling: the chosen GEMM (gemm, AVX-512 where
//! the CPU has it) on 1024³, measured in the same run; every op at GA-Net-deep's KITTI shapes
//! (384×1248, max disparity 192: 1/3-scale volumes of 32 × 65 × 128 × 416), forward and backward,
//! with its time, GFLOP/s and share of that ceiling (sampled around each of its runs, and the best
//! of the whole run); whole models with frames per second and peak resident memory (each in a
//! process of its own, so that the peak is its own).
//!
//!     cargo bench --bench cpu                    # everything, on all cores
//!     cargo bench --bench cpu -- ops             # the ops only
//!     cargo bench --bench cpu -- models          # the models only
//!     cargo bench --bench cpu -- model ganet11 240 624
//!     GASTEREO_THREADS=1 cargo bench --bench cpu  # fewer threads

// The command's allocator, so that the figures are the ones `gastereo` gets.
#[path = "../src/allocator.rs"]
mod allocator;

use gastereo_core::{BatchNormParams, ConvParams, SeededRng, Tensor};
use gastereo_cpu::{self as cpu, Cpu};
use gastereo_models::synthetic::synthetic_weights;
use gastereo_models::{ganet, Arch};
use rayon::prelude::*;
use std::collections::HashMap;
use std::time::Instant;

// The allocator of the `gastereo` binary (see `src/lib.rs`), so that the figures are the command's.
use gastereo as _;

/// The median of `reps` timed runs after one untimed one, in seconds.
fn time<R>(reps: usize, mut f: impl FnMut() -> R) -> f64 {
    std::hint::black_box(f());
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            std::hint::black_box(f());
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

/// GFLOP/s of gemm on 1024³ products on all the pool's threads (median of `reps`), the better of
/// two ways: gemm threading one product itself, and one single-threaded product per thread at once
/// (as the ops run their GEMMs). The ceiling the ops are held to.
fn gemm_ceiling(pool: &Cpu, reps: usize) -> f64 {
    let n = 1024;
    let (a, b) = (vec![0.5f32; n * n], vec![0.25f32; n * n]);
    let product = |c: &mut [f32], par: gemm::Parallelism| unsafe {
        gemm::gemm(
            n,
            n,
            n,
            c.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            1,
            n as isize,
            b.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            par,
        )
    };
    let threads = pool.threads();
    let flops = 2.0 * (n * n * n) as f64;
    let mut c = vec![0.0f32; n * n];
    let threaded = flops / pool.install(|| time(reps, || product(&mut c, gemm::Parallelism::Rayon(threads)))) / 1e9;
    let mut cs = vec![vec![0.0f32; n * n]; threads];
    let each = pool.install(|| time(reps, || cs.par_iter_mut().for_each(|c| product(c, gemm::Parallelism::None))));
    threaded.max(threads as f64 * flops / each / 1e9)
}

/// The peaks of the pool's threads at once, in GFLOP/s: 512-bit f32 FMAs and (where the CPU has
/// AVX-512 BF16) bf16 pair dot products, 12 independent accumulator chains per thread, so that
/// nothing but the units' throughput bounds them. `None` without AVX-512.
fn peaks(pool: &Cpu) -> Option<(f64, Option<f64>)> {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::*;
        if !is_x86_feature_detected!("avx512f") {
            return None;
        }
        const CHAINS: usize = 12;
        const STEPS: usize = 20_000_000;
        #[target_feature(enable = "avx512f")]
        unsafe fn fma() -> f32 {
            let mut acc = [_mm512_setzero_ps(); CHAINS];
            let (a, b) = (_mm512_set1_ps(1.000_001), _mm512_set1_ps(0.999_999));
            for _ in 0..STEPS {
                for r in acc.iter_mut() {
                    *r = _mm512_fmadd_ps(a, b, *r);
                }
            }
            acc.iter().map(|&r| _mm512_reduce_add_ps(r)).sum()
        }
        #[target_feature(enable = "avx512f,avx512bf16")]
        unsafe fn dot() -> f32 {
            let mut acc = [_mm512_setzero_ps(); CHAINS];
            let a = _mm512_cvtne2ps_pbh(_mm512_set1_ps(1.0), _mm512_set1_ps(0.5));
            for _ in 0..STEPS {
                for r in acc.iter_mut() {
                    *r = _mm512_dpbf16_ps(*r, a, a);
                }
            }
            acc.iter().map(|&r| _mm512_reduce_add_ps(r)).sum()
        }
        let threads = pool.threads();
        let all = |f: unsafe fn() -> f32, flops_per_step: f64| {
            let s = Instant::now();
            pool.install(|| (0..threads).into_par_iter().map(|_| unsafe { f() }).sum::<f32>());
            (threads * STEPS * CHAINS) as f64 * flops_per_step / s.elapsed().as_secs_f64() / 1e9
        };
        let bf16 = gastereo_cpu::bf16::native().then(|| all(dot, 64.0));
        Some((all(fma, 32.0), bf16))
    }
    #[cfg(not(target_arch = "x86_64"))]
    None
}

fn numel(shape: &[usize]) -> f64 {
    shape.iter().product::<usize>() as f64
}

struct Table<'a> {
    pool: &'a Cpu,
    /// Only the ops whose name contains this.
    only: Option<String>,
    rows: Vec<Row>,
}

/// One op's figures.
struct Row {
    name: String,
    flops: f64,
    /// Median of the timed runs.
    seconds: f64,
    /// Median over the runs of the op's rate over the ceiling measured just before and after it.
    share: f64,
    /// Median of those ceilings, GFLOP/s.
    ceiling: f64,
}

impl Table<'_> {
    /// Times `f` on the pool's threads: one untimed run, then `reps` timed ones, each between two
    /// samples of the ceiling. The machine's speed drifts (a VM sharing its host, by up to 2× within
    /// a minute), so each run is held to the ceiling of its own moment.
    fn row<R: Send>(&mut self, name: &str, flops: f64, reps: usize, f: impl Fn() -> R + Sync + Send) {
        if self.only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            return;
        }
        let pool = self.pool;
        pool.install(|| std::hint::black_box(f()));
        let mut ceiling = gemm_ceiling(pool, 1);
        let (mut seconds, mut shares, mut ceilings) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..reps {
            let s = Instant::now();
            pool.install(|| std::hint::black_box(f()));
            let t = s.elapsed().as_secs_f64();
            let next = gemm_ceiling(pool, 1);
            seconds.push(t);
            ceilings.push(0.5 * (ceiling + next));
            shares.push(flops / t / 1e9 / ceilings.last().unwrap());
            ceiling = next;
        }
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        self.rows.push(Row {
            name: name.to_string(),
            flops,
            seconds: median(seconds),
            share: median(shares),
            ceiling: median(ceilings),
        });
    }
}

/// Times every op (those whose name contains `only`, if given).
fn ops(pool: &Cpu, only: Option<String>) -> Vec<Row> {
    let mut t = Table { pool, only, rows: Vec::new() };
    let mut rng = SeededRng::new(5);
    let mut r = |shape: &[usize]| rng.uniform(shape, -1.0, 1.0);
    let (d, h, w) = (65, 128, 416);
    let vol = [1, 32, d, h, w];
    let x = r(&vol);

    let p1 = ConvParams::conv3d(1, 1);
    let w32 = r(&[32, 32, 3, 3, 3]);
    let f = 2.0 * numel(&vol) * 32.0 * 27.0;
    t.row("conv3d 32→32 k3 [1,32,65,128,416]", f, 3, || cpu::conv::conv(&x, &w32, p1).unwrap());
    let gy = r(&vol);
    t.row("conv3d 32→32 backward (input and weight gradients)", 2.0 * f, 2, || {
        cpu::conv::conv_backward(&x, &w32, &gy, p1).unwrap()
    });
    let (left, right) = (r(&[1, 32, h, w]), r(&[1, 32, h, w]));
    let w64 = r(&[32, 64, 3, 3, 3]);
    t.row("conv3d 64→32 of the cost volume (2D convs per kernel column; dense FLOPs)", 2.0 * f, 3, || {
        cpu::cost_volume_conv::conv_of_cost_volume(&left, &right, d, &w64, p1, None).unwrap()
    });
    let w48 = r(&[48, 32, 3, 3, 3]);
    let half = [1, 48, 33, 64, 208];
    let f = 2.0 * numel(&half) * 32.0 * 27.0;
    let p2 = ConvParams::conv3d(2, 1);
    t.row("conv3d 32→48 k3 stride 2 → [1,48,33,64,208]", f, 3, || cpu::conv::conv(&x, &w48, p2).unwrap());
    let xh = r(&half);
    let wt = r(&[48, 32, 3, 4, 4]);
    let f = 2.0 * numel(&half) * 32.0 * 48.0;
    t.row("conv_transpose3d 48→32 k(3,4,4) s2 → [1,32,65,128,416]", f, 3, || {
        cpu::conv_transpose::conv_transpose(&xh, &wt, p2).unwrap()
    });
    let gyt = r(&vol);
    t.row("conv_transpose3d 48→32 backward", 2.0 * f, 2, || {
        cpu::conv_transpose::conv_transpose_backward(&xh, &wt, &gyt, p2).unwrap()
    });
    let f2 = r(&[1, 32, h, w]);
    let w2 = r(&[32, 32, 3, 3]);
    let f = 2.0 * numel(&[1, 32, h, w]) * 32.0 * 9.0;
    t.row("conv2d 32→32 k3 [1,32,128,416]", f, 5, || cpu::conv::conv(&f2, &w2, ConvParams::conv2d(1, 1)).unwrap());
    let img = r(&[1, 3, 384, 1248]);
    let w3 = r(&[16, 3, 3, 3]);
    let f = 2.0 * numel(&[1, 16, 384, 1248]) * 27.0;
    t.row("conv2d 3→16 k3 [1,3,384,1248]", f, 5, || cpu::conv::conv(&img, &w3, ConvParams::conv2d(1, 1)).unwrap());

    if gastereo_cpu::bf16::native() {
        // The same convolutions in bf16 (their share is of the f32 ceiling; the bf16 peak is above).
        let pool16 = Cpu::with_precision(pool.threads(), cpu::Precision::Bf16);
        let mut t16 = Table { pool: &pool16, only: t.only.clone(), rows: Vec::new() };
        let f = 2.0 * numel(&vol) * 32.0 * 27.0;
        t16.row("bf16 conv3d 32→32 k3 [1,32,65,128,416]", f, 3, || cpu::conv::conv(&x, &w32, p1).unwrap());
        let f = 2.0 * numel(&half) * 32.0 * 48.0;
        t16.row("bf16 conv_transpose3d 48→32 k(3,4,4) s2", f, 3, || {
            cpu::conv_transpose::conv_transpose(&xh, &wt, p2).unwrap()
        });
        let f = 2.0 * numel(&[1, 32, h, w]) * 32.0 * 9.0;
        t16.row("bf16 conv2d 32→32 k3 [1,32,128,416]", f, 5, || {
            cpu::conv::conv(&f2, &w2, ConvParams::conv2d(1, 1)).unwrap()
        });
        t.rows.append(&mut t16.rows);
    }

    let raw = r(&[1, 4 * 32, 5, h, w]);
    let guidance = cpu::l1_normalize::l1_normalize(&raw, 2).unwrap().reshape(&[1, 640, h, w]);
    t.row("sga [1,32,65,128,416]", 40.0 * numel(&vol), 3, || cpu::sga::sga_inference(&x, &guidance, None).unwrap());
    let (_, mask) = pool.install(|| cpu::sga::sga(&x, &guidance).unwrap());
    t.row("sga backward", 80.0 * numel(&vol), 2, || cpu::sga::sga_backward(&x, &guidance, &mask, &gy).unwrap());

    let full = [1, 193, 384, 1248];
    let (xf, filters) = (r(&full), r(&[1, 75, 384, 1248]));
    t.row("lga [1,193,384,1248]", 150.0 * numel(&full), 3, || cpu::lga::lga(&xf, &filters).unwrap());
    let gyf = r(&full);
    t.row("lga backward", 300.0 * numel(&full), 2, || cpu::lga::lga_backward(&xf, &filters, &gyf).unwrap());
    let low = r(&[1, 1, d, h, w]);
    t.row("resize trilinear [1,1,65,128,416] → [1,1,193,384,1248]", 16.0 * numel(&full), 3, || {
        cpu::resize::resize(&low, &[193, 384, 1248]).unwrap()
    });
    t.row("softmin [1,193,384,1248]", 4.0 * numel(&full), 3, || cpu::softmin::softmin(&xf).unwrap());
    t.row("disparity regression [1,193,384,1248]", 4.0 * numel(&full), 3, || {
        cpu::disparity_regression::disparity_regression(&xf).unwrap()
    });
    t.row("l1_normalize [1,75,384,1248] axis 1", 4.0 * numel(&[1, 75, 384, 1248]), 3, || {
        cpu::l1_normalize::l1_normalize(&filters, 1).unwrap()
    });
    let c32 = |lo, hi, s| SeededRng::new(s).uniform(&[32], lo, hi);
    let (g, b, m, v) = (c32(0.5, 1.5, 1), c32(-0.1, 0.1, 2), c32(-0.1, 0.1, 3), c32(0.5, 1.5, 4));
    let bn = cpu::batch_norm::BatchNormTensors { weight: &g, bias: &b, running_mean: &m, running_var: &v };
    let p = BatchNormParams::default();
    t.row("batch_norm 3D [1,32,65,128,416]", 4.0 * numel(&vol), 3, || {
        cpu::batch_norm::batch_norm_inference(&x, &bn, p).unwrap()
    });
    t.row("batch_norm 3D training backward", 8.0 * numel(&vol), 2, || {
        cpu::batch_norm::batch_norm_train_backward(&x, &bn, &gy, p).unwrap()
    });
    t.row("relu [1,32,65,128,416]", numel(&vol), 3, || cpu::elementwise::relu(&x));
    // GA-Net-1r3's warp: 16 channels at full resolution, disparities across the row.
    let feats = [1, 16, 384, 1248];
    let (fx, gyw) = (r(&feats), r(&feats));
    let disp = SeededRng::new(6).uniform(&[1, 384, 1248], 0.0, 192.0);
    t.row("warp [1,16,384,1248]", 4.0 * numel(&feats), 5, || cpu::warp::warp(&fx, &disp).unwrap());
    t.row("warp backward (input and disparity gradients)", 7.0 * numel(&feats), 3, || {
        cpu::warp::warp_backward(&fx, &disp, &gyw).unwrap()
    });
    t.rows
}

/// Peak resident memory of this process so far (VmHWM), in bytes.
fn peak_resident() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse::<u64>().ok().map(|kb| kb * 1024)
}

/// One model, deterministic weights, a random pair; the padded size is what the graph runs.
fn model(arch: Arch, height: usize, width: usize, threads: usize) {
    let m = arch.multiple();
    let (h, w) = (height.div_ceil(m) * m, width.div_ceil(m) * m);
    let graph = ganet::build(arch, 192, 1, h, w).expect("a valid size");
    let mut feeds: HashMap<String, Tensor> = synthetic_weights(&graph, 1);
    let mut rng = SeededRng::new(2);
    for name in ["left", "right"] {
        feeds.insert(name.to_string(), rng.normal(&[1, 3, h, w], 1.0));
    }
    // GASTEREO_PRECISION=bf16: the convolutions in bf16 (`--precision bf16`).
    let precision = match std::env::var("GASTEREO_PRECISION").as_deref() {
        Ok("bf16") => cpu::Precision::Bf16,
        _ => cpu::Precision::F32,
    };
    let pool = Cpu::with_precision(threads, precision);
    let reps = if matches!(arch, Arch::Ganet1 | Arch::Ganet1Refined) { 5 } else { 1 };
    let mut times = HashMap::new();
    let s = time(reps, || cpu::executor::run_timed(&pool, &graph, &feeds, &mut |_| {}, &mut times).unwrap());
    let peak = peak_resident().map_or("?".into(), |b| format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64));
    let rate = graph.flops() / s / 1e9;
    println!(
        "{arch:<11} {width}×{height} (padded {w}×{h}, {}): {:>8.3} s, {:>6.2} frames/s, {rate:>6.1} GFLOP/s, peak resident {peak}",
        precision.name(),
        s,
        1.0 / s
    );
    let mut by_op: Vec<(&str, f64)> = times.into_iter().collect();
    by_op.sort_by(|a, b| b.1.total_cmp(&a.1));
    let runs = (reps + 1) as f64;
    let line: Vec<String> = by_op.iter().take(8).map(|(op, t)| format!("{op} {:.3} s", t / runs)).collect();
    println!("    per run: {}", line.join(", "));
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| a != "--bench").collect();
    let threads: usize = std::env::var("GASTEREO_THREADS").ok().and_then(|t| t.parse().ok()).unwrap_or(0);
    if args.first().map(String::as_str) == Some("model") {
        let arch: Arch = args[1].parse().expect("an architecture");
        model(arch, args[2].parse().expect("a height"), args[3].parse().expect("a width"), threads);
        return;
    }
    let pool = Cpu::new(threads);
    let before = gemm_ceiling(&pool, 20);
    let cpu_name = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default();
    println!("{cpu_name}, {} threads; ceiling: gemm 1024³ at {before:.1} GFLOP/s", pool.threads());
    match peaks(&pool) {
        Some((fma, bf16)) => println!(
            "peaks, 12 independent chains per thread: f32 FMA {fma:.1} GFLOP/s, bf16 dot products {}",
            bf16.map_or("none (no AVX-512 BF16)".to_string(), |b| format!("{b:.1} GFLOP/s"))
        ),
        None => println!("peaks: not measured (no AVX-512)"),
    }
    let all = args.is_empty();
    if all || args[0] == "ops" {
        let rows = ops(&pool, args.get(1).cloned());
        let after = gemm_ceiling(&pool, 20);
        println!(
            "{:<58} {:>12} {:>16} {:>8} {:>9} {:>8}",
            "op (GA-Net-deep, KITTI 384×1248)", "time", "rate", "share", "ceiling", "of best"
        );
        let best = before.max(after);
        for Row { name, flops, seconds, share, ceiling } in rows {
            let rate = flops / seconds / 1e9;
            println!(
                "{name:<58} {:>9.1} ms {rate:>8.1} GFLOP/s {:>6.1} % {ceiling:>9.1} {:>6.1} %",
                seconds * 1e3,
                100.0 * share,
                100.0 * rate / best
            );
        }
        println!(
            "ceiling: gemm 1024³ at {before:.1} GFLOP/s before the ops, {after:.1} after. share: the median over \
             an op's runs of its rate over the ceiling sampled just before and after that run (their median \
             in GFLOP/s: ceiling); of best: its median rate over {best:.1}"
        );
    }
    if all || args[0] == "models" {
        let me = std::env::current_exe().expect("this benchmark's path");
        for (arch, h, w) in [
            ("ganet-1", 300, 1000),
            ("ganet-1r", 300, 1000),
            ("ganet-2", 240, 624),
            ("ganet-7", 240, 624),
            ("ganet11", 240, 624),
            ("ganet-deep", 384, 1248),
        ] {
            let status = std::process::Command::new(&me)
                .args(["model", arch, &h.to_string(), &w.to_string()])
                .status()
                .expect("a child benchmark");
            assert!(status.success(), "{arch} failed");
        }
    }
}
