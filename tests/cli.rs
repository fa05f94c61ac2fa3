//! The `gastereo` command end to end, on a small crop of the Aloe pair with deterministic weights:
//! every output format, repeatability, devices, batch mode and the error paths.

use gastereo_core::Tensor;
use gastereo_io::disparity;
use gastereo_models::synthetic::synthetic_weights;
use gastereo_models::weights::{save_safetensors, Checkpoint};
use gastereo_models::{ganet, Arch};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ALOE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/middlebury2006-aloe");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gastereo-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn gastereo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gastereo")).args(args).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A `w × h` crop of an Aloe view at (x0, y0), as PNG.
fn crop(view: &str, dir: &Path, w: u32, h: u32) -> PathBuf {
    let img = image::open(Path::new(ALOE).join(view)).expect("the Aloe pair in assets/").to_rgb8();
    let out = dir.join(view.replace(".jpg", ".png"));
    image::imageops::crop_imm(&img, 600, 500, w, h).to_image().save(&out).unwrap();
    out
}

/// Deterministic GA-Net11 weights (max disparity 12) as safetensors.
fn weights(dir: &Path) -> PathBuf {
    let graph = ganet::build(Arch::Ganet11, 12, 1, 48, 48).unwrap();
    let tensors = synthetic_weights(&graph, 3).into_iter().collect();
    let path = dir.join("ganet11.safetensors");
    save_safetensors(
        &path,
        &Checkpoint {
            path: path.clone(),
            tensors,
            arch: Some(Arch::Ganet11),
            max_disp: Some(12),
            meta: Default::default(),
        },
    )
    .unwrap();
    path
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn max_diff(a: &Tensor<f32>, b: &Tensor<f32>) -> f32 {
    assert_eq!(a.shape(), b.shape());
    a.data().iter().zip(b.data()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn cli_infer_writes_every_format_with_the_same_values() {
    let dir = scratch("formats");
    let (left, right, model) = (crop("left.jpg", &dir, 61, 50), crop("right.jpg", &dir, 61, 50), weights(&dir));
    let out = |ext: &str| dir.join(format!("disp.{ext}"));
    let color = dir.join("disp_color.png");
    let o = gastereo(&[
        "infer",
        s(&left),
        s(&right),
        "-o",
        s(&out("exr")),
        "-o",
        s(&out("pfm")),
        "-o",
        s(&out("npy")),
        "-o",
        s(&out("png")),
        "--model",
        s(&model),
        "--color",
        s(&color),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let reference = disparity::read(&out("exr")).unwrap();
    assert_eq!(reference.shape(), [50, 61]);
    assert!(reference.data().iter().all(|v| v.is_finite()));
    assert_eq!(image::open(&color).unwrap().width(), 61);
    for ext in ["pfm", "npy"] {
        assert_eq!(disparity::read(&out(ext)).unwrap(), reference, "{ext} differs from the EXR");
    }
    // KITTI's PNG: d·256 rounded, and at least 1/256 where d is below that (0 means invalid).
    let png = disparity::read(&out("png")).unwrap();
    for (&p, &r) in png.data().iter().zip(reference.data()) {
        assert!((p - r.max(1.0 / 256.0)).abs() <= 0.5 / 256.0 + 1e-6, "png {p} vs {r}");
    }
}

#[test]
fn cli_infer_is_bit_identical_across_runs_and_close_across_devices() {
    let dir = scratch("repeat");
    let (left, right, model) = (crop("left.jpg", &dir, 50, 40), crop("right.jpg", &dir, 50, 40), weights(&dir));
    let run = |device: &[&str], name: &str| {
        let out = dir.join(name);
        let mut args = vec!["infer", s(&left), s(&right), "-o", s(&out), "--model", s(&model), "--device"];
        args.extend_from_slice(device);
        let o = gastereo(&args);
        assert!(o.status.success(), "{device:?}: {}", stderr(&o));
        std::fs::read(&out).unwrap()
    };
    assert_eq!(run(&["gpu"], "a.npy"), run(&["gpu"], "b.npy"), "two GPU runs differ");
    let native = run(&["cpu", "--threads", "1"], "c.npy");
    assert_eq!(native, run(&["cpu", "--threads", "3"], "d.npy"), "the CPU backend with 1 and 3 threads differs");
    assert_eq!(native, run(&["cpu"], "e.npy"), "the CPU backend with 1 thread and all cores differs");
    run(&["ref"], "f.npy");
    let read = |name: &str| disparity::read(&dir.join(name)).unwrap();
    let (g, c, r) = (read("a.npy"), read("c.npy"), read("f.npy"));
    assert!(max_diff(&g, &r) <= 0.01, "GPU and reference differ by {} px", max_diff(&g, &r));
    assert!(max_diff(&c, &r) <= 0.01, "CPU backend and reference differ by {} px", max_diff(&c, &r));
}

/// With lavapipe as the only adapter, `auto` runs on the native CPU backend and says so; without
/// XDG_RUNTIME_DIR (a server shell) Mesa's complaint does not get through.
#[test]
fn cli_auto_prefers_the_cpu_backend_to_an_emulated_gpu() {
    let dir = scratch("auto");
    let (left, right, model) = (crop("left.jpg", &dir, 40, 30), crop("right.jpg", &dir, 40, 30), weights(&dir));
    let out = dir.join("d.exr");
    let o = Command::new(env!("CARGO_BIN_EXE_gastereo"))
        .args(["infer", s(&left), s(&right), "-o", s(&out), "--model", s(&model)])
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("on native CPU") && err.contains("emulates a GPU"), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
    let o = Command::new(env!("CARGO_BIN_EXE_gastereo")).arg("devices").env_remove("XDG_RUNTIME_DIR").output().unwrap();
    let (out, err) = (String::from_utf8_lossy(&o.stdout), stderr(&o));
    assert!(o.status.success() && err.is_empty(), "devices printed {err:?}");
    assert!(out.contains("llvmpipe") && out.contains("--device cpu   native CPU backend, "), "{out}");
}

/// A run that cannot fit in memory is refused before it starts, in one line.
#[test]
fn cli_refuses_a_cpu_run_larger_than_the_machine() {
    let dir = scratch("huge");
    let model = weights(&dir);
    let big = dir.join("big.png");
    image::RgbImage::new(4000, 3000).save(&big).unwrap();
    let started = std::time::Instant::now();
    let out = dir.join("d.exr");
    let args = ["infer", s(&big), s(&big), "-o", s(&out), "--model", s(&model), "--max-disp", "192", "--device", "cpu"];
    fails_with(&args, "GiB available");
    assert!(started.elapsed().as_secs() < 30, "took {:?} to refuse", started.elapsed());
}

#[test]
fn cli_batch_mode_shards_the_list() {
    let dir = scratch("batch");
    let (left, right, model) = (crop("left.jpg", &dir, 40, 30), crop("right.jpg", &dir, 40, 30), weights(&dir));
    let list = dir.join("pairs.txt");
    std::fs::copy(&left, dir.join("second.png")).unwrap();
    // The second line has the ground-truth column of an `eval` list.
    std::fs::write(&list, format!("{} {}\n\nsecond.png {} gt.pfm\n", s(&left), s(&right), s(&right))).unwrap();
    let out = dir.join("out");
    let o = gastereo(&["infer", "--list", s(&list), "--out-dir", s(&out), "--model", s(&model), "--shard", "2/2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("second.exr").exists() && !out.join("left.exr").exists());
    let o = gastereo(&["infer", "--list", s(&list), "--out-dir", s(&out), "--model", s(&model), "--format", "pfm"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("left.pfm").exists() && out.join("second.pfm").exists());
}

/// A batch job's log (stderr, no terminal) names each failed pair by its line, shows progress as
/// plain lines, and the other pairs are written.
#[test]
fn cli_batch_mode_logs_failures_without_a_terminal() {
    let dir = scratch("batch-log");
    let (left, right, model) = (crop("left.jpg", &dir, 40, 30), crop("right.jpg", &dir, 40, 30), weights(&dir));
    std::fs::copy(&left, dir.join("second.png")).unwrap();
    std::fs::write(dir.join("unreadable.png"), b"not a png").unwrap();
    let list = dir.join("pairs.txt");
    let pairs = format!("{l} {r}\nsecond.png {r}\nunreadable.png {r}\nmissing.png {r}\n", l = s(&left), r = s(&right));
    std::fs::write(&list, pairs).unwrap();
    let out = dir.join("out");
    let o = gastereo(&["infer", "--list", s(&list), "--out-dir", s(&out), "--model", s(&model)]);
    let err = stderr(&o);
    assert!(!o.status.success());
    for needle in
        ["pairs.txt line 3: ", "unreadable.png", "pairs.txt line 4: ", "missing.png", "4/4 pairs done, 2 failed"]
    {
        assert!(err.contains(needle), "the log does not say {needle:?}: {err}");
    }
    assert!(err.trim_end().ends_with("error: 2 of 4 pairs failed (see above); the others were written"), "{err}");
    assert!(out.join("left.exr").exists() && out.join("second.exr").exists());
}

/// Without --model, `infer` runs the built-in model and names it.
#[test]
fn cli_infers_with_the_built_in_model() {
    let dir = scratch("built-in");
    let (left, right) = (crop("left.jpg", &dir, 72, 40), crop("right.jpg", &dir, 72, 40));
    let out = dir.join("d.pfm");
    let o = gastereo(&["infer", s(&left), s(&right), "-o", s(&out), "--device", "cpu"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ckpt = gastereo::default_model::load().unwrap();
    let (name, arch) = (gastereo::default_model::name().unwrap(), ckpt.arch.unwrap());
    let window = gastereo::regression::window(&ckpt, None).unwrap();
    let median = gastereo::weighted_median::settings(&ckpt, None, None).unwrap();
    let fit = gastereo::border::fit(&ckpt, None).unwrap();
    assert!(window.is_some() && median.is_some() && fit.is_some(), "the built-in model records its filters");
    let filters = format!(
        "{}{}{}",
        gastereo::regression::describe(window),
        gastereo::border::describe(fit),
        gastereo::weighted_median::describe(median)
    );
    // No range given: the summary says the range a first pass found and the factor it ran at.
    let err = stderr(&o);
    let says = format!("by the built-in {name} ({arch}, range found 0–");
    assert!(err.contains(&says) && err.contains("px in a first pass at 1×), run at "), "{err}");
    assert!(err.contains(&format!("{filters}) on native CPU")), "{err}");
    let d = disparity::read(&out).unwrap();
    assert_eq!(d.shape(), &[40, 72]);
    assert!(d.data().iter().all(|v| v.is_finite()));
    // `--window all --border 0 --median 0` regress over every plane, as the official GA-Net does,
    // and leave the map unfiltered: another map.
    let plain = dir.join("plain.pfm");
    let args = [
        "infer",
        s(&left),
        s(&right),
        "-o",
        s(&plain),
        "--device",
        "cpu",
        "--window",
        "all",
        "--border",
        "0",
        "--median",
        "0",
    ];
    let o = gastereo(&[&args[..], &["--max-disp", "192", "--scale", "1"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains(&format!("({arch}, max disparity 192)")), "{}", stderr(&o));
    assert_ne!(disparity::read(&plain).unwrap(), d);
    // `--median-confidence 0`: the plain weighted median, another map, and the summary says so.
    let unweighed = dir.join("unweighed.pfm");
    let o =
        gastereo(&["infer", s(&left), s(&right), "-o", s(&unweighed), "--device", "cpu", "--median-confidence", "0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plain_median = gastereo::weighted_median::settings(&ckpt, None, Some(0.0)).unwrap();
    assert!(plain_median.is_some_and(|m| m.by_confidence.is_none()));
    let says = format!("{}) on native CPU", gastereo::weighted_median::describe(plain_median));
    assert!(stderr(&o).contains(&says) && !stderr(&o).contains("by confidence"), "{}", stderr(&o));
    assert_ne!(disparity::read(&unweighed).unwrap(), d);
    // A pair said to stay within 64 px runs up-sampled by the model's max_scale with its 192
    // planes, and comes back at its size.
    let o = gastereo(&["infer", s(&left), s(&right), "-o", s(&out), "--device", "cpu", "--max-disp", "64"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let max_scale = &gastereo::default_model::load().unwrap().meta[gastereo::scale::MAX_SCALE_KEY];
    let says = format!("max disparity 64, run at {max_scale}× (192 there)");
    assert!(stderr(&o).contains(&says), "{}", stderr(&o));
    assert_eq!(disparity::read(&out).unwrap().shape(), &[40, 72]);
    let version = gastereo(&["--version"]);
    assert!(String::from_utf8_lossy(&version.stdout).contains(&name));
}

/// Every bad input exits non-zero with one line naming the problem, and never panics.
fn fails_with(args: &[&str], needle: &str) {
    let o = gastereo(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{args:?}: not one line: {err}");
    assert!(err.contains(needle), "{args:?}: {err:?} does not mention {needle:?}");
}

#[test]
fn cli_errors_are_one_line_and_name_the_problem() {
    let dir = scratch("errors");
    let (left, right, model) = (crop("left.jpg", &dir, 40, 30), crop("right.jpg", &dir, 40, 30), weights(&dir));
    let out = dir.join("d.exr");
    let (l, r, o, m) = (s(&left), s(&right), s(&out), s(&model));
    fails_with(&["infer", "nope.png", r, "-o", o, "--model", m], "nope.png: no such file");
    fails_with(&["infer", l, r, "-o", s(&dir.join("d.txt")), "--model", m], "unknown disparity format");
    let small = dir.join("small.png");
    image::RgbImage::new(20, 30).save(&small).unwrap();
    fails_with(&["infer", l, s(&small), "-o", o, "--model", m], "40×30");
    let garbage = dir.join("garbage.safetensors");
    std::fs::write(&garbage, b"definitely not safetensors").unwrap();
    fails_with(&["infer", l, r, "-o", o, "--model", s(&garbage)], "not a valid safetensors file");
    fails_with(&["infer", l, r, "-o", o, "--model", m, "--arch", "ganet-deep"], "is missing for ganet-deep");
    let graph = ganet::build(Arch::Ganet11, 12, 1, 48, 48).unwrap();
    let mut tensors: std::collections::BTreeMap<_, _> = synthetic_weights(&graph, 3).into_iter().collect();
    let bad = "cost_agg.conv1a.conv.weight";
    tensors.insert(bad.into(), Tensor::zeros(&[48, 32, 3, 3, 1]));
    let wrong = dir.join("wrong.safetensors");
    save_safetensors(
        &wrong,
        &Checkpoint {
            path: wrong.clone(),
            tensors,
            arch: Some(Arch::Ganet11),
            max_disp: Some(12),
            meta: Default::default(),
        },
    )
    .unwrap();
    fails_with(&["infer", l, r, "-o", o, "--model", s(&wrong)], "[48, 32, 3, 3, 1]");
    fails_with(&["infer", l, r, "-o", o, "--model", m, "--max-disp", "13"], "multiple of 12");
    fails_with(&["infer", l, r, "-o", o, "--model", m, "--scale", "0"], "--scale 0");
    fails_with(&["convert", s(&dir.join("missing.pth")), "-o", s(&dir.join("w.safetensors"))], "missing.pth");
    let other = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/not_ganet.pth");
    fails_with(&["convert", s(&other), "-o", s(&dir.join("w.safetensors"))], "fits no architecture");
    assert!(!dir.join("w.safetensors").exists(), "a failed convert left its output behind");
    assert!(!out.exists(), "a failed run left {out:?} behind");
}

#[test]
fn cli_accepts_gray_rgba_and_16_bit_images() {
    let dir = scratch("kinds");
    let (left, right, model) = (crop("left.jpg", &dir, 40, 30), crop("right.jpg", &dir, 40, 30), weights(&dir));
    let base = dir.join("base.npy");
    let o = gastereo(&["infer", s(&left), s(&right), "-o", s(&base), "--model", s(&model)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let base = disparity::read(&base).unwrap();
    let (l, r) = (image::open(&left).unwrap(), image::open(&right).unwrap());
    type Convert = fn(&image::DynamicImage) -> image::DynamicImage;
    let variants: [(&str, Convert); 3] = [
        ("rgba", |i| image::DynamicImage::ImageRgba8(i.to_rgba8())),
        ("rgb16", |i| image::DynamicImage::ImageRgb16(i.to_rgb16())),
        ("gray16", |i| image::DynamicImage::ImageLuma16(i.to_luma16())),
    ];
    for (name, convert) in variants {
        let (lp, rp) = (dir.join(format!("l_{name}.png")), dir.join(format!("r_{name}.png")));
        convert(&l).save(&lp).unwrap();
        convert(&r).save(&rp).unwrap();
        let out = dir.join(format!("{name}.npy"));
        let o = gastereo(&["infer", s(&lp), s(&rp), "-o", s(&out), "--model", s(&model)]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let got = disparity::read(&out).unwrap();
        assert_eq!(got.shape(), base.shape());
        if name != "gray16" {
            // Same colours (RGBA drops alpha; 16-bit is a rescaling the standardization removes).
            assert!(max_diff(&got, &base) <= 1e-3, "{name}: {}", max_diff(&got, &base));
        }
    }
}

/// `colorize` draws a map in the KITTI colours (white at its maximum, black at 0) and its errors
/// in the devkit's bins (here of 2 px), black where the ground truth is unknown.
#[test]
fn cli_colorize_draws_maps_and_errors() {
    let dir = scratch("colorize");
    let (d, gt) = (dir.join("d.pfm"), dir.join("gt.pfm"));
    disparity::write(&d, &Tensor::from_vec(&[2, 3], vec![0.0, 10.0, 20.0, 5.0, 5.0, 5.0])).unwrap();
    disparity::write(&gt, &Tensor::from_vec(&[2, 3], vec![0.0, 10.0, 25.0, 5.5, 0.0, 4.0])).unwrap();
    let (map, errors) = (dir.join("map.png"), dir.join("errors.png"));
    assert!(gastereo(&["colorize", s(&d), "-o", s(&map)]).status.success());
    assert!(gastereo(&["colorize", s(&d), "--gt", s(&gt), "-o", s(&errors)]).status.success());
    let map = image::open(&map).unwrap().to_rgb8();
    assert_eq!((map.width(), map.height()), (3, 2));
    assert_eq!(map.get_pixel(0, 0).0, [0, 0, 0]);
    assert_eq!(map.get_pixel(2, 0).0, [255, 255, 255]);
    let errors = image::open(&errors).unwrap().to_rgb8();
    let want = [[0, 0, 0], [49, 54, 149], [253, 174, 97], [171, 217, 233], [0, 0, 0], [224, 243, 248]];
    for (i, w) in want.iter().enumerate() {
        assert_eq!(&errors.get_pixel(i as u32 % 3, i as u32 / 3).0, w, "pixel {i}");
    }
    fails_with(&["colorize", "nope.pfm", "-o", s(&dir.join("x.png"))], "nope.pfm");
}

/// `colorize --unit` names what a depth or confidence map is in, on the scale and in the summary.
#[test]
fn cli_colorize_writes_the_maps_unit() {
    let dir = scratch("colorize-unit");
    let (conf, depth, out) = (dir.join("c.pfm"), dir.join("z.pfm"), dir.join("c.png"));
    disparity::write(&conf, &Tensor::from_vec(&[40, 30], (0..1200).map(|i| i as f32 / 1199.0).collect())).unwrap();
    disparity::write(&depth, &Tensor::from_vec(&[40, 30], (0..1200).map(|i| 2.0 + i as f32 / 100.0).collect()))
        .unwrap();
    let o = gastereo(&["colorize", s(&conf), "-o", s(&out), "--range", "0:1", "--colorbar", "--unit", ""]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("kitti, 0–1 (--range)"), "{}", stderr(&o));
    assert!(image::open(&out).unwrap().width() > 30, "the colour bar widens the picture");
    let o = gastereo(&["colorize", s(&depth), "-o", s(&out), "--range", "0:14", "--unit", "m"]);
    assert!(stderr(&o).contains("kitti, 0–14 m (--range)"), "{}", stderr(&o));
    let o = gastereo(&["colorize", s(&depth), "-o", s(&out), "--range", "0:14"]);
    assert!(stderr(&o).contains("kitti, 0–14 px (--range)"), "{}", stderr(&o));
}

/// `gastereo bench --quick --stream` on the default adapter: the JSON names the adapter, its
/// ceilings and every kernel family forward and backward, each with a positive time and share of
/// its ceiling, a model and the streaming rate.
#[test]
fn cli_bench_reports_every_kernel_against_the_ceilings() {
    let dir = scratch("bench");
    let json = dir.join("bench.json");
    let o = gastereo(&["bench", "--quick", "--samples", "1", "--stream", "--frames", "1", "--json", s(&json)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(doc["adapter"].as_str().is_some_and(|a| !a.is_empty()));
    assert!(
        doc["ceilings"]["matmul_gflops"].as_f64().unwrap() > 0.0
            && doc["ceilings"]["copy_gbps"].as_f64().unwrap() > 0.0
    );
    let kernels = doc["kernels"].as_array().unwrap();
    let names: Vec<&str> = kernels.iter().map(|k| k["name"].as_str().unwrap()).collect();
    for family in ["conv3d", "conv_transpose3d", "sga", "lga", "cost_volume", "resize_trilinear", "softmin_regression"]
    {
        for pass in ["forward", "backward"] {
            let found =
                names.iter().any(|n| n.strip_prefix(family).is_some_and(|r| r.starts_with(&format!("_{pass}"))));
            assert!(found, "no {family} {pass} in {names:?}");
        }
    }
    for k in kernels {
        let (t, share) = (k["seconds"].as_f64().unwrap(), k["share_of_ceiling"].as_f64().unwrap());
        assert!(t > 0.0 && share > 0.0 && share.is_finite(), "{k}");
        // The roofline takes the longer of the copy and matmul times, so it is never below the share.
        let roof = k["share_of_roofline"].as_f64().unwrap();
        assert!(
            roof >= share * (1.0 - 1e-9) && ["copy", "matmul"].contains(&k["roofline_bound"].as_str().unwrap()),
            "{k}"
        );
    }
    assert_eq!(doc["models"][0]["arch"], "ganet-1");
    let built_in = gastereo::default_model::load().unwrap().arch.unwrap();
    assert_eq!(doc["stream"]["arch"], built_in.name());
    assert!(doc["stream"]["frames_per_second"].as_f64().unwrap() > 0.0, "{}", doc["stream"]);
}

/// `--only` keeps the kernels whose name has it, and still measures the ceilings.
#[test]
fn cli_bench_only_times_the_kernels_named() {
    let dir = scratch("bench_only");
    let json = dir.join("bench.json");
    let o = gastereo(&["bench", "--quick", "--samples", "1", "--only", "softmin", "--json", s(&json)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let names: Vec<&str> = doc["kernels"].as_array().unwrap().iter().map(|k| k["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["softmin_regression_forward", "softmin_regression_backward"]);
    assert!(doc["ceilings"]["copy_gbps"].as_f64().unwrap() > 0.0);
}

/// `--depth` and `--points` check everything before the model runs: a calibration that cannot be
/// read, a missing or non-positive focal length or baseline, a PLY path whose folder is absent
/// each fail in one line naming it, and nothing is written.
#[test]
fn cli_depth_and_points_refuse_bad_calibrations_and_write_nothing() {
    let dir = scratch("depth-errors");
    let (left, right, model) = (crop("left.jpg", &dir, 48, 32), crop("right.jpg", &dir, 48, 32), weights(&dir));
    let out = dir.join("d.pfm");
    let depth = dir.join("z.pfm");
    let garbage = dir.join("calib.txt");
    std::fs::write(&garbage, "width=3\n").unwrap();
    let base = ["infer", s(&left), s(&right), "-o", s(&out), "--model", s(&model)];
    fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        [base, extra].concat()
    }
    fails_with(
        &with(&base, &["--depth", s(&depth)]),
        "--depth needs the calibration: a focal length in px and a baseline (--focal PX --baseline B",
    );
    fails_with(&with(&base, &["--depth", s(&depth), "--focal", "700"]), "needs the baseline too");
    fails_with(
        &with(&base, &["--depth", s(&depth), "--focal", "700", "--baseline", "0"]),
        "--baseline 0: must be a positive",
    );
    fails_with(&with(&base, &["--depth", s(&depth), "--focal=-5", "--baseline", "1"]), "--focal -5");
    fails_with(&with(&base, &["--points", s(&dir.join("c.ply")), "--calib", "nope.txt"]), "nope.txt: no such file");
    fails_with(&with(&base, &["--depth", s(&depth), "--calib", s(&garbage)]), "calib.txt: no cam0= line");
    fails_with(
        &with(&base, &["--points", s(&dir.join("no/such/c.ply")), "--focal", "700", "--baseline", "1"]),
        "--points",
    );
    // A bad value clap parses: its usual error (with its --help line).
    let o = gastereo(&with(&base, &["--color", s(&dir.join("c.png")), "--range", "9:3"]));
    assert!(!o.status.success() && stderr(&o).contains("LO < HI"), "{}", stderr(&o));
    for written in [&out, &depth, &dir.join("c.ply"), &dir.join("c.png")] {
        assert!(!written.exists(), "{} was written", written.display());
    }
}

/// Depth is focal × baseline / (disparity + doffs) of the map at the pair's size, also when the
/// pair ran up-sampled; the PLY has a point for each pixel, in the left camera's coordinates, with
/// the left image's colours; the picture's colour bar widens it.
#[test]
fn cli_depth_points_and_pictures_follow_the_disparity() {
    let dir = scratch("depth");
    let (left, right, model) = (crop("left.jpg", &dir, 48, 32), crop("right.jpg", &dir, 48, 32), weights(&dir));
    let (out, depth, cloud, picture) = (dir.join("d.pfm"), dir.join("z.pfm"), dir.join("c.ply"), dir.join("c.png"));
    let o = gastereo(&[
        "infer",
        s(&left),
        s(&right),
        "-o",
        s(&out),
        "--model",
        s(&model),
        "--scale",
        "1.5",
        "--depth",
        s(&depth),
        "--points",
        s(&cloud),
        "--focal",
        "500",
        "--baseline",
        "0.2",
        "--doffs",
        "3",
        "--color",
        s(&picture),
        "--colormap",
        "turbo",
        "--colorbar",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("turbo, 0–"), "{}", stderr(&o));
    let (d, z) = (disparity::read(&out).unwrap(), disparity::read(&depth).unwrap());
    assert_eq!(z.shape(), [32, 48]);
    // The synthetic weights' map has negative disparities too: no depth there (d + doffs ≤ 0).
    let depth_of = |d: f32| if d as f64 + 3.0 > 0.0 { 500.0 * 0.2 / (d as f64 + 3.0) } else { f64::INFINITY };
    for (&d, &z) in d.data().iter().zip(z.data()) {
        let want = depth_of(d);
        assert!(z as f64 == want || (z as f64 - want).abs() <= 1e-5 * want, "depth {z} for disparity {d}: want {want}");
    }
    let kept: Vec<usize> = (0..d.numel()).filter(|&i| depth_of(d.data()[i]).is_finite()).collect();
    assert!(kept.len() > 100 && kept.len() < d.numel(), "{} of {} pixels with a depth", kept.len(), d.numel());
    let bytes = std::fs::read(&cloud).unwrap();
    let end = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let header = String::from_utf8_lossy(&bytes[..end]);
    assert!(header.contains("format binary_little_endian 1.0\n"), "{header}");
    assert!(header.contains(&format!("element vertex {}\n", kept.len())), "{header}");
    assert_eq!(bytes.len() - end, kept.len() * 15);
    let img = image::open(&left).unwrap().to_rgb8();
    let (cx, cy) = (23.5, 15.5);
    for n in [0, kept.len() / 2, kept.len() - 1] {
        let (i, p) = (kept[n], &bytes[end + 15 * n..end + 15 * (n + 1)]);
        let f = |k: usize| f32::from_le_bytes(p[4 * k..4 * k + 4].try_into().unwrap()) as f64;
        let z = depth_of(d.data()[i]);
        let (u, v) = ((i % 48) as f64, (i / 48) as f64);
        let want = [(u - cx) * z / 500.0, (v - cy) * z / 500.0, z];
        for (k, want) in want.iter().enumerate() {
            assert!((f(k) - want).abs() <= 1e-5 * z, "point {n} coordinate {k}: {} vs {want}", f(k));
        }
        assert_eq!(&p[12..15], &img.get_pixel((i % 48) as u32, (i / 48) as u32).0, "point {n}'s colour");
    }
    assert!(image::open(&picture).unwrap().width() > 48, "the colour bar widens the picture");
}

/// `--confidence` writes the confidence in [0, 1] in each format (16-bit PNG: c·65535); with
/// `--min-confidence T` the map, the depth and the point cloud leave out exactly the pixels less
/// confident than T; a bad threshold or an unwritable confidence file fails before the model runs.
#[test]
fn cli_confidence_and_min_confidence() {
    let dir = scratch("confidence");
    let (left, right, model) = (crop("left.jpg", &dir, 48, 32), crop("right.jpg", &dir, 48, 32), weights(&dir));
    let (out, conf_npy, conf_png) = (dir.join("d.pfm"), dir.join("c.npy"), dir.join("c.png"));
    let base = ["infer", s(&left), s(&right), "--model", s(&model)];
    let o = gastereo(&[&base[..], &["-o", s(&out), "--confidence", s(&conf_npy)]].concat());
    assert!(o.status.success() && stderr(&o).contains("confidence: median"), "{}", stderr(&o));
    let o = gastereo(&[&base[..], &["-o", s(&dir.join("same.pfm")), "--confidence", s(&conf_png)]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let (d, c) = (disparity::read(&out).unwrap(), disparity::read(&conf_npy).unwrap());
    assert!(c.data().iter().all(|v| (0.0..=1.0 + 1e-6).contains(v)), "a confidence outside [0, 1]");
    let png = image::open(&conf_png).unwrap().to_luma16();
    for (p, &v) in png.pixels().zip(c.data()) {
        assert_eq!(p.0[0], (v * 65535.0).round().clamp(0.0, 65535.0) as u16);
    }
    let mut sorted = c.data().to_vec();
    sorted.sort_by(f32::total_cmp);
    let t = sorted[sorted.len() / 2];
    let (kept, cloud, depth) = (dir.join("e.pfm"), dir.join("c.ply"), dir.join("z.npy"));
    let camera = ["--focal", "500", "--baseline", "0.2", "--doffs", "30"];
    let threshold = t.to_string();
    let o = gastereo(
        &[
            &base[..],
            &["-o", s(&kept), "--min-confidence", &threshold, "--points", s(&cloud), "--depth", s(&depth)],
            &camera[..],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let dropped = c.data().iter().filter(|&&v| v < t).count();
    assert!(dropped > 0 && dropped < c.numel());
    let said = format!("{dropped} of {} pixels below confidence {threshold} written as unknown", c.numel());
    assert!(stderr(&o).contains(&said), "{}", stderr(&o));
    let (e, z) = (disparity::read(&kept).unwrap(), disparity::read(&depth).unwrap());
    for i in 0..c.numel() {
        if c.data()[i] < t {
            assert!(e.data()[i].is_nan() && z.data()[i] == f32::INFINITY, "pixel {i}: kept below the threshold");
        } else {
            assert_eq!(e.data()[i], d.data()[i], "pixel {i}");
        }
    }
    let points = (0..c.numel()).filter(|&i| c.data()[i] >= t && d.data()[i] + 30.0 > 0.0).count();
    let bytes = std::fs::read(&cloud).unwrap();
    let header = String::from_utf8_lossy(&bytes[..200.min(bytes.len())]).into_owned();
    assert!(header.contains(&format!("element vertex {points}\n")), "{header}");
    // A bad value clap parses: its usual error (with its --help line).
    let o = gastereo(&[&base[..], &["-o", s(&dir.join("f.pfm")), "--min-confidence", "1.5"]].concat());
    assert!(!o.status.success() && stderr(&o).contains("a confidence from 0 to 1"), "{}", stderr(&o));
    let nowhere = dir.join("no/such/c.npy");
    fails_with(&[&base[..], &["-o", s(&dir.join("f.pfm")), "--confidence", s(&nowhere)]].concat(), "--confidence");
    assert!(!dir.join("f.pfm").exists(), "a failed run wrote its map");
}
