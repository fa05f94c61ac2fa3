//! What a new user meets first, run as a user runs the binary: outputs that cannot be written are
//! refused at once (one line naming the flag, the path and what is wrong, before any model runs,
//! nothing left behind), dataset folders are found as their archives unpack, and the summary line
//! names every file written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const ALOE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/middlebury2006-aloe");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gastereo-new-user-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn gastereo(args: &[&str]) -> (Output, Duration) {
    let started = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_gastereo")).args(args).output().unwrap();
    (o, started.elapsed())
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A `w × h` crop of an Aloe view, as PNG in `dir`.
fn crop(view: &str, dir: &Path, w: u32, h: u32) -> PathBuf {
    let img = image::open(Path::new(ALOE).join(view)).expect("the Aloe pair in assets/").to_rgb8();
    let out = dir.join(view.replace(".jpg", ".png"));
    image::imageops::crop_imm(&img, 600, 500, w, h).to_image().save(&out).unwrap();
    out
}

/// Every file and folder under `dir`.
fn contents(dir: &Path) -> Vec<PathBuf> {
    let mut all = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            all.extend(contents(&p));
        }
        all.push(p);
    }
    all.sort();
    all
}

/// A folder that no one may write to.
fn read_only(dir: &Path) -> PathBuf {
    let ro = dir.join("read-only");
    std::fs::create_dir_all(&ro).unwrap();
    let mut perms = std::fs::metadata(&ro).unwrap().permissions();
    perms.set_readonly(true);
    std::fs::set_permissions(&ro, perms).unwrap();
    ro
}

/// `args` fails at once (before any model runs: the refusals come before the weights load, in
/// milliseconds; 3 s leaves room for a loaded test machine) with one line that says `needle`, and
/// leaves `dir` as it was.
fn refused(dir: &Path, args: &[String], needle: &str) {
    let before = contents(dir);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (o, took) = gastereo(&args);
    let err = stderr(&o);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert_eq!(err.trim().lines().count(), 1, "{args:?}: not one line: {err}");
    assert!(err.contains(needle), "{args:?}: {err:?} does not say {needle:?}");
    assert!(took < Duration::from_secs(3), "{args:?} took {took:?} to refuse");
    assert_eq!(contents(dir), before, "{args:?} left something behind");
}

#[test]
fn outputs_that_cannot_be_written_are_refused_before_any_work() {
    let dir = scratch("outputs");
    let (left, right) = (crop("left.jpg", &dir, 64, 48), crop("right.jpg", &dir, 64, 48));
    let ro = read_only(&dir);
    let missing = dir.join("no/such/folder/d.exr");
    let v = |args: &[&str]| -> Vec<String> { args.iter().map(|a| a.to_string()).collect() };
    let infer = |extra: &[&str]| v(&[&["infer", s(&left), s(&right), "--device", "cpu"], extra].concat());
    let says = format!("-o {}: no such folder: {}", missing.display(), dir.join("no/such/folder").display());
    refused(&dir, &infer(&["-o", s(&missing)]), &says);
    refused(&dir, &infer(&["-o", s(&ro.join("d.exr"))]), "is not writable");
    refused(&dir, &infer(&["-o", s(&dir)]), "is a folder; give a file name");
    refused(&dir, &infer(&["-o", s(&dir.join("d.exr")), "--color", s(&ro.join("d.png"))]), "--color");
    let list = dir.join("pairs.txt");
    std::fs::write(&list, "left.png right.png\n").unwrap();
    refused(&dir, &v(&["infer", "--list", s(&list), "--out-dir", s(&ro.join("out"))]), "--out-dir");
    refused(&dir, &v(&["infer", "--list", s(&list), "--out-dir", s(&left)]), "is a file, not a folder");
    refused(
        &dir,
        &v(&["train", "--data", "synthetic", "--crop", "32x32", "--steps", "1", "--out", s(&ro.join("run"))]),
        "--out",
    );
    refused(&dir, &v(&["eval", "--data", s(&list), "--save", s(&left)]), "--save");
    refused(&dir, &v(&["eval", "--data", s(&list), "--json", s(&ro.join("m.json"))]), "--json");
    refused(&dir, &v(&["synth", "--out", s(&ro.join("scenes")), "--count", "1"]), "is not writable");
}

#[test]
fn the_summary_names_every_file_written() {
    let dir = scratch("summary");
    let (left, right) = (crop("left.jpg", &dir, 64, 48), crop("right.jpg", &dir, 64, 48));
    let (exr, pfm, png) = (dir.join("d.exr"), dir.join("d.pfm"), dir.join("d.png"));
    let (o, _) = gastereo(&["infer", s(&left), s(&right), "-o", s(&exr), "-o", s(&pfm), "--color", s(&png)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let says = format!("{}, {}, {} written in", exr.display(), pfm.display(), png.display());
    assert!(stderr(&o).contains(&says), "{}", stderr(&o));
    assert!(exr.exists() && pfm.exists() && png.exists());
}

/// A 32×48 pair with a constant disparity of 4 as KITTI's 16-bit PNG, under `dir`'s `left`,
/// `right` and `disp` folders (the pair named `name`).
fn kitti_pair(dir: &Path, (left, right, disp): (&str, &str, &str), name: &str) {
    for (sub, value) in [(left, 90u8), (right, 160)] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
        let img = image::RgbImage::from_fn(48, 32, |x, y| image::Rgb([value, (x * 5) as u8, (y * 7) as u8]));
        img.save(dir.join(sub).join(name)).unwrap();
    }
    std::fs::create_dir_all(dir.join(disp)).unwrap();
    image::ImageBuffer::<image::Luma<u16>, _>::from_pixel(48, 32, image::Luma([4 * 256]))
        .save(dir.join(disp).join(name))
        .unwrap();
}

#[test]
fn dataset_folders_are_found_as_they_unpack() {
    let dir = scratch("datasets");
    // KITTI 2015 as data_scene_flow.zip unpacks: training/ with ground truth, testing/ without.
    let kitti = dir.join("data_scene_flow");
    kitti_pair(&kitti.join("training"), ("image_2", "image_3", "disp_occ_0"), "000000_10.png");
    std::fs::create_dir_all(kitti.join("testing/image_2")).unwrap();
    let (o, _) = gastereo(&["eval", "--data", s(&kitti), "--scale", "1"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&format!("{} (1 pairs)", kitti.join("training/(KITTI 2015)").display())), "{err}");
    // MiddEval3 with two resolutions of the same scene: ambiguous, so the splits are listed.
    let midd = dir.join("MiddEval3");
    for split in ["trainingH", "trainingQ"] {
        let scene = midd.join(split).join("Adirondack");
        std::fs::create_dir_all(&scene).unwrap();
        for view in ["im0.png", "im1.png"] {
            image::RgbImage::from_fn(48, 32, |x, y| image::Rgb([(x * 5) as u8, (y * 7) as u8, 99]))
                .save(scene.join(view))
                .unwrap();
        }
        std::fs::write(scene.join("disp0GT.pfm"), pfm(48, 32, 4.0)).unwrap();
    }
    let before = contents(&dir);
    let (o, _) = gastereo(&["eval", "--data", s(&midd)]);
    let err = stderr(&o);
    assert!(!o.status.success() && err.trim().lines().count() == 1, "{err}");
    for needle in ["trainingH (Middlebury 2014, 1 pairs)", "trainingQ (Middlebury 2014, 1 pairs)", "--split"] {
        assert!(err.contains(needle), "{err:?} does not say {needle:?}");
    }
    assert_eq!(contents(&dir), before);
    let (o, _) = gastereo(&["eval", "--data", s(&midd), "--split", "trainingQ", "--scale", "1"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains(&format!("{}", midd.join("trainingQ/(Middlebury 2014)").display())), "{err}");
    let (o, _) = gastereo(&["eval", "--data", s(&midd), "--split", "trainingF"]);
    assert!(stderr(&o).contains("has no split \"trainingF\""), "{}", stderr(&o));
}

/// A `w × h` PFM of the constant `d`.
fn pfm(w: usize, h: usize, d: f32) -> Vec<u8> {
    let mut bytes = format!("Pf\n{w} {h}\n-1\n").into_bytes();
    for _ in 0..w * h {
        bytes.extend(d.to_le_bytes());
    }
    bytes
}

/// `infer --list` reads the lists `eval` reads: comments, blank lines and a third column.
#[test]
fn infer_lists_take_comments_and_blank_lines() {
    let dir = scratch("lists");
    crop("left.jpg", &dir, 64, 48);
    crop("right.jpg", &dir, 64, 48);
    std::fs::copy(dir.join("left.png"), dir.join("second.png")).unwrap();
    let list = dir.join("pairs.txt");
    std::fs::write(
        &list,
        "# pairs of the Aloe crop\n\nleft.png right.png gt.pfm\n  # indented comment\nsecond.png right.png\n",
    )
    .unwrap();
    let out = dir.join("out");
    let (o, _) = gastereo(&["infer", "--list", s(&list), "--out-dir", s(&out), "--scale", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("2 of 2 pairs computed"), "{}", stderr(&o));
    assert!(out.join("left.exr").exists() && out.join("second.exr").exists());
}
