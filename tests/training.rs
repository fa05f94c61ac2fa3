//! Training: the whole-model gradient against finite differences (CPU reference, f64), and one
//! training step on the native CPU backend and the GPU against the reference.

use gastereo_core::executor::Progress;
use gastereo_core::graph::Graph;
use gastereo_core::{Executor, SeededRng, Tensor};
use gastereo_models::ganet::{self, Training};
use gastereo_models::synthetic::synthetic_weights;
use gastereo_models::Arch;
use gastereo_train::autodiff::{trainable, with_backward, TrainGraph};
use gastereo_train::step::{pass, Batch, Pass};
use std::collections::HashMap;

/// A tiny configuration of `arch`: its training graph, weights and a seeded batch whose ground
/// truth has unknown pixels (0 and +inf) and pixels beyond the maximum disparity.
struct Tiny {
    arch: Arch,
    max_disp: usize,
    weights: HashMap<String, Tensor<f32>>,
    batch: Batch,
}

fn tiny(arch: Arch, n: usize, h: usize, w: usize) -> Tiny {
    let max_disp = if matches!(arch, Arch::Ganet1 | Arch::Ganet1Refined | Arch::Ganet1Refined3) { 8 } else { 12 };
    let graph = ganet::build_training(arch, max_disp, n, h, w).unwrap().graph;
    let weights = synthetic_weights(&graph, 3);
    let mut rng = SeededRng::new(11);
    let left = rng.uniform(&[n, 3, h, w], -1.5, 1.5);
    let right = rng.uniform(&[n, 3, h, w], -1.5, 1.5);
    let mut target = rng.uniform(&[n, h, w], 0.0, max_disp as f32 + 2.0);
    for (i, t) in target.data_mut().iter_mut().enumerate() {
        match i % 13 {
            3 => *t = 0.0,
            8 => *t = f32::INFINITY,
            _ => {}
        }
    }
    Tiny { arch, max_disp, weights, batch: Batch { left, right, target } }
}

impl Tiny {
    fn training(&self) -> Training {
        let [n, _, h, w] = *self.batch.left.shape() else { unreachable!() };
        ganet::build_training(self.arch, self.max_disp, n, h, w).unwrap()
    }

    fn train_graph(&self) -> TrainGraph {
        with_backward(self.training(), self.max_disp as f64).unwrap()
    }
}

fn to_f64(t: &Tensor<f32>) -> Tensor<f64> {
    Tensor::from_vec(t.shape(), t.data().iter().map(|&v| v as f64).collect())
}

/// The weighted loss of the forward graph only, on the reference in f64.
fn loss_f64(loss_graph: &Graph, weights: &[f64], feeds: &HashMap<String, Tensor<f64>>) -> f64 {
    let out = gastereo_ref::executor::run(loss_graph, feeds).unwrap();
    out.iter().zip(weights).map(|(l, w)| w * l.data()[0]).sum()
}

/// The gradients of GA-Net-1 and GA-Net-1r (every tensor) and GA-Net11 (every 12th: all ops, two heads) against
/// central differences of the loss at a seeded entry; f64 throughout. Tolerance
/// 1e-6 + 1e-4 relative, with h = 1e-7: the full-resolution feature layers move so many ReLUs and
/// SGA argmaxes that larger steps cross kinks (their error grows with h: 1e-3 at 1e-5), and
/// smaller ones lose digits to rounding (1e-6 at 1e-8).
fn gradient_check(arch: Arch, h: usize, w: usize, every: usize, all_under: Option<&str>) {
    let t = tiny(arch, 1, h, w);
    let tg = t.train_graph();
    let mut feeds: HashMap<String, Tensor<f64>> = t.weights.iter().map(|(k, v)| (k.clone(), to_f64(v))).collect();
    feeds.insert("left".into(), to_f64(&t.batch.left));
    feeds.insert("right".into(), to_f64(&t.batch.right));
    feeds.insert("target".into(), to_f64(&t.batch.target));
    let out = gastereo_ref::executor::run(&tg.graph, &feeds).unwrap();
    // The forward and loss alone, for the probes.
    let training = t.training();
    let mut loss_graph = training.graph.clone();
    let target = loss_graph.input("target", t.batch.target.shape());
    let losses: Vec<usize> =
        training.heads.iter().map(|&(d, _)| loss_graph.smooth_l1(d, target, t.max_disp as f64).unwrap()).collect();
    loss_graph.set_outputs(&losses);
    let head_weights: Vec<f64> = training.heads.iter().map(|h| h.1).collect();
    let mut rng = SeededRng::new(5);
    let (mut worst, mut probes) = (0.0f64, 0);
    // Every `every`-th tensor, every one under `all_under`, and the last (the inference head), at one
    // seeded entry each.
    let under = |name: &str| all_under.is_some_and(|p| name.starts_with(p));
    let probed =
        tg.grads.iter().enumerate().filter(|(j, (name, _))| j % every == 0 || j + 1 == tg.grads.len() || under(name));
    for (_, (name, k)) in probed {
        let grad = &out[*k];
        {
            let i = (rng.uniform(&[1], 0.0, 1.0).data()[0] * grad.numel() as f32) as usize % grad.numel();
            let step = 1e-7;
            let at = |delta: f64| {
                let mut f = feeds.clone();
                f.get_mut(name).unwrap().data_mut()[i] += delta;
                loss_f64(&loss_graph, &head_weights, &f)
            };
            let fd = (at(step) - at(-step)) / (2.0 * step);
            let an = grad.data()[i];
            let err = (fd - an).abs();
            assert!(
                err <= 1e-6 + 1e-4 * fd.abs().max(an.abs()),
                "{arch} {name}[{i}]: analytic {an:e}, finite differences {fd:e}"
            );
            worst = worst.max(err / (1e-6 + fd.abs().max(an.abs())));
            probes += 1;
        }
    }
    assert!(tg.grads.iter().all(|(n, _)| trainable(n)));
    let count = t.weights.keys().filter(|n| trainable(n)).count();
    assert_eq!(tg.grads.len(), count, "{arch}: every trainable tensor has a gradient");
    println!(
        "GRADCHECK {arch}: {probes} probes over {} tensors, worst error {worst:.1e} of the gradient",
        tg.grads.len()
    );
}

#[test]
fn ganet1_gradient_matches_finite_differences() {
    gradient_check(Arch::Ganet1, 32, 64, 1, None);
}

/// Every tensor of the refinement, and those of GA-Net-1 under it, through both heads.
#[test]
fn ganet1r_gradient_matches_finite_differences() {
    gradient_check(Arch::Ganet1Refined, 32, 64, 1, None);
}

/// GA-Net-1r3: every tensor through its three heads, the matching refinement's through the warp
/// (the right features' gradient and the refined disparity's, back into `refine`).
#[test]
fn ganet1r3_gradient_matches_finite_differences() {
    gradient_check(Arch::Ganet1Refined3, 32, 64, 1, None);
}

#[test]
fn ganet11_gradient_matches_finite_differences() {
    gradient_check(Arch::Ganet11, 48, 48, 12, None);
}

/// GA-Net-7 through both heads, every tensor of its cost aggregation (bare SGA blocks, the
/// hourglass without GANet11's SGA at 1/6 and 1/12); GA-Net-2's refined SGA block into the LGA
/// head. The feature net under them is GANet11's, checked above.
#[test]
fn ganet_n_gradient_matches_finite_differences() {
    gradient_check(Arch::Ganet7, 48, 48, 12, Some("cost_agg."));
    gradient_check(Arch::Ganet2, 48, 48, 12, Some("cost_agg."));
}

/// ‖a − b‖ / ‖b‖ (Euclidean norms).
fn relative_diff(a: &Tensor<f32>, b: &Tensor<f32>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    let norm = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x * x).sum::<f64>().sqrt();
    let diff = norm(&mut a.data().iter().zip(b.data()).map(|(x, y)| (x - y) as f64));
    diff / norm(&mut b.data().iter().map(|&y| y as f64)).max(1e-30)
}

/// Every tensor of a pass by name: the loss terms, the gradients, the running statistics.
fn tensors(p: &Pass) -> Vec<(String, Tensor<f32>)> {
    let mut all: Vec<(String, Tensor<f32>)> = p
        .terms
        .iter()
        .enumerate()
        .map(|(k, &l)| (format!("loss {k}"), Tensor::from_vec(&[1], vec![l as f32])))
        .collect();
    all.extend(p.grads.iter().map(|(n, g)| (n.clone(), g.clone())));
    all.extend(p.running.iter().map(|(n, r)| (n.clone(), r.clone())));
    all.sort_by(|a, b| a.0.cmp(&b.0));
    all
}

/// The reference in f64 behind the executor interface (weights and results in f32).
#[derive(Default)]
struct Ref64 {
    feeds: HashMap<String, Tensor<f64>>,
}

impl Executor for Ref64 {
    fn name(&self) -> String {
        "CPU reference (f64)".into()
    }

    fn load(&mut self, weights: &HashMap<String, Tensor<f32>>) -> gastereo_core::Result<()> {
        self.feeds.extend(weights.iter().map(|(k, v)| (k.clone(), to_f64(v))));
        Ok(())
    }

    fn run(
        &mut self,
        graph: &Graph,
        inputs: &HashMap<String, Tensor<f32>>,
        _: Option<&mut Progress<'_>>,
    ) -> gastereo_core::Result<Vec<Tensor<f32>>> {
        self.load(inputs)?;
        let out = gastereo_ref::executor::run(graph, &self.feeds)?;
        Ok(out.iter().map(|t| Tensor::from_vec(t.shape(), t.data().iter().map(|&v| v as f32).collect())).collect())
    }

    fn peak_bytes(&self) -> Option<u64> {
        None
    }
}

fn pass_on(exec: &mut dyn Executor, t: &Tiny, tg: &TrainGraph) -> Pass {
    exec.load(&t.weights).unwrap();
    pass(exec, tg, &t.batch, t.max_disp as f64).unwrap()
}

/// One forward and backward pass of each architecture on the native CPU backend (1 and 3 threads,
/// bit-identical) and on the GPU, against the reference in f64. At these tiny sizes the exact
/// gradient is not smooth everywhere: SGA's argmaxes and batch statistics of a few pixels make
/// GA-Net11's gradients move by up to ~20 % of a tensor when the left image moves by 1e-6. The
/// floor of each tensor is the larger of that move and of the reference's own f32 error; the
/// tolerance, in ‖difference‖ / ‖f64 reference‖ per tensor, is 1e-3 + 8 × floor, at most 0.5 (a wrong
/// wiring moves a tensor by its whole size). This test found the GPU's batch norm applying
/// x·(γ/σ) + (β − mean·γ/σ), which lost the digits of channels with a small spread (GA-Net11's and
/// GA-Net-deep's gradients lay 10–20 × farther from the f64 reference than the CPU backend's).
#[test]
fn training_pass_is_the_same_on_every_backend() {
    let archs = [
        (Arch::Ganet1, 2, 32, 48),
        (Arch::Ganet11, 1, 48, 48),
        (Arch::GanetDeep, 1, 48, 48),
        (Arch::Ganet7, 1, 48, 48),
    ];
    for (arch, n, h, w) in archs {
        let t = tiny(arch, n, h, w);
        let tg = t.train_graph();
        let exact = tensors(&pass_on(&mut Ref64::default(), &t, &tg));
        let f32_ref = tensors(&pass_on(&mut gastereo_ref::executor::RefExecutor::default(), &t, &tg));
        let mut moved = tiny(arch, n, h, w);
        moved.batch.left.data_mut().iter_mut().enumerate().for_each(|(i, v)| *v += 1e-6 * ((i % 7) as f32 - 3.0));
        let moved = tensors(&pass_on(&mut Ref64::default(), &moved, &tg));
        let cpu1 = pass_on(&mut gastereo_cpu::CpuExecutor::new(1), &t, &tg);
        let cpu3 = pass_on(&mut gastereo_cpu::CpuExecutor::new(3), &t, &tg);
        assert!(tensors(&cpu1) == tensors(&cpu3), "{arch}: 1 and 3 threads give other results");
        drop(cpu3);
        let gpu = gastereo_gpu::Gpu::new(&gastereo_gpu::GpuOptions::default()).unwrap();
        let name = gpu.name().to_string();
        let gpu = pass_on(&mut gastereo_gpu::executor::GpuExecutor::new(gpu), &t, &tg);
        let backends = [("native CPU".to_string(), cpu1), (name, gpu)];
        for (backend, p) in &backends {
            let (mut margin, mut worst) = (f64::INFINITY, String::new());
            for (k, (n, got)) in tensors(p).iter().enumerate() {
                let want = &exact[k].1;
                let floor = relative_diff(&f32_ref[k].1, want).max(relative_diff(&moved[k].1, want));
                let err = relative_diff(got, want);
                let tol = (1e-3 + 8.0 * floor).min(0.5);
                assert!(err <= tol, "{arch} on {backend}: {n} is {err:.1e} from the f64 reference (floor {floor:.1e})");
                if tol / err.max(1e-12) < margin {
                    (margin, worst) = (tol / err.max(1e-12), format!("{n}: {err:.1e}, floor {floor:.1e}"));
                }
            }
            println!("TRAINCHECK {arch} {backend}: smallest margin {margin:.1}× in {worst}");
        }
    }
}

mod runs {
    use gastereo_data::dataset::Synthetic;
    use gastereo_data::synth::Mix;
    use gastereo_data::{Dataset, Sample};
    use gastereo_models::{ganet, Arch};
    use gastereo_train::checkpoint::{Settings, State};
    use gastereo_train::init::fresh_weights;
    use gastereo_train::optim::{Kind, Optimizer, Schedule};
    use gastereo_train::run::{train, Stop};
    use std::path::{Path, PathBuf};
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;

    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("gastereo-train-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn settings(crop: (usize, usize), batch: usize, max_disp: usize) -> Settings {
        Settings {
            arch: Arch::Ganet1,
            max_disp,
            data: "test".into(),
            crop,
            batch,
            accumulate: 1,
            optimizer: Kind::ADAM,
            lr: Schedule { base: 1e-3, drops: vec![(2, 0.5)] },
            seed: 9,
            save_every: 100,
            augment: true,
            zoom: 1.5,
            mix: Mix { near: 0.25, perspective: 0.5, solid: 0.25, thin: 0.5, camera: 0.5 },
        }
    }

    fn fresh(s: &Settings) -> State {
        let graph = ganet::build_training(s.arch, s.max_disp, 1, 16, 16).unwrap().graph;
        State {
            settings: s.clone(),
            weights: fresh_weights(&graph, s.seed),
            optimizer: Optimizer::new(s.optimizer),
            meta: Default::default(),
        }
    }

    fn run_to(state: &mut State, data: Arc<dyn Dataset>, dir: &Path, steps: u64) -> Vec<f64> {
        let mut losses = Vec::new();
        let mut exec = gastereo_cpu::CpuExecutor::new(0);
        let stop = train(
            &mut exec,
            state,
            data,
            dir,
            steps,
            &AtomicBool::new(false),
            &mut |l| losses.push(l.loss),
            &mut |_| Ok(()),
        );
        assert_eq!(stop.unwrap(), Stop::Finished);
        losses
    }

    /// 1 step, then `--resume` to 3, gives bit-identically the weights, optimizer state and losses
    /// of 3 steps at once: random crops of 48×96 scenes to 32×64, Adam, a rate drop after step 2.
    #[test]
    fn resumed_run_equals_an_uninterrupted_one() {
        let s = settings((32, 64), 2, 16);
        let data: Arc<dyn Dataset> =
            Arc::new(Synthetic { seed: 4, height: 48, width: 96, max_disp: 16.0, zoom: 1.0, mix: Mix::default() });
        let (whole, parts) = (temp_dir("whole"), temp_dir("parts"));
        let mut a = fresh(&s);
        let la = run_to(&mut a, data.clone(), &whole, 3);
        let mut b = fresh(&s);
        let mut lb = run_to(&mut b, data.clone(), &parts, 1);
        let mut b = State::load(&parts).unwrap();
        assert_eq!(b.optimizer.step, 1);
        lb.extend(run_to(&mut b, data, &parts, 3));
        assert_eq!(la, lb, "the losses of each step");
        let resumed = State::load(&parts).unwrap();
        assert!(resumed.weights == a.weights, "weights after 3 steps");
        assert!(resumed.optimizer.buffers == a.optimizer.buffers && resumed.optimizer.step == 3, "Adam's state");
        let log = std::fs::read_to_string(parts.join("log.jsonl")).unwrap();
        assert_eq!(log.lines().count(), 3, "one log line per step: {log}");
        for dir in [whole, parts] {
            let _ = std::fs::remove_dir_all(dir);
        }
    }

    /// One fixed pair, always the same: the loss falls at least 10× in 40 steps.
    #[test]
    fn ganet1_overfits_one_pair() {
        struct One(Sample);
        impl Dataset for One {
            fn pairs(&self) -> Option<usize> {
                Some(1)
            }
            fn get(&self, _: u64) -> gastereo_core::Result<Sample> {
                Ok(self.0.clone())
            }
            fn describe(&self) -> String {
                "one pair".into()
            }
        }
        let s = settings((64, 128), 1, 32);
        let mut state = fresh(&s);
        state.settings.lr.drops.clear();
        let dir = temp_dir("overfit");
        let pair = gastereo_data::synth::scene(3, 64, 128, 32.0);
        let losses = run_to(&mut state, Arc::new(One(pair)), &dir, 40);
        let (first, last) = (losses[0], *losses.last().unwrap());
        println!("OVERFIT ganet-1: loss {first:.3} → {last:.3} in 40 steps");
        assert!(last * 10.0 <= first, "loss {first} → {last}");
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// A loss that is not finite is an error naming it, and leaves the weights and the optimizer as
/// they were.
#[test]
fn a_nan_loss_stops_the_step_and_changes_nothing() {
    let mut t = tiny(Arch::Ganet1, 1, 32, 32);
    // In the last layer: a NaN earlier would be stopped by a ReLU (max(NaN, 0) is 0).
    t.weights.get_mut("cost_agg.disp1.conv32x1.weight").unwrap().data_mut()[5] = f32::NAN;
    let tg = t.train_graph();
    let mut weights = t.weights.clone();
    let mut opt = gastereo_train::optim::Optimizer::new(gastereo_train::optim::Kind::ADAM);
    let mut exec = gastereo_cpu::CpuExecutor::new(0);
    let err = gastereo_train::step::step(&mut exec, &tg, &[t.batch.clone()], &mut weights, &mut opt, 1e-3, 8.0);
    assert!(err.unwrap_err().to_string().contains("loss is NaN"));
    let bits = |w: &HashMap<String, Tensor<f32>>, n: &str| w[n].data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert!(t.weights.keys().all(|n| bits(&weights, n) == bits(&t.weights, n)), "the weights moved");
    assert!(opt.step == 0 && opt.buffers.is_empty());
}

/// One training pass of GA-Net11 on the native CPU backend against PyTorch (ganet_reference.py in
/// training mode, float64) on a 96×192 crop of the Aloe pair at half resolution:
/// `tests/fixtures/ganet11_train_step.safetensors` (gen_train_fixture.py) holds each gradient's
/// norm and four seeded ±1 projections, and how far PyTorch's own float32 pass lies from them (the
/// floor). Tolerance per tensor, relative to its norm: 1e-3 + 8 × floor; the loss terms within
/// 1e-4.
#[test]
fn ganet11_training_pass_matches_pytorch() {
    use gastereo_models::preprocess::prepare;
    use safetensors::SafeTensors;
    let bytes =
        std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/ganet11_train_step.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let meta = header.metadata().clone().unwrap();
    let num = |k: &str| meta[k].parse::<usize>().unwrap();
    let (top, left, h, w, max_disp) = (num("top"), num("left"), num("height"), num("width"), num("max_disp"));
    let f64s = |name: &str| -> Vec<f64> {
        st.tensor(name).unwrap().data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect()
    };
    let half = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/middlebury2006-aloe/half");
    let crop = |planes: &[f32], channels: usize, full_w: usize, full_h: usize| {
        let mut out = Vec::with_capacity(channels * h * w);
        for c in 0..channels {
            for y in top..top + h {
                out.extend_from_slice(&planes[(c * full_h + y) * full_w + left..][..w]);
            }
        }
        out
    };
    let view = |name: &str| {
        let img = gastereo_io::images::read_rgb(&std::path::Path::new(half).join(name)).unwrap();
        let std = prepare(&img.planes, img.height, img.width, 1).unwrap();
        Tensor::from_vec(&[1, 3, h, w], crop(std.tensor.data(), 3, img.width, img.height))
    };
    let gt = gastereo_io::disparity::read(&std::path::Path::new(half).join("disp.png")).unwrap();
    let [gh, gw] = *gt.shape() else { unreachable!() };
    let batch = Batch {
        left: view("left.png"),
        right: view("right.png"),
        target: Tensor::from_vec(&[1, h, w], crop(gt.data(), 1, gw, gh)),
    };
    let training = ganet::build_training(Arch::Ganet11, max_disp, 1, h, w).unwrap();
    let weights = synthetic_weights(&training.graph, 7);
    let tg = with_backward(training, max_disp as f64).unwrap();
    let gpu = gastereo_gpu::Gpu::new(&gastereo_gpu::GpuOptions::default()).unwrap();
    let gpu_name = gpu.name().to_string();
    let executors: Vec<(String, Box<dyn Executor>)> = vec![
        ("native CPU".into(), Box::new(gastereo_cpu::CpuExecutor::new(0))),
        (gpu_name, Box::new(gastereo_gpu::executor::GpuExecutor::new(gpu))),
    ];
    for (backend, mut exec) in executors {
        exec.load(&weights).unwrap();
        let p = pass(exec.as_mut(), &tg, &batch, max_disp as f64).unwrap();
        let terms = f64s("terms64");
        for (k, (&got, &want)) in p.terms.iter().zip(&terms).enumerate() {
            assert!((got - want).abs() <= 1e-4 * want.abs(), "{backend}: loss term {k}: {got} vs PyTorch {want}");
        }
        let (mut margin, mut worst) = (f64::INFINITY, String::new());
        for (name, g) in &p.grads {
            let (norm, projections, floor) = (
                f64s(&format!("{name}/norm"))[0],
                f64s(&format!("{name}/projections")),
                f64s(&format!("{name}/floor"))[0],
            );
            let ours_norm = g.data().iter().map(|&v| (v as f64).powi(2)).sum::<f64>().sqrt();
            let mut err = (ours_norm - norm).abs();
            for (k, want) in projections.iter().enumerate() {
                let signs = gastereo_models::synthetic::uniforms(name, k as u64 + 1, g.numel());
                let got: f64 =
                    g.data().iter().zip(signs).map(|(&v, u)| if u < 0.5 { -(v as f64) } else { v as f64 }).sum();
                err = err.max((got - want).abs());
            }
            let (err, tol) = (err / norm.max(1e-30), 1e-3 + 8.0 * floor);
            assert!(err <= tol, "{backend}: {name} is {err:.1e} of its norm from PyTorch (float32 floor {floor:.1e})");
            if tol / err.max(1e-12) < margin {
                (margin, worst) = (tol / err.max(1e-12), format!("{name}: {err:.1e}, floor {floor:.1e}"));
            }
        }
        assert_eq!(
            p.grads.len(),
            st.names().iter().filter(|n| n.ends_with("/norm")).count(),
            "every gradient compared"
        );
        // The running statistics after the step, whole: the shared feature extractor's batch
        // norms updated once per view, left then right, as the official model calls it.
        let mut running_worst = (0.0f64, String::new());
        for (name, r) in &p.running {
            let (want, floor) = (f64s(&format!("{name}/after")), f64s(&format!("{name}/floor"))[0]);
            assert_eq!(want.len(), r.numel(), "{backend}: {name}");
            let norm = want.iter().map(|v| v * v).sum::<f64>().sqrt();
            let err = r.data().iter().zip(&want).map(|(&g, w)| (g as f64 - w).powi(2)).sum::<f64>().sqrt() / norm;
            let tol = 1e-5 + 8.0 * floor;
            assert!(
                err <= tol,
                "{backend}: running {name} is {err:.1e} of its norm from PyTorch (float32 floor {floor:.1e})"
            );
            if err > running_worst.0 {
                running_worst = (err, name.clone());
            }
        }
        assert_eq!(
            p.running.len(),
            st.names().iter().filter(|n| n.ends_with("/after")).count(),
            "every running statistic compared"
        );
        println!("TORCHCHECK ganet11 training pass on {backend}: loss {:?} vs {terms:?}; smallest margin {margin:.1}× in {worst}; {} running statistics, worst {:.1e} ({})", p.terms, p.running.len(), running_worst.0, running_worst.1);
    }
}

/// `--accumulate`: a step over the same batch twice averages two equal gradients, so it moves
/// the weights exactly as a step over it once; the running statistics are updated twice, as two
/// PyTorch forwards would.
#[test]
fn accumulating_a_batch_twice_is_one_step_of_it() {
    use gastereo_train::optim::{Kind, Optimizer};
    let t = tiny(Arch::Ganet1, 1, 32, 32);
    let tg = t.train_graph();
    let mut exec = gastereo_cpu::CpuExecutor::new(0);
    let run = |batches: &[Batch], exec: &mut gastereo_cpu::CpuExecutor| {
        let (mut weights, mut opt) = (t.weights.clone(), Optimizer::new(Kind::ADAM));
        gastereo_train::step::step(exec, &tg, batches, &mut weights, &mut opt, 1e-3, 8.0).unwrap();
        weights
    };
    let once = run(std::slice::from_ref(&t.batch), &mut exec);
    let twice = run(&[t.batch.clone(), t.batch.clone()], &mut exec);
    for (name, w) in &once {
        if trainable(name) {
            assert_eq!(w, &twice[name], "{name}");
        } else if name.ends_with("running_mean") {
            assert_ne!(w, &twice[name], "{name} is updated by each pass");
        }
    }
}

/// The official model calls its shared feature extractor once per view, so each of its batch
/// norms updates the running statistics twice a step, left then right: 0.81·old + 0.09·left +
/// 0.1·right (each view normalized by its own batch statistics). A batch norm used once updates
/// them to 0.9·old + 0.1·batch. Both are linear in the old statistics, which the batch's do not
/// depend on, so the slope between two runs from old statistics 0 and 1 tells which rule ran.
#[test]
fn shared_feature_batch_norms_update_their_statistics_once_per_view() {
    for arch in [Arch::Ganet11, Arch::Ganet1] {
        let t = tiny(arch, 2, 48, 48);
        let tg = t.train_graph();
        let mut exec = gastereo_cpu::CpuExecutor::new(0);
        let run = |old: f32, exec: &mut gastereo_cpu::CpuExecutor| {
            let mut weights = t.weights.clone();
            for (name, w) in weights.iter_mut() {
                if name.ends_with("running_mean") || name.ends_with("running_var") {
                    w.data_mut().iter_mut().for_each(|v| *v = old);
                }
            }
            exec.load(&weights).unwrap();
            let p = gastereo_train::step::pass(exec, &tg, &t.batch, t.max_disp as f64).unwrap();
            p.running.into_iter().collect::<HashMap<String, Tensor<f32>>>()
        };
        let (from0, from1) = (run(0.0, &mut exec), run(1.0, &mut exec));
        let names: Vec<&String> = from0.keys().collect();
        assert_eq!(names.len(), tg.running.len(), "{arch}: one update kept per statistic");
        let mut shared = 0;
        for name in names {
            let slope = if name.starts_with("feature.") { 0.81 } else { 0.9 };
            shared += usize::from(name.starts_with("feature."));
            for (a, b) in from0[name].data().iter().zip(from1[name].data()) {
                assert!(((b - a) - slope).abs() < 1e-5, "{arch}: {name} moved by {} per unit of old", b - a);
            }
        }
        assert!(shared > 0, "{arch}: no batch norm of the shared feature extractor");
    }
}
