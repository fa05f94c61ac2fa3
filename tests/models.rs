//! Whole models: GA-Net-deep, GA-Net11 and the GA-Net-N family with deterministic weights on a
//! seeded stereo pair, on the CPU reference, the native CPU backend and the GPU, against an
//! independent PyTorch implementation of the official architecture and of gastereo's GA-Net-N
//! (tests/fixtures/ganet_reference.py, ganet_n_reference.py; float64) and against each other.

use gastereo_core::Tensor;
use gastereo_gpu::runtime::validation;
use gastereo_gpu::{Gpu, GpuOptions};
use gastereo_models::ganet::Outputs;
use gastereo_models::synthetic::synthetic_weights;
use gastereo_models::{ganet, Arch};
use safetensors::SafeTensors;
use std::collections::HashMap;

const SEED: u64 = 7;
const MAX_DISP: usize = 12;

struct Golden {
    left: Tensor<f32>,
    right: Tensor<f32>,
    disp: HashMap<String, Tensor<f64>>,
}

fn golden() -> Golden {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/ganet_golden.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let f32s = |name: &str| {
        let v = st.tensor(name).unwrap();
        let data = v.data().chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        Tensor::from_vec(v.shape(), data)
    };
    let f64s = |name: &str| {
        let v = st.tensor(name).unwrap();
        let data = v.data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
        Tensor::from_vec(v.shape(), data)
    };
    let in_pytorch = [Arch::GanetDeep, Arch::Ganet11, Arch::Ganet2, Arch::Ganet3, Arch::Ganet7];
    let disp = in_pytorch.iter().map(|a| (a.name().to_string(), f64s(&format!("{}/disp", a.name())))).collect();
    Golden { left: f32s("left"), right: f32s("right"), disp }
}

/// The GPU of a test, which fails it at its end if the validation layer reported anything.
struct Validated(Gpu);

impl Validated {
    fn open() -> Validated {
        validation::watch();
        Validated(Gpu::new(&GpuOptions::default()).unwrap())
    }
}

impl std::ops::Deref for Validated {
    type Target = Gpu;
    fn deref(&self) -> &Gpu {
        &self.0
    }
}

impl Drop for Validated {
    fn drop(&mut self) {
        let messages = validation::take();
        if !std::thread::panicking() {
            assert!(
                messages.is_empty(),
                "on {}: the validation layer reported\n{}",
                self.0.name(),
                messages.join("\n")
            );
        }
    }
}

fn max_abs_diff(a: &Tensor<f32>, b: &Tensor<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    a.data().iter().zip(b.data()).map(|(&x, &y)| (x as f64 - y).abs()).fold(0.0, f64::max)
}

fn check(arch: Arch) {
    let g = golden();
    let [n, _, h, w] = *g.left.shape() else { unreachable!() };
    let graph = ganet::build(arch, MAX_DISP, n, h, w).unwrap();
    let mut feeds = synthetic_weights(&graph, SEED);
    feeds.insert("left".into(), g.left.clone());
    feeds.insert("right".into(), g.right.clone());
    let want = &g.disp[arch.name()];

    let cpu = gastereo_ref::executor::run(&graph, &feeds).unwrap().remove(0);
    let cpu_err = max_abs_diff(&cpu, want);
    println!("GOLDEN {arch} CPU reference (f32): max |disparity error| {cpu_err:.2e} px");
    assert!(cpu_err <= 0.01, "{arch} on the CPU: {cpu_err} px from PyTorch");

    let native = on_native_cpu(&graph, &feeds);
    let native_err = max_abs_diff(&native[0], want);
    println!("GOLDEN {arch} native CPU backend: max |disparity error| {native_err:.2e} px");
    assert!(native_err <= 0.01, "{arch} on the native CPU backend: {native_err} px from PyTorch");

    let gpu = Validated::open();
    let on_device: HashMap<String, _> = feeds.iter().map(|(k, t)| (k.clone(), gpu.upload(t).unwrap())).collect();
    let out = gastereo_gpu::executor::run(&gpu, &graph, &on_device).unwrap();
    let disp = gpu.download(&out[0]).unwrap();
    let gpu_err = max_abs_diff(&disp, want);
    println!(
        "GOLDEN {arch} GPU {} : max |disparity error| {gpu_err:.2e} px, peak {} MiB",
        gpu.name(),
        gpu.peak_bytes() >> 20
    );
    assert!(gpu_err <= 0.01, "{arch} on {}: {gpu_err} px from PyTorch", gpu.name());

    let again = gpu.download(&gastereo_gpu::executor::run(&gpu, &graph, &on_device).unwrap()[0]).unwrap();
    assert_eq!(again, disp, "{arch}: two runs on {} differ", gpu.name());
}

/// The disparity on the native CPU backend with 1, 2 and 3 threads, which must be bit-identical.
fn on_native_cpu(graph: &gastereo_core::graph::Graph, feeds: &HashMap<String, Tensor<f32>>) -> Vec<Tensor<f32>> {
    let runs: Vec<Vec<Tensor<f32>>> = [1, 2, 3]
        .iter()
        .map(|&t| gastereo_cpu::executor::run(&gastereo_cpu::Cpu::new(t), graph, feeds, &mut |_| {}).unwrap())
        .collect();
    assert_eq!(runs[1], runs[0], "2 threads differ from 1");
    assert_eq!(runs[2], runs[0], "3 threads differ from 1");
    runs.into_iter().next().unwrap()
}

#[test]
fn models_ganet_deep_matches_pytorch() {
    check(Arch::GanetDeep);
}

#[test]
fn models_ganet11_matches_pytorch() {
    check(Arch::Ganet11);
}

#[test]
fn models_ganet_n_family_matches_pytorch() {
    for arch in [Arch::Ganet2, Arch::Ganet3, Arch::Ganet7] {
        check(arch);
    }
}

/// A small GA-Net-1 (or GA-Net-1r) with deterministic weights and a random pair drawn from `seed`,
/// computing `outputs`.
fn ganet1_problem(
    arch: Arch,
    seed: u64,
    outputs: Outputs,
) -> (gastereo_core::graph::Graph, HashMap<String, Tensor<f32>>) {
    let (n, h, w) = (1, 32, 80);
    let graph = ganet::build_with(arch, 16, n, h, w, outputs).unwrap();
    let mut feeds = synthetic_weights(&graph, SEED);
    let mut rng = gastereo_core::SeededRng::new(seed);
    feeds.insert("left".into(), rng.normal(&[n, 3, h, w], 1.0));
    feeds.insert("right".into(), rng.normal(&[n, 3, h, w], 1.0));
    (graph, feeds)
}

/// GA-Net-1, GA-Net-1r and GA-Net-1r3 have no official implementation to compare with: the GPU
/// and the native CPU backend against the CPU reference (GA-Net-1r and -1r3 also with the
/// windowed regression and the confidence, within 1e-4 of the reference).
#[test]
fn models_ganet1_gpu_matches_cpu() {
    let gpu = Validated::open();
    let windowed = Outputs { window: Some(2), confidence: Some(2) };
    let cases = [
        (Arch::Ganet1, Outputs::default()),
        (Arch::Ganet1Refined, Outputs::default()),
        (Arch::Ganet1Refined, windowed),
        (Arch::Ganet1Refined3, windowed),
    ];
    for (arch, outputs) in cases {
        let (graph, feeds) = ganet1_problem(arch, 3, outputs);
        let reference = gastereo_ref::executor::run(&graph, &feeds).unwrap();
        let native = on_native_cpu(&graph, &feeds);
        let on_device: HashMap<String, _> = feeds.iter().map(|(k, t)| (k.clone(), gpu.upload(t).unwrap())).collect();
        let device = gastereo_gpu::executor::run(&gpu, &graph, &on_device).unwrap();
        let device: Vec<Tensor<f32>> = device.iter().map(|t| gpu.download(t).unwrap()).collect();
        for (k, (what, tolerance)) in [("disparity", 0.01), ("confidence", 1e-4)].into_iter().enumerate() {
            let Some(want) = reference.get(k) else { continue };
            let err = max_abs_diff(&native[k], &want.to_f64());
            println!("CPUCHECK {arch} ({outputs:?}) native CPU vs reference: max |{what} difference| {err:.2e}");
            assert!(err <= tolerance, "{arch} {what}: {err}");
            let err = max_abs_diff(&device[k], &want.to_f64());
            println!("GPUCHECK {arch} ({outputs:?}) GPU vs CPU: max |{what} difference| {err:.2e}");
            assert!(err <= tolerance, "{arch} {what}: {err}");
        }
    }
}

/// Progress reports rise to exactly 1 and change nothing in the result, on both executors.
#[test]
fn models_progress_rises_to_one_and_changes_nothing() {
    let (graph, feeds) = ganet1_problem(Arch::Ganet1, 4, Outputs::default());
    let rising = |told: &[f64], least: usize| {
        assert!(told.len() >= least, "only {} reports", told.len());
        assert!(told.windows(2).all(|p| p[0] < p[1]), "{told:?}");
        assert_eq!(told.last(), Some(&1.0));
    };

    let mut told = Vec::new();
    let cpu = gastereo_ref::executor::run_with_progress(&graph, &feeds, &mut |f| told.push(f)).unwrap();
    rising(&told, 10);
    assert_eq!(cpu, gastereo_ref::executor::run(&graph, &feeds).unwrap());

    let mut told = Vec::new();
    let native = gastereo_cpu::Cpu::new(2);
    let out = gastereo_cpu::executor::run(&native, &graph, &feeds, &mut |f| told.push(f)).unwrap();
    rising(&told, 10);
    assert_eq!(out, gastereo_cpu::executor::run(&native, &graph, &feeds, &mut |_| {}).unwrap());

    let gpu = Validated::open();
    let on_device: HashMap<String, _> = feeds.iter().map(|(k, t)| (k.clone(), gpu.upload(t).unwrap())).collect();
    let mut told = Vec::new();
    let out = gastereo_gpu::executor::run_with_progress(&gpu, &graph, &on_device, &mut |f| told.push(f)).unwrap();
    rising(&told, 10);
    let plain = gpu.download(&gastereo_gpu::executor::run(&gpu, &graph, &on_device).unwrap()[0]).unwrap();
    assert_eq!(gpu.download(&out[0]).unwrap(), plain);
}
