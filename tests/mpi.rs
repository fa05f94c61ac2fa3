//! Data-parallel training under MPI (`cargo test --features mpi --test mpi`; needs `mpirun`, as
//! Open MPI's openmpi-bin gives it): two ranks on loopback compute what one process computes.

#![cfg(feature = "mpi")]

use gastereo_core::Tensor;
use gastereo_models::weights::load_safetensors;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// GA-Net-1 on small synthetic scenes (each with its own photometric changes), seed 5, by SGD
/// (lr 0.001 unless a test sets it): its update is linear in the gradient. (Adam's first step
/// moves every weight by ±lr whatever its gradient's size: a near-zero gradient whose sum rounds
/// to the other sign moves its weight 2·lr the other way, so runs under Adam would compare the
/// signs of sums that nearly cancel.)
const ON: [&str; 13] = [
    "train",
    "--arch",
    "ganet-1",
    "--data",
    "synthetic",
    "--crop",
    "48x96",
    "--max-disp",
    "24",
    "--seed",
    "5",
    "--optimizer",
    "sgd",
];

fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gastereo-mpi-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn checked(out: Output, what: &str) -> String {
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{what} failed:\n{text}");
    text
}

/// `mpirun` on loopback for `ranks` processes of `args` each (MPI's MPMD form: one `-n 1` each).
fn mpirun(ranks: &[Vec<String>]) -> Command {
    let mut cmd = Command::new("mpirun");
    cmd.args(["--allow-run-as-root", "--oversubscribe"]);
    for (i, args) in ranks.iter().enumerate() {
        if i > 0 {
            cmd.arg(":");
        }
        cmd.args(["-n", "1", env!("CARGO_BIN_EXE_gastereo")]).args(args);
    }
    cmd
}

/// The arguments of [`ON`] at a global batch of `batch` into `out`, then `extra`.
fn args(batch: usize, device: &str, threads: usize, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = ON.iter().map(|s| s.to_string()).collect();
    let batch = batch.to_string();
    let threads = threads.to_string();
    let given = ["--batch", &batch, "--device", device, "--threads", &threads, "--out", out.to_str().unwrap()];
    v.extend(given.iter().chain(extra).map(|s| s.to_string()));
    if !extra.contains(&"--lr") {
        v.extend(["--lr".to_string(), "0.001".to_string()]);
    }
    v
}

/// `gastereo train` at a global batch of 4 on the CPU: `ranks` MPI ranks of one thread each, or
/// with 1 a plain process on 2 threads.
fn train(ranks: usize, out: &Path, extra: &[&str]) -> String {
    let cmd = match ranks {
        1 => {
            let mut c = Command::new(env!("CARGO_BIN_EXE_gastereo"));
            c.args(args(4, "cpu", 2, out, extra));
            c
        }
        n => mpirun(&vec![args(4, "cpu", 1, out, extra); n]),
    };
    run(cmd, &format!("{ranks} ranks"))
}

fn run(mut cmd: Command, what: &str) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("cannot start {cmd:?} (is Open MPI installed?): {e}"));
    checked(out, what)
}

fn resume(ranks: usize, dir: &Path, steps: &str) -> String {
    let resumed = ["train", "--resume", dir.to_str().unwrap(), "--steps", steps, "--threads", "1"];
    run(mpirun(&vec![resumed.iter().map(|s| s.to_string()).collect(); ranks]), "the resumed run")
}

/// Every tensor of a run's checkpoint: weights, batch-norm running statistics, SGD's momentum.
fn tensors(dir: &Path) -> BTreeMap<String, Tensor> {
    load_safetensors(&dir.join("checkpoint.safetensors")).expect("a checkpoint").tensors.into_iter().collect()
}

fn norm(v: impl Iterator<Item = f32>) -> f64 {
    v.map(|x| (x as f64).powi(2)).sum::<f64>().sqrt()
}

/// The kinds of a checkpoint's tensors compared, each with its scale.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    /// Weights, against how far training moved them from their start.
    Weights,
    /// Batch-norm running statistics and SGD's momentum (a sum of gradients), against their size.
    Running,
    Momentum,
}

fn kind(name: &str) -> Kind {
    if name.starts_with("optimizer.") {
        Kind::Momentum
    } else if name.contains("running_") {
        Kind::Running
    } else {
        Kind::Weights
    }
}

/// The worst tensor of each kind: ‖a − b‖ over its scale (weights: ‖b − start‖; the others ‖b‖).
fn worst(
    a: &BTreeMap<String, Tensor>,
    b: &BTreeMap<String, Tensor>,
    start: &BTreeMap<String, Tensor>,
) -> Vec<(Kind, f64, String)> {
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    [Kind::Weights, Kind::Running, Kind::Momentum]
        .into_iter()
        .map(|k| {
            let relative = |(name, t): (&String, &Tensor)| {
                let diff = norm(t.data().iter().zip(b[name].data()).map(|(x, y)| x - y));
                let scale = match k {
                    Kind::Weights => norm(b[name].data().iter().zip(start[name].data()).map(|(x, y)| x - y)),
                    _ => norm(b[name].data().iter().copied()),
                };
                (diff / scale.max(1e-30), name.clone())
            };
            let all = a.iter().filter(|(n, _)| kind(n) == k).map(relative);
            let (d, name) = all.max_by(|x, y| x.0.total_cmp(&y.0)).unwrap_or_else(|| panic!("no {k:?}"));
            (k, d, name)
        })
        .collect()
}

fn bits(t: &BTreeMap<String, Tensor>) -> Vec<(String, Vec<u32>)> {
    t.iter().map(|(n, t)| (n.clone(), t.data().iter().map(|v| v.to_bits()).collect())).collect()
}

/// Asserts each kind within its tolerance, saying what it measured.
fn assert_within(what: &str, worst: &[(Kind, f64, String)], tolerances: [f64; 3]) {
    for ((k, d, name), tolerance) in worst.iter().zip(tolerances) {
        println!("{what}, {k:?}: worst {d:.2e} ({name}), tolerance {tolerance:.0e}");
        assert!(*d <= tolerance, "{what}: {k:?} {d:.2e} ({name}) > {tolerance:.0e}");
    }
}

/// The weights training starts from (a step at rate 0), in a folder of the test's own: tests run
/// at once, and two runs into one folder race on its temporary files.
fn start(test: &str) -> BTreeMap<String, Tensor> {
    let dir = folder(&format!("start-{test}"));
    let _ = train(1, &dir, &["--steps", "1", "--lr", "0"]);
    let t = tensors(&dir);
    let _ = std::fs::remove_dir_all(dir);
    t
}

/// The stated tolerances of two ranks against one process, per tensor (see [`worst`]): after one
/// step, where only the order of the sums differs, 1e-5 each (1.3e-7 measured); after three,
/// where the second and third steps' gradients follow from weights that differ by a rounding and
/// SGA's maxima and the ReLUs may then choose otherwise at a few elements, weights 1e-2 of the
/// way they moved (5e-4 measured), running statistics 1e-5 (1.4e-7), momentum 1e-2 (1.6e-3).
const AFTER_ONE: [f64; 3] = [1e-5; 3];
const AFTER_THREE: [f64; 3] = [1e-2, 1e-5, 1e-2];

#[test]
fn two_ranks_train_as_one_process_and_resume_bit_for_bit() {
    let start = start("two-ranks");
    let [alone1, pair1, alone, pair, again] = ["alone1", "pair1", "alone", "pair", "again"].map(folder);
    let _ = train(1, &alone1, &["--steps", "1"]);
    let _ = train(2, &pair1, &["--steps", "1"]);
    assert_within(
        "2 ranks against 1 process after 1 step",
        &worst(&tensors(&pair1), &tensors(&alone1), &start),
        AFTER_ONE,
    );

    let said = train(1, &alone, &["--steps", "3"]);
    assert!(!said.contains("ranks"), "{said}");
    let said = train(2, &pair, &["--steps", "3"]);
    assert!(said.contains("on 2 ranks (2 per rank"), "{said}");
    assert!(said.contains("communication"), "{said}");
    assert_eq!(said.matches("training ganet-1").count(), 1, "rank 0 alone speaks:\n{said}");
    let two = tensors(&pair);
    assert_within("2 ranks against 1 process after 3 steps", &worst(&two, &tensors(&alone), &start), AFTER_THREE);

    // The log: one line per step, from rank 0, with the communication time.
    let log = std::fs::read_to_string(pair.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3, "{log}");
    assert!(log.lines().all(|l| l.contains("\"communication\":")), "{log}");

    let _ = train(2, &again, &["--steps", "3"]);
    assert_eq!(bits(&tensors(&again)), bits(&two), "two identical 2-rank runs differ");

    // Stopped after 2 steps, resumed to 3: the uninterrupted run's bits.
    let resumed = folder("resumed");
    let _ = train(2, &resumed, &["--steps", "2"]);
    let said = resume(2, &resumed, "3");
    assert!(said.contains("steps 3..3"), "{said}");
    assert_eq!(bits(&tensors(&resumed)), bits(&two), "the resumed 2-rank run differs from the uninterrupted one");
    let log = std::fs::read_to_string(resumed.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count(), 3, "{log}");
    for dir in [alone1, pair1, alone, pair, again, resumed] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn a_cpu_rank_and_a_gpu_rank_train_as_one_process() {
    let start = start("mixed");
    let (alone, mixed) = (folder("cpu-alone"), folder("mixed"));
    let _ = train(1, &alone, &["--steps", "1"]);
    // Rank 0 on the native CPU backend, rank 1 on the GPU (lavapipe here).
    let ranks = [args(4, "cpu", 1, &mixed, &["--steps", "1"]), args(4, "gpu", 1, &mixed, &["--steps", "1"])];
    let _ = run(mpirun(&ranks), "a CPU rank and a GPU rank");
    // The GPU rounds its own way, and its gradients may cross ReLU and SGA kinks of their own (as
    // in tests/training.rs, whose GPU gradients are within 1e-3 of the reference's). Measured:
    // weights 3.7e-4 of the way they moved, running statistics 1.6e-7, momentum 9.4e-5.
    let worst = worst(&tensors(&mixed), &tensors(&alone), &start);
    assert_within("a CPU rank and a GPU rank against 1 process after 1 step", &worst, [2e-3, 1e-5, 1e-3]);
    for dir in [alone, mixed] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn ranks_share_the_cores_of_their_node_by_default() {
    let out = folder("cores");
    let mut given: Vec<String> = args(2, "cpu", 1, &out, &["--steps", "1"]);
    let at = given.iter().position(|a| a == "--threads").unwrap();
    given.drain(at..at + 2);
    let said = run(mpirun(&[given.clone(), given]), "2 ranks without --threads");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = (cores / 2).max(1);
    let each = if threads == 1 { "(1 thread)".to_string() } else { format!("({threads} threads)") };
    assert!(said.contains(&format!("native CPU {each}")), "{cores} cores, 2 ranks:\n{said}");
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn a_batch_the_ranks_cannot_share_is_refused_in_one_line() {
    let out = folder("odd");
    let run = mpirun(&vec![args(3, "cpu", 1, &out, &["--steps", "1"]); 2]).output().expect("mpirun");
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    let ours: Vec<&str> = err.lines().filter(|l| l.contains("--batch")).collect();
    assert_eq!(ours, ["error: --batch 3 is the batch of all 2 ranks: it needs a multiple of 2"], "{err}");
    assert!(!out.exists(), "the run's folder was made");
}

/// The process of `rank` among those writing into `out` (its command line names the folder;
/// mpirun tells each process its rank in the environment).
fn process_of(rank: usize, out: &Path) -> Option<u32> {
    let wanted = format!("OMPI_COMM_WORLD_RANK={rank}");
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|entry| {
        let pid: u32 = entry.file_name().to_str()?.parse().ok()?;
        let cmdline = std::fs::read(entry.path().join("cmdline")).ok()?;
        let environ = std::fs::read(entry.path().join("environ")).ok()?;
        let named = String::from_utf8_lossy(&cmdline).contains(out.to_str()?);
        let ranked = environ.split(|&b| b == 0).any(|v| v == wanted.as_bytes());
        (named && ranked && !String::from_utf8_lossy(&cmdline).starts_with("mpirun")).then_some(pid)
    })
}

/// A long 2-rank run into `out` (a checkpoint every 2 steps), once it has logged 5 steps.
fn started_long_run(out: &Path) -> std::process::Child {
    let job = mpirun(&vec![args(2, "cpu", 1, out, &["--steps", "10000", "--save-every", "2"]); 2])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("mpirun");
    let started = std::time::Instant::now();
    while std::fs::read_to_string(out.join("log.jsonl")).map_or(0, |l| l.lines().count()) < 5 {
        assert!(started.elapsed().as_secs() < 300, "no checkpoint after 5 minutes");
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    job
}

fn step_of(dir: &Path) -> u64 {
    let ckpt = load_safetensors(&dir.join("checkpoint.safetensors")).expect("a whole checkpoint");
    ckpt.meta["train.step"].parse().expect("a step")
}

#[test]
fn ctrl_c_stops_every_rank_after_a_checkpoint_of_the_same_step() {
    let out = folder("interrupted");
    let job = started_long_run(&out);
    // mpirun passes Ctrl-C on to every rank as SIGTERM.
    Command::new("kill").args(["-INT", &job.id().to_string()]).status().expect("kill");
    let ended = job.wait_with_output().expect("mpirun ends");
    let said = String::from_utf8_lossy(&ended.stderr).to_string();
    let line = said.lines().find(|l| l.starts_with("stopped at step")).unwrap_or_else(|| panic!("{said}"));
    let at = step_of(&out);
    assert!(line.starts_with(&format!("stopped at step {at}: `gastereo train --resume ")), "{line}");
    let log = std::fs::read_to_string(out.join("log.jsonl")).unwrap();
    assert_eq!(log.lines().count() as u64, at, "one line a step, the last the checkpoint's:\n{log}");
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn a_rank_that_dies_ends_the_job_naming_it_and_the_last_checkpoint_resumes() {
    let out = folder("killed");
    let job = started_long_run(&out);
    let victim = process_of(1, &out).expect("rank 1's process");
    Command::new("kill").args(["-KILL", &victim.to_string()]).status().expect("kill");
    let ended = job.wait_with_output().expect("mpirun ends");
    let said = String::from_utf8_lossy(&ended.stderr).to_string() + &String::from_utf8_lossy(&ended.stdout);
    assert!(!ended.status.success());
    assert!(said.lines().any(|l| l.contains("rank 1") && l.contains("signal 9")), "{said}");
    // The last checkpoint is whole, and the run goes on from it.
    let at = step_of(&out);
    assert!(at >= 4 && at.is_multiple_of(2), "checkpoint at step {at}");
    let said = resume(2, &out, &(at + 1).to_string());
    assert!(said.contains(&format!("steps {}..{}", at + 1, at + 1)), "{said}");
    assert_eq!(step_of(&out), at + 1);
    let _ = std::fs::remove_dir_all(out);
}
