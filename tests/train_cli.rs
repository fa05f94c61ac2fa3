//! `gastereo train`, `synth` and `eval` end to end on tiny synthetic scenes: the files a run
//! writes, resuming, and the error paths.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const ALOE_HALF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/middlebury2006-aloe/half/list.txt");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gastereo-train-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn gastereo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gastereo")).args(args).output().unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = gastereo(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "gastereo {args:?} failed: {err}");
    err + &String::from_utf8_lossy(&o.stdout)
}

/// Fails with one line of error that contains `needle`, and does not panic.
fn fails_with(args: &[&str], needle: &str) {
    let o = gastereo(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "gastereo {args:?} should fail");
    let last = err.lines().last().unwrap_or_default();
    assert!(last.starts_with("error: ") && last.contains(needle), "gastereo {args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn cli_train_writes_a_run_that_resumes_and_evaluates() {
    let dir = scratch("run");
    let run = dir.join("run");
    let common = ["--device", "cpu", "--threads", "2"];
    let mut args = vec!["train", "--arch", "ganet-1", "--data", "synthetic", "--crop", "32x64", "--batch", "2"];
    args.extend(["--max-disp", "16", "--steps", "2", "--save-every", "1", "--out", s(&run)]);
    args.extend(common);
    ok(&args);
    for f in ["checkpoint.safetensors", "model.safetensors", "log.jsonl", "curves.png"] {
        assert!(run.join(f).exists(), "{f} is written");
    }
    let mut resume = vec!["train", "--resume", s(&run), "--steps", "3"];
    resume.extend(common);
    let said = ok(&resume);
    assert!(said.contains("steps 3..3"), "{said}");
    // No terminal here: the progress comes as plain lines, the last at the final step.
    assert!(said.contains("step 3/3: loss ") && said.contains("steps/s"), "{said}");
    let log = std::fs::read_to_string(run.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3, "{log}");
    assert!(log.lines().all(|l| l.contains("\"loss\":") && l.contains("\"epe\":")), "{log}");
    fails_with(&resume, "step 3 already");
    fails_with(&args, "holds a run already");

    let model = run.join("model.safetensors");
    let other = dir.join("other");
    let mut init = vec!["train", "--arch", "ganet11", "--init", s(&model), "--data", "synthetic", "--crop", "48x48"];
    init.extend(["--max-disp", "12", "--steps", "1", "--out", s(&other)]);
    fails_with(&init, "no tensor");
    let json = dir.join("eval.json");
    let mut eval = vec!["eval", "--model", s(&model), "--data", "synthetic", "--count", "2", "--size", "32x64"];
    eval.extend(["--json", s(&json), "--save", s(&dir)]);
    eval.extend(common);
    let said = ok(&eval);
    assert!(said.contains("2 pairs") && said.contains("EPE"), "{said}");
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for k in ["epe", "bad1", "bad2", "bad3", "d1"] {
        assert!(j[k].is_number() && j["per_frame_mean"][k].is_number(), "{k} in {j}");
    }
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn cli_synth_writes_pairs_ground_truth_and_a_list() {
    let dir = scratch("synth");
    ok(&["synth", "--out", s(&dir), "--count", "2", "--size", "32x48", "--max-disp", "16"]);
    let list = std::fs::read_to_string(dir.join("list.txt")).unwrap();
    assert_eq!(list.lines().count(), 2);
    for l in list.lines() {
        for f in l.split_whitespace() {
            assert!(dir.join(f).exists(), "{f}");
        }
    }
    let gt = gastereo_io::disparity::read(&dir.join("000000_disp.pfm")).unwrap();
    assert_eq!(gt.shape(), [32, 48]);
    assert!(gt.data().iter().all(|&d| (0.0..16.0).contains(&d)), "disparities within 0..max");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn cli_train_and_eval_errors_name_the_problem() {
    let dir = scratch("errors");
    let out = dir.join("run");
    let base = |data: &str, crop: &str| {
        let v: Vec<String> =
            ["train", "--data", data, "--crop", crop, "--steps", "1", "--out", s(&out), "--device", "cpu"]
                .iter()
                .map(|a| a.to_string())
                .collect();
        v
    };
    let run = |v: Vec<String>, needle: &str| fails_with(&v.iter().map(String::as_str).collect::<Vec<_>>(), needle);
    run(base("synthetic", "30x64"), "multiples of 16");
    run(base("synthetic", "tall"), "not a size");
    let empty = dir.join("empty.txt");
    std::fs::write(&empty, "# nothing\n").unwrap();
    run(base(s(&empty), "32x32"), "names no pair");
    let missing = dir.join("missing.txt");
    std::fs::write(&missing, "a.png b.png d.pfm\n").unwrap();
    run(base(s(&missing), "32x32"), "line 1");
    let short = dir.join("short.txt");
    std::fs::write(&short, "a.png b.png\n").unwrap();
    run(base(s(&short), "32x32"), "expected LEFT RIGHT DISP");
    ok(&["synth", "--out", s(&dir.join("small")), "--count", "2", "--size", "32x48"]);
    run(base(s(&dir.join("small/list.txt")), "64x64"), "larger than every image");
    let with = |flag: &str, data: &str| [base(data, "32x32"), vec![flag.to_string(), "0.5".into()]].concat();
    run(
        [base("synthetic", "32x32"), vec!["--perspective".into(), "1.5".into()]].concat(),
        "--perspective 1.5: a share",
    );
    run(with("--near", s(&short)), "they need --data synthetic");
    run(with("--perspective", s(&short)), "they need --data synthetic");
    run(with("--solid", s(&short)), "they need --data synthetic");
    fails_with(&["synth", "--out", s(&dir.join("none")), "--near=-1"], "--near -1: a share");
    assert!(!dir.join("none").exists(), "a refused synth made its folder");
    fails_with(&["train", "--resume", s(&dir), "--steps", "2"], "no checkpoint");
    fails_with(&["eval", "--model", s(&dir.join("none.safetensors")), "--data", ALOE_HALF], "no such file");
    let _ = std::fs::remove_dir_all(dir);
}
