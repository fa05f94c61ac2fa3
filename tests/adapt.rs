//! `gastereo adapt`: its loss against an independent PyTorch version
//! (tests/fixtures/gen_adapt_fixture.py, float64, autograd), the given-gradient training graph
//! against finite differences, and adapting itself (it lowers a withheld error; it never reads
//! ground truth).

use gastereo_adapt::loss::{loss, visible, Anchor, Weights};
use gastereo_core::Tensor;
use safetensors::SafeTensors;

fn fixture() -> impl Fn(&str) -> Tensor<f64> {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/adapt_loss.safetensors")).unwrap();
    move |name: &str| {
        let st = SafeTensors::deserialize(&bytes).unwrap();
        let v = st.tensor(name).unwrap();
        let data = v.data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap())).collect();
        Tensor::from_vec(v.shape(), data)
    }
}

/// The largest difference between `a` and `b`, relative to `b`'s largest magnitude.
fn relative(a: &Tensor<f32>, b: &Tensor<f64>) -> f64 {
    let scale = b.data().iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.data().iter().zip(b.data()).map(|(&x, &y)| (x as f64 - y).abs()).fold(0.0, f64::max) / scale
}

#[test]
fn adapt_loss_terms_and_gradients_match_pytorch() {
    let f = fixture();
    let (left, right, disp) = (f("left").to_f32(), f("right").to_f32(), f("disp").to_f32());
    let anchor = Anchor { disparity: f("anchor_disp").to_f32(), mask: f("anchor_mask").to_f32() };
    let counted = f("counted").to_f32();
    let vis: Vec<f64> = visible(&disp).iter().map(|&v| v as u8 as f64).collect();
    assert_eq!(vis, f("visible").data(), "the occlusion mask");
    assert!(vis.contains(&0.0) && vis.contains(&1.0), "the fixture has both kinds of pixel");
    let only = |p: f64, s: f64, a: f64| Weights { photometric: p, smoothness: s, anchor: a, ..Weights::default() };
    for (name, w) in
        [("photometric", only(1.0, 0.0, 0.0)), ("smoothness", only(0.0, 1.0, 0.0)), ("anchor", only(0.0, 0.0, 1.0))]
    {
        assert_eq!(Weights::default().ssim, 0.85);
        assert_eq!(Weights::default().edge, 10.0);
        let l = loss(&left, &right, &disp, &counted, &anchor, &w).unwrap();
        let expected = f(name).data()[0];
        assert!((l.total - expected).abs() < 1e-6 * expected.abs(), "{name}: {} against PyTorch's {expected}", l.total);
        let err = relative(&l.gradient, &f(&format!("{name}_grad")));
        assert!(err < 1e-5, "{name}'s gradient: {err:.2e} of its largest from PyTorch's");
        assert!(l.gradient.data().iter().any(|&g| g != 0.0), "{name}: a gradient at all");
    }
    // Weighted: the sum of the weighted terms, and of their gradients.
    let w = only(1.0, 0.5, 0.25);
    let l = loss(&left, &right, &disp, &counted, &anchor, &w).unwrap();
    let want = f("photometric").data()[0] + 0.5 * f("smoothness").data()[0] + 0.25 * f("anchor").data()[0];
    assert!((l.total - want).abs() < 1e-6 * want);
    assert!((l.anchor - f("anchor").data()[0]).abs() < 1e-6, "each term is reported unweighted");
}

fn to_f64(t: &Tensor<f32>) -> Tensor<f64> {
    Tensor::from_vec(t.shape(), t.data().iter().map(|&v| v as f64).collect())
}

/// The training graph fed a disparity gradient, with its batch norms frozen (GA-Net-1r2, the
/// built-in architecture): each parameter's gradient against central differences of
/// `Σ gy · D(weights)` at a seeded entry, f64 on the reference; no gradient for a batch norm's
/// weights, no running statistic updated.
#[test]
fn adapt_given_gradient_with_frozen_batch_norms_matches_finite_differences() {
    use gastereo_models::{ganet, synthetic::synthetic_weights, Arch};
    use gastereo_train::autodiff::{with_given_gradient, DISPARITY_GRADIENT};
    let (n, h, w, max_disp) = (1, 48, 48, 12);
    let g = with_given_gradient(ganet::build_training_with(Arch::Ganet1Refined2, max_disp, n, h, w, true).unwrap())
        .unwrap();
    assert!(g.running.is_empty(), "frozen batch norms update no running statistics");
    assert!(!g.grads.is_empty());
    for (name, _) in &g.grads {
        let bn = name.ends_with("running_mean") || name.ends_with("running_var");
        assert!(!bn, "{name}");
    }
    let weights = synthetic_weights(&g.graph, 3);
    let bn_weights: Vec<&String> = weights.keys().filter(|k| k.ends_with("running_var")).collect();
    assert!(!bn_weights.is_empty(), "the architecture has batch norms");
    for v in bn_weights {
        let gamma = v.replace("running_var", "weight");
        assert!(!g.grads.iter().any(|(n, _)| *n == gamma), "{gamma} is frozen");
    }
    let mut rng = gastereo_core::SeededRng::new(17);
    let mut feeds: std::collections::HashMap<String, Tensor<f64>> =
        weights.iter().map(|(k, v)| (k.clone(), to_f64(v))).collect();
    feeds.insert("left".into(), to_f64(&rng.uniform(&[n, 3, h, w], -1.5, 1.5)));
    feeds.insert("right".into(), to_f64(&rng.uniform(&[n, 3, h, w], -1.5, 1.5)));
    let gy = to_f64(&rng.uniform(&[n, h, w], -1.0, 1.0));
    feeds.insert(DISPARITY_GRADIENT.into(), gy.clone());
    let out = gastereo_ref::executor::run(&g.graph, &feeds).unwrap();
    let objective = |f: &std::collections::HashMap<String, Tensor<f64>>| {
        let d = gastereo_ref::executor::run(&g.forward, f).unwrap().pop().unwrap();
        d.data().iter().zip(gy.data()).map(|(a, b)| a * b).sum::<f64>()
    };
    let mut probed = 0;
    for (j, (name, k)) in g.grads.iter().enumerate() {
        // Every fifth tensor and the last, at one seeded entry each.
        if j % 5 != 0 && j + 1 != g.grads.len() {
            continue;
        }
        let grad = &out[*k];
        let i = rng.usize(0..=grad.numel() - 1);
        let step = 1e-7;
        let at = |delta: f64| {
            let mut f = feeds.clone();
            f.get_mut(name).unwrap().data_mut()[i] += delta;
            objective(&f)
        };
        let fd = (at(step) - at(-step)) / (2.0 * step);
        let an = grad.data()[i];
        assert!(
            (fd - an).abs() <= 1e-6 + 1e-4 * fd.abs().max(an.abs()),
            "{name}[{i}]: analytic {an:e}, finite differences {fd:e}"
        );
        probed += 1;
    }
    assert!(probed >= 5, "{probed} probes");
}

fn gastereo(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_gastereo")).args(args).output().unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gastereo-adapt-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// One synthetic scene (seeded) of `size` in `dir`: `000000_left.png`, `_right.png`, `_disp.pfm`.
fn scene(dir: &std::path::Path, size: &str, max_disp: &str) {
    let o = gastereo(&[
        "synth",
        "--out",
        dir.to_str().unwrap(),
        "--count",
        "1",
        "--seed",
        "4242",
        "--size",
        size,
        "--max-disp",
        max_disp,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// Refusals come in one line, naming what is wrong, before any model runs.
#[test]
fn adapt_refuses_bad_pairs_and_outputs_in_one_line() {
    let dir = scratch("refusals");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = dir.join("adapted.safetensors");
    let o = gastereo(&["adapt", "--data", empty.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert!(e.contains("holds no pairs") && e.lines().count() == 1, "{e}");
    // A pair whose views differ in size, in a list file.
    scene(&dir, "48x96", "16");
    let small = image::open(dir.join("000000_right.png")).unwrap().crop_imm(0, 0, 90, 48);
    small.save(dir.join("narrow.png")).unwrap();
    std::fs::write(dir.join("pairs.txt"), "000000_left.png narrow.png\n").unwrap();
    let list = dir.join("pairs.txt");
    let o = gastereo(&["adapt", "--data", list.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("line 1") && e.contains("96×48") && e.contains("90×48"), "{e}");
    assert!(e.lines().count() == 1 && !e.contains("starting model"), "refused before the model runs: {e}");
    // An output in a folder that does not exist: refused before the pairs are even looked for.
    let nowhere = dir.join("no/such/folder/adapted.safetensors");
    let o = gastereo(&["adapt", "--data", empty.to_str().unwrap(), "-o", nowhere.to_str().unwrap()]);
    let e = stderr(&o);
    assert!(!o.status.success() && e.contains("no such folder") && e.lines().count() == 1, "{e}");
    assert!(!out.exists() && !dir.join("adapted.run").exists(), "nothing written");
}

/// Ground truth in a layout is never read: a Middlebury scene whose `disp0GT.pfm` is garbage, which
/// `eval` refuses, adapts all the same (and the run records no ground truth anywhere).
#[test]
fn adapt_never_reads_ground_truth() {
    let dir = scratch("poisoned");
    scene(&dir, "96x192", "32");
    let scenes = dir.join("scenes");
    let s = scenes.join("one");
    std::fs::create_dir_all(&s).unwrap();
    std::fs::copy(dir.join("000000_left.png"), s.join("im0.png")).unwrap();
    std::fs::copy(dir.join("000000_right.png"), s.join("im1.png")).unwrap();
    std::fs::write(s.join("disp0GT.pfm"), b"PF\n99999999 99999999\n-1.0\nnot a disparity").unwrap();
    let o = gastereo(&["eval", "--data", scenes.to_str().unwrap(), "--device", "cpu"]);
    assert!(!o.status.success(), "eval reads the poisoned ground truth: {}", stderr(&o));
    let out = dir.join("adapted.safetensors");
    let args =
        ["adapt", "--data", scenes.to_str().unwrap(), "-o", out.to_str().unwrap(), "--steps", "2", "--device", "cpu"];
    let o = gastereo(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("on 1 pair ("), "{}", stderr(&o));
    let model = gastereo_models::weights::load_safetensors(&out).unwrap();
    assert_eq!(model.meta.get("train.step").map(String::as_str), Some("2"));
    assert!(model.meta["adapted"].contains("scenes"), "{:?}", model.meta.get("adapted"));
    // It runs as `infer --model`, with the starting model's range finding and filters.
    assert_eq!(model.meta.get("max_scale").map(String::as_str), Some("1.75"));
    let disp = dir.join("d.pfm");
    let o = gastereo(&[
        "infer",
        s.join("im0.png").to_str().unwrap(),
        s.join("im1.png").to_str().unwrap(),
        "-o",
        disp.to_str().unwrap(),
        "--model",
        out.to_str().unwrap(),
        "--device",
        "cpu",
    ]);
    assert!(o.status.success() && disp.exists(), "{}", stderr(&o));
}

/// A run stopped and resumed (`--resume`) ends with the weights of one that ran through: the
/// crops are drawn from the seed and the step, the optimizer's state is in the checkpoint.
#[test]
fn adapt_resumed_is_bit_identical_to_uninterrupted() {
    let dir = scratch("resume");
    scene(&dir, "96x192", "32");
    let list = dir.join("list.txt");
    let run = |out: &std::path::Path, steps: &str, resume: bool| {
        let mut args = vec!["adapt", "-o", out.to_str().unwrap(), "--steps", steps, "--device", "cpu", "--lr", "1e-4"];
        match resume {
            true => args.push("--resume"),
            false => args.extend(["--data", list.to_str().unwrap()]),
        }
        let o = gastereo(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        gastereo_models::weights::load_safetensors(out).unwrap()
    };
    let through = run(&dir.join("through.safetensors"), "3", false);
    let first = run(&dir.join("stopped.safetensors"), "1", false);
    let resumed = run(&dir.join("stopped.safetensors"), "3", true);
    assert_eq!(resumed.meta.get("train.step").map(String::as_str), Some("3"));
    let moved = through.tensors.iter().filter(|(k, v)| first.tensors[*k].data() != v.data()).count();
    assert!(moved > 0, "the steps change the weights");
    for (name, t) in &through.tensors {
        assert!(t.data() == resumed.tensors[name].data(), "{name} differs after the resume");
    }
    let o = gastereo(&["adapt", "-o", dir.join("stopped.safetensors").to_str().unwrap(), "--steps", "3", "--resume"]);
    assert!(!o.status.success() && stderr(&o).contains("at step 3 already"), "{}", stderr(&o));
}
