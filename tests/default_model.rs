//! The built-in model: what its metadata says, that it beats a trivial guess on held-out
//! synthetic scenes (seeds no training run uses), and that it behaves on awkward inputs.

use gastereo::auto_range::Found;
use gastereo::default_model;
use gastereo::engine::Engine;
use gastereo::scale::Range;
use gastereo_cpu::CpuExecutor;
use gastereo_data::dataset::Synthetic;
use gastereo_data::synth::Mix;
use gastereo_data::{Dataset, Sample};
use gastereo_io::images::RgbImage;
use gastereo_models::Arch;
use gastereo_train::metrics::sums;
use gastereo_train::sparsification::Pixels;

fn engine(max_disp: usize) -> Engine {
    let ckpt = default_model::load().unwrap();
    let window = gastereo::regression::window(&ckpt, None).unwrap();
    let median = gastereo::weighted_median::settings(&ckpt, None, None).unwrap();
    let fit = gastereo::border::fit(&ckpt, None).unwrap();
    Engine::new(&ckpt, ckpt.arch.unwrap(), max_disp, Box::new(CpuExecutor::new(0)))
        .unwrap()
        .with_regression_window(window)
        .with_border_fit(fit)
        .with_weighted_median(median)
}

fn images(s: &Sample) -> (RgbImage, RgbImage) {
    let rgb = |planes: &[f32]| RgbImage { width: s.width, height: s.height, planes: planes.to_vec() };
    (rgb(&s.left), rgb(&s.right))
}

#[test]
fn built_in_model_says_what_it_is() {
    let ckpt = default_model::load().unwrap();
    assert_eq!(ckpt.arch, Some(Arch::Ganet1Refined2));
    assert_eq!(ckpt.max_disp, Some(192));
    assert!(default_model::name().unwrap().starts_with("gastereo-ganet1r2-synthetic-"));
    for key in ["trained", "train.step", "train.seed", "train.crop"] {
        assert!(ckpt.meta.get(key).is_some_and(|v| !v.is_empty()), "no {key} in the metadata");
    }
    assert!(gastereo::regression::window(&ckpt, None).unwrap().is_some(), "no regression window");
    let median = gastereo::weighted_median::settings(&ckpt, None, None).unwrap().expect("a weighted median");
    assert!(median.by_confidence.is_some(), "a weighted median not weighed by confidence");
    assert!(gastereo::border::fit(&ckpt, None).unwrap().is_some(), "no fit of the left border");
}

/// Odd sizes a little under the last training crop (padded inside the engine), disparities up to
/// 192 as there, at the shipped maximum disparity; 8 scenes, since one in three or so has a
/// background too plain to match, and a mean over three was mostly their luck.
#[test]
fn built_in_model_beats_a_constant_guess_on_held_out_scenes() {
    let mut engine = engine(192);
    let scenes =
        Synthetic { seed: 7_000_001, height: 125, width: 381, max_disp: 192.0, zoom: 1.0, mix: Mix::default() };
    let (mut model, mut median) = (0.0, 0.0);
    for i in 0..8 {
        let s = scenes.get(i).unwrap();
        let (l, r) = images(&s);
        let disp = engine.infer(&l, &r).unwrap().disparity;
        let mut gt: Vec<f32> = s.disp.iter().copied().filter(|d| *d > 0.0).collect();
        gt.sort_by(f32::total_cmp);
        let guess = vec![gt[gt.len() / 2]; s.disp.len()];
        model += sums(disp.data(), &s.disp).metrics().epe;
        median += sums(&guess, &s.disp).metrics().epe;
    }
    eprintln!("DEFAULTMODEL held-out EPE {:.2} px, the median guess {:.2} px", model / 8.0, median / 8.0);
    assert!(model < 0.75 * median, "EPE {model} against the median guess's {median}");
}

/// The confidence means something: on held-out synthetic scenes (both generators), removing the
/// least confident pixels first lowers the bad-2 of the kept ones to at most half of what a
/// random order keeps (the sparsification area, `eval`), and their EPE to under three quarters
/// (the EPE's few large errors are often confidently wrong: 0.53× here); the disparity is the one
/// computed without it, and the confidence lies in [0, 1].
#[test]
fn built_in_models_confidence_ranks_its_errors() {
    let mut sure = engine(192).with_confidence(true);
    let mut plain = engine(192);
    let mix = Mix { solid: 0.5, ..Mix::default() };
    let scenes = Synthetic { seed: 7_000_004, height: 96, width: 224, max_disp: 96.0, zoom: 1.0, mix };
    let mut pixels = Pixels::default();
    for i in 0..4 {
        let s = scenes.get(i).unwrap();
        let (l, r) = images(&s);
        let run = sure.infer(&l, &r).unwrap();
        let conf = run.confidence.expect("a confidence");
        assert_eq!(run.disparity, plain.infer(&l, &r).unwrap().disparity, "scene {i}: the confidence changed the map");
        assert!(conf.data().iter().all(|c| (0.0..=1.0 + 1e-6).contains(c)), "scene {i}: a confidence outside [0, 1]");
        pixels.add(run.disparity.data(), conf.data(), &s.disp);
    }
    let curves = pixels.curves().unwrap();
    for (what, c, most) in [("bad-2", &curves.bad2, 0.5), ("EPE", &curves.epe, 0.75)] {
        eprintln!(
            "DEFAULTMODEL sparsification {what}: area {:.3}, random {:.3}, oracle {:.3}",
            c.area(),
            c.random,
            c.oracle_area()
        );
        assert!(c.area() <= most * c.random, "{what}: area {} against random's {}", c.area(), c.random);
    }
}

/// A pair whose disparities reach 64 is run up-sampled by the model's `max_scale` with its 192
/// planes, and comes back at its size more accurate than at its size (held-out D in docs/model-card.md).
#[test]
fn built_in_model_up_samples_pairs_with_small_disparities() {
    let ckpt = default_model::load().unwrap();
    let arch = ckpt.arch.unwrap();
    let range = Range::plan(&ckpt, arch, Some(64), None).unwrap();
    let max_scale: f32 = ckpt.meta[gastereo::scale::MAX_SCALE_KEY].parse().unwrap();
    assert!(max_scale > 1.0);
    assert_eq!((range.scale, range.planes), (max_scale, 192));
    let mut up = engine(range.planes).with_range(range);
    let mut plain = engine(192);
    let scenes = Synthetic { seed: 7_000_003, height: 93, width: 251, max_disp: 64.0, zoom: 1.0, mix: Mix::default() };
    let (mut at_size, mut up_sampled) = (0.0, 0.0);
    for i in 0..8 {
        let s = scenes.get(i).unwrap();
        let (l, r) = images(&s);
        let disp = up.infer(&l, &r).unwrap().disparity;
        assert_eq!(disp.shape(), [s.height, s.width]);
        up_sampled += sums(disp.data(), &s.disp).metrics().epe / 8.0;
        at_size += sums(plain.infer(&l, &r).unwrap().disparity.data(), &s.disp).metrics().epe / 8.0;
    }
    eprintln!("DEFAULTMODEL range 64: EPE {at_size:.2} px at the pair's size, {up_sampled:.2} px at {max_scale}×");
    assert!(up_sampled < at_size, "EPE {up_sampled} at {max_scale}× against {at_size}");
}

/// A dark pair, a nearly flat pair and a tiny pair: finite disparities in [0, max], and a map that
/// follows the scene where there is one.
#[test]
fn built_in_model_behaves_on_awkward_pairs() {
    let mut engine = engine(192);
    let s = Synthetic { seed: 7_000_002, height: 75, width: 131, max_disp: 60.0, zoom: 1.0, mix: Mix::default() }
        .get(0)
        .unwrap();
    let dark = |p: &[f32]| p.iter().map(|v| v * 0.02).collect::<Vec<_>>();
    let flat = |p: &[f32]| p.iter().map(|v| 0.5 + 0.003 * v).collect::<Vec<_>>();
    let cases = [
        ("dark", Sample { left: dark(&s.left), right: dark(&s.right), ..s.clone() }, true),
        ("flat", Sample { left: flat(&s.left), right: flat(&s.right), ..s.clone() }, false),
        (
            "tiny",
            Sample { height: 5, width: 7, left: vec![0.3; 105], right: vec![0.6; 105], disp: vec![0.0; 35] },
            false,
        ),
    ];
    for (what, sample, textured) in cases {
        let (l, r) = images(&sample);
        let disp = engine.infer(&l, &r).unwrap().disparity;
        assert_eq!(disp.numel(), sample.height * sample.width, "{what}");
        let (lo, hi) = disp.data().iter().fold((f32::MAX, f32::MIN), |(a, b), &d| (a.min(d), b.max(d)));
        assert!(disp.data().iter().all(|d| d.is_finite() && (0.0..=192.0).contains(d)), "{what}: {lo}…{hi}");
        if textured {
            assert!(hi - lo > 5.0, "{what}: a constant map ({lo}…{hi})");
            let epe = sums(disp.data(), &sample.disp).metrics().epe;
            eprintln!("DEFAULTMODEL {what}: EPE {epe:.2} px");
        }
    }
}

/// The first scene of `scenes` whose ground truth reaches past `at_least` px, and its largest
/// disparity.
fn scene_reaching(scenes: &Synthetic, at_least: f32) -> (Sample, f32) {
    (0..32)
        .map(|i| scenes.get(i).unwrap())
        .map(|s| {
            let top = s.disp.iter().copied().filter(|d| d.is_finite()).fold(0.0, f32::max);
            (s, top)
        })
        .find(|(_, top)| *top > at_least)
        .expect("a scene reaching that far")
}

/// Without a range given, a pair whose disparities pass the model's 192 planes gets a range that
/// covers them (more planes at its size), and comes out better than with the model's own range.
#[test]
fn built_in_model_finds_a_range_past_its_planes() {
    let ckpt = default_model::load().unwrap();
    let max_scale: f32 = ckpt.meta[gastereo::scale::MAX_SCALE_KEY].parse().unwrap();
    let scenes = Synthetic { seed: 7_000_004, height: 96, width: 400, max_disp: 260.0, zoom: 1.0, mix: Mix::default() };
    let (s, top) = scene_reaching(&scenes, 200.0);
    let (l, r) = images(&s);
    let found = engine(192).with_auto_range(max_scale).infer(&l, &r).unwrap();
    let fixed = engine(192).infer(&l, &r).unwrap();
    let (a, b) = (sums(found.disparity.data(), &s.disp).metrics(), sums(fixed.disparity.data(), &s.disp).metrics());
    eprintln!(
        "DEFAULTMODEL range to {top:.0} px: {} — bad-2 {:.1} % against {:.1} % at 192",
        found.describe(),
        a.bad2,
        b.bad2
    );
    assert!(matches!(found.found, Found::Estimated { .. }), "{:?}", found.found);
    assert!(found.range.max_disp as f32 >= 0.9 * top && found.range.max_disp as f32 <= 1.6 * top, "{:?}", found.range);
    assert!(found.range.planes as f32 / found.range.scale >= 0.9 * top, "{:?}", found.range);
    assert!(a.bad2 < b.bad2 && a.epe < b.epe, "found: {a:?}; the model's range: {b:?}");
}

/// Without a range given, a pair whose disparities stay under 30 px is up-sampled as far as the
/// weights allow, and comes out better than at its size with the model's 192 planes.
#[test]
fn built_in_model_finds_a_small_range_and_up_samples() {
    let ckpt = default_model::load().unwrap();
    let max_scale: f32 = ckpt.meta[gastereo::scale::MAX_SCALE_KEY].parse().unwrap();
    let scenes = Synthetic { seed: 7_000_005, height: 96, width: 256, max_disp: 28.0, zoom: 1.0, mix: Mix::default() };
    let mut auto = engine(192).with_auto_range(max_scale);
    let mut plain = engine(192);
    let (mut found, mut at_size) = (0.0, 0.0);
    for i in 0..4 {
        let s = scenes.get(i).unwrap();
        let (l, r) = images(&s);
        let inferred = auto.infer(&l, &r).unwrap();
        assert_eq!(inferred.range.scale, max_scale, "{}", inferred.describe());
        assert!(inferred.range.max_disp < 60, "{}", inferred.describe());
        found += sums(inferred.disparity.data(), &s.disp).metrics().bad2 / 4.0;
        at_size += sums(plain.infer(&l, &r).unwrap().disparity.data(), &s.disp).metrics().bad2 / 4.0;
    }
    eprintln!("DEFAULTMODEL range under 28 px: bad-2 {found:.1} % found, {at_size:.1} % at the pair's size");
    assert!(found < at_size, "bad-2 {found} with the range found against {at_size}");
}

/// A pair with no texture has no range to find: the model's full range at its size, and a
/// summary that says so.
#[test]
fn built_in_model_falls_back_to_its_full_range_on_a_flat_pair() {
    let ckpt = default_model::load().unwrap();
    let (w, h) = (160, 64);
    let flat = RgbImage { width: w, height: h, planes: vec![0.4; 3 * w * h] };
    let inferred = engine(192).with_auto_range(2.0).infer(&flat, &flat).unwrap();
    assert!(matches!(inferred.found, Found::Untrusted { .. }), "{:?}", inferred.found);
    assert_eq!((inferred.range.scale, inferred.range.planes), (1.0, ckpt.max_disp.unwrap()));
    assert!(inferred.describe().contains("no range found"), "{}", inferred.describe());
}

/// `scripts/package_default_model.py --half` (how the built-in model fits the assets): the same
/// tensors as float16, each value its float32 rounded to the nearest half, and the metadata; on the
/// float32 weights the built-in model was packaged from.
#[test]
fn packaging_in_half_precision_rounds_every_weight_to_the_nearest_half() {
    let dir = std::env::temp_dir().join(format!("gastereo-half-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (full, half) = ("checkpoints/run18-step300.safetensors", dir.join("half.safetensors"));
    let status = std::process::Command::new("python3")
        .args(["scripts/package_default_model.py", full])
        .arg(&half)
        .args(["--name", "half-test", "--max-disp", "192", "--trained", "a test", "--half"])
        .status()
        .expect("python3");
    assert!(status.success());
    assert!(std::fs::metadata(&half).unwrap().len() < std::fs::metadata(full).unwrap().len() * 6 / 10);
    let a = gastereo_models::weights::load_safetensors(std::path::Path::new(full)).unwrap();
    let b = gastereo_models::weights::load_safetensors(&half).unwrap();
    assert_eq!(b.meta["name"], "half-test");
    assert_eq!(a.tensors.keys().collect::<Vec<_>>(), b.tensors.keys().collect::<Vec<_>>());
    for (name, t) in &a.tensors {
        let h = &b.tensors[name];
        assert_eq!(t.shape(), h.shape(), "{name}");
        for (&x, &y) in t.data().iter().zip(h.data()) {
            // Half has 11 significant bits; below 2^-14 it is subnormal, spaced 2^-24.
            let spacing = (x.abs() * 2f32.powi(-10)).max(2f32.powi(-24));
            assert!((x - y).abs() <= spacing / 2.0, "{name}: {x} became {y}");
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}
