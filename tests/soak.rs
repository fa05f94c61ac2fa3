//! Soak: one `gastereo infer --list` process over pairs of mixed sizes and kinds, good and bad
//! (mismatched, truncated, corrupt, missing, grey, 16-bit, JPEG). Every good pair is written,
//! every bad one is a single line naming its list line, the exit code says some failed, and the
//! resident memory after the warm-up stays within a bound of its peak during it.
//! `GASTEREO_SOAK_ROUNDS` (default 3) sets how many times the list goes round its kinds; the run
//! by hand in docs/correctness.md used more.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const ALOE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/middlebury2006-aloe/half");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gastereo-soak-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The resident memory of process `pid` in KiB (0 once it is gone).
fn resident_kib(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap_or("VmRSS: 0 kB");
    line.split_whitespace().nth(1).and_then(|v| v.parse().ok()).unwrap_or(0)
}

/// What one list entry is, and whether `infer` must compute it.
struct Entry {
    left: String,
    right: String,
    good: bool,
}

/// The pairs of one round: a crop of Aloe at (w, h), good in several encodings and bad in several
/// ways; `k` makes their names unique.
fn round(dir: &Path, k: usize, (w, h): (u32, u32)) -> Vec<Entry> {
    let view = |name: &str| image::open(Path::new(ALOE).join(name)).unwrap().to_rgb8();
    let crop = |img: &image::RgbImage, w, h| image::imageops::crop_imm(img, 100, 80, w, h).to_image();
    let (l, r) = (view("left.png"), view("right.png"));
    let (lc, rc) = (crop(&l, w, h), crop(&r, w, h));
    let file = |tag: &str, ext: &str| format!("r{k}_{tag}.{ext}");
    let mut entries = Vec::new();
    let mut pair = |tag: &str, good: bool, write: &dyn Fn(&Path, &Path)| {
        let (lp, rp) = (file(&format!("{tag}_left"), "png"), file(&format!("{tag}_right"), "png"));
        write(&dir.join(&lp), &dir.join(&rp));
        entries.push(Entry { left: lp, right: rp, good });
    };
    pair("rgb", true, &|a, b| {
        lc.save(a).unwrap();
        rc.save(b).unwrap();
    });
    pair("grey16", true, &|a, b| {
        image::DynamicImage::ImageRgb8(lc.clone()).to_luma16().save(a).unwrap();
        image::DynamicImage::ImageRgb8(rc.clone()).to_luma16().save(b).unwrap();
    });
    pair("mismatched", false, &|a, b| {
        lc.save(a).unwrap();
        crop(&r, w + 3, h).save(b).unwrap();
    });
    pair("truncated", false, &|a, b| {
        lc.save(a).unwrap();
        rc.save(b).unwrap();
        let bytes = std::fs::read(b).unwrap();
        std::fs::write(b, &bytes[..bytes.len() / 2]).unwrap();
    });
    pair("corrupt", false, &|a, b| {
        std::fs::write(a, b"\x89PNG\r\n\x1a\n not a png at all").unwrap();
        rc.save(b).unwrap();
    });
    pair("missing", false, &|a, _| lc.save(a).unwrap());
    // JPEG pairs have their own names (the outputs are named after the left image).
    let (lj, rj) = (file("jpeg_left", "jpg"), file("jpeg_right", "jpg"));
    lc.save(dir.join(&lj)).unwrap();
    rc.save(dir.join(&rj)).unwrap();
    entries.push(Entry { left: lj, right: rj, good: true });
    entries
}

#[test]
fn one_infer_list_over_good_and_bad_pairs_writes_the_good_ones_and_keeps_its_memory() {
    let rounds: usize = std::env::var("GASTEREO_SOAK_ROUNDS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let dir = scratch("list");
    // Sizes from a single pixel to a few hundred, each kind of entry at each size in every round.
    let sizes = [(1, 1), (7, 5), (64, 48), (97, 61), (240, 150)];
    let mut entries = Vec::new();
    for k in 0..rounds * sizes.len() {
        entries.extend(round(&dir, k, sizes[k % sizes.len()]));
    }
    let list: String = entries.iter().map(|e| format!("{} {}\n", e.left, e.right)).collect();
    std::fs::write(dir.join("list.txt"), list).unwrap();
    let out = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_gastereo"))
        .args(["infer", "--list", dir.join("list.txt").to_str().unwrap(), "--out-dir", out.to_str().unwrap()])
        .args(["--format", "pfm", "--device", "cpu", "--threads", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Resident memory sampled while it runs, by how many outputs it had written: the first round
    // is the warm-up.
    let warm_up = entries.iter().filter(|e| e.good).count() / rounds;
    let (mut warm, mut after) = (0u64, 0u64);
    let pid = child.id();
    while child.try_wait().unwrap().is_none() {
        let written = std::fs::read_dir(&out).map_or(0, |d| d.count());
        let rss = resident_kib(pid);
        if written < warm_up {
            warm = warm.max(rss);
        } else {
            after = after.max(rss);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "some pairs failed, so the exit code says so: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let good = entries.iter().filter(|e| e.good).count();
    let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error: ") && l.contains(" line ")).collect();
    assert_eq!(errors.len(), entries.len() - good, "one line for each bad pair:\n{err}");
    for (i, e) in entries.iter().enumerate() {
        let written = out.join(Path::new(&e.left).with_extension("pfm").file_name().unwrap()).exists();
        let named = errors.iter().any(|l| l.contains(&format!(" line {}: ", i + 1)));
        assert_eq!((written, named), (e.good, !e.good), "line {}: {} {}\n{err}", i + 1, e.left, e.right);
    }
    assert!(err.contains(&format!("{good} of {} pairs computed", entries.len())), "{err}");
    println!(
        "SOAK: {} pairs ({good} good), resident {warm} KiB at most in the warm-up, {after} KiB after",
        entries.len()
    );
    assert!(warm > 0 && after > 0, "memory sampled in both parts ({warm}, {after} KiB)");
    assert!(after <= warm + warm / 4 + 32 * 1024, "resident memory grew after the warm-up: {warm} → {after} KiB");
    let _ = std::fs::remove_dir_all(dir);
}
