//! Faults in training: a run killed (`kill -9`) at seeded moments, checkpoint writes among them,
//! always leaves checkpoints that load, and resuming it again and again ends at the weights of a
//! run that was never interrupted, with one log line per step.

use gastereo_core::SeededRng;
use gastereo_models::weights::load_safetensors;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const STEPS: usize = 16;
const KILLS: usize = 5;

/// The steps a run's log holds.
fn logged(run: &Path) -> usize {
    std::fs::read_to_string(run.join("log.jsonl")).map_or(0, |l| l.lines().count())
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gastereo-faults-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A fresh run into `run` (every step saved, so that kills land in checkpoint writes too), or its
/// resumption where it has a checkpoint.
fn start(run: &Path) -> Child {
    let run_s = run.to_str().unwrap();
    let steps = STEPS.to_string();
    let mut args = vec!["train", "--steps", &steps, "--device", "cpu", "--threads", "2"];
    if run.join("checkpoint.safetensors").exists() {
        args.extend(["--resume", run_s]);
    } else {
        args.extend(["--arch", "ganet-1", "--data", "synthetic", "--crop", "32x64", "--batch", "2"]);
        args.extend(["--max-disp", "16", "--save-every", "1", "--seed", "3", "--out", run_s]);
    }
    Command::new(env!("CARGO_BIN_EXE_gastereo"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Runs `child` to its end: its error output where it failed.
fn finish(child: Child) -> std::result::Result<(), String> {
    let out = child.wait_with_output().unwrap();
    match out.status.success() {
        true => Ok(()),
        false => Err(String::from_utf8_lossy(&out.stderr).into_owned()),
    }
}

/// The weights of a run's model, as `infer --model` reads them.
fn weights(run: &Path) -> Vec<(String, Vec<u32>)> {
    let ckpt = load_safetensors(&run.join("model.safetensors")).unwrap();
    ckpt.tensors.into_iter().map(|(k, t)| (k, t.data().iter().map(|v| v.to_bits()).collect())).collect()
}

#[test]
fn training_killed_at_random_moments_resumes_to_the_weights_of_an_uninterrupted_run() {
    let dir = scratch("kill");
    let (whole, killed) = (dir.join("whole"), dir.join("killed"));
    let started = Instant::now();
    finish(start(&whole)).unwrap();
    let step_time = started.elapsed().as_secs_f64() / STEPS as f64;
    // Each kill lands at a seeded step of the run (its log line written) and a seeded moment of
    // the step after it, checkpoint writes among them.
    let mut rng = SeededRng::new(42);
    let mut kills = 0;
    for attempt in 0.. {
        let mut child = start(&killed);
        if attempt < KILLS {
            let done = logged(&killed);
            let at = done + 1 + rng.usize(0..=(STEPS - 2).saturating_sub(done) / 3);
            while logged(&killed) < at && child.try_wait().unwrap().is_none() {
                std::thread::sleep(Duration::from_millis(2));
            }
            std::thread::sleep(Duration::from_secs_f64(rng.uniform(&[1], 0.0, 1.0).data()[0] as f64 * step_time));
            if child.try_wait().unwrap().is_none() {
                child.kill().unwrap();
                child.wait().unwrap();
                kills += 1;
                // What a kill leaves must load: the checkpoint to resume and the model to run.
                for f in ["checkpoint.safetensors", "model.safetensors"] {
                    let path = killed.join(f);
                    if path.exists() {
                        load_safetensors(&path).unwrap_or_else(|e| panic!("after kill {kills}: {f}: {e}"));
                    }
                }
                continue;
            }
        }
        match finish(child) {
            Ok(()) => break,
            Err(e) => panic!("attempt {attempt} failed: {e}"),
        }
    }
    println!("FAULTS: {kills} kills in a run of {STEPS} steps ({step_time:.2} s a step)");
    assert_eq!(kills, KILLS, "every kill landed before the run ended");
    assert!(weights(&killed) == weights(&whole), "the resumed run's weights differ from the uninterrupted run's");
    let log = std::fs::read_to_string(killed.join("log.jsonl")).unwrap();
    let steps: Vec<String> = log.lines().map(|l| l.split(',').next().unwrap().to_string()).collect();
    let want: Vec<String> = (1..=STEPS).map(|s| format!("{{\"step\":{s}")).collect();
    assert_eq!(steps, want, "one log line per step, in order");
    let _ = std::fs::remove_dir_all(dir);
}

/// A run whose folder fills up (a tmpfs of 8 MiB, mounted in a mount namespace of the test's own
/// by `unshare`: one checkpoint fits, a second beside it does not) stops with one line naming the
/// file, and the checkpoint before it still loads.
#[test]
fn training_on_a_full_disk_fails_in_one_line_and_keeps_the_previous_checkpoint() {
    let dir = scratch("full");
    let (disk, kept) = (dir.join("disk"), dir.join("kept"));
    std::fs::create_dir_all(&disk).unwrap();
    let bin = env!("CARGO_BIN_EXE_gastereo");
    let run = disk.join("run");
    let train = format!(
        "{bin} train --arch ganet-1 --data synthetic --crop 32x64 --batch 2 --max-disp 16 --steps 3 \
         --save-every 1 --device cpu --threads 2 --out {}",
        run.display()
    );
    // The tmpfs lives as long as the namespace: what the run left is copied out before it ends.
    let script = format!(
        "mount -t tmpfs -o size=8m tmpfs {disk} && {{ {train} 2> {kept}.err; echo $? > {kept}.rc; cp -r {run} {kept}; }}",
        disk = disk.display(),
        kept = kept.display(),
        run = run.display(),
    );
    let o = Command::new("unshare").args(["--user", "--map-root-user", "--mount", "sh", "-c", &script]).output();
    let o = o.expect("unshare (util-linux) runs the test in a mount namespace of its own");
    assert!(o.status.success(), "unshare: {}", String::from_utf8_lossy(&o.stderr));
    let rc = std::fs::read_to_string(dir.join("kept.rc")).unwrap();
    let err = std::fs::read_to_string(dir.join("kept.err")).unwrap();
    assert_ne!(rc.trim(), "0", "a full disk is an error: {err}");
    let last = err.lines().last().unwrap_or_default();
    assert!(last.starts_with("error: ") && last.contains("No space left"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let ckpt = load_safetensors(&kept.join("checkpoint.safetensors")).expect("the previous checkpoint loads");
    assert_eq!(ckpt.meta.get("train.step").map(String::as_str), Some("1"), "{:?}", ckpt.meta);
    println!("FAULTS: full disk: {last}");
    let _ = std::fs::remove_dir_all(dir);
}
