//! `gastereo infer`: the disparity of a pair, or of every pair in a list (sharded, resumable).

use crate::depth::CameraArgs;
use crate::picture::{self, PictureArgs};
use crate::setup::ModelArgs;
use gastereo_core::executor::Progress;
use gastereo_core::{Error, Result, Tensor};
use gastereo_infer::scale::Range;
use gastereo_infer::Model;
use gastereo_io::camera::Camera;
use gastereo_io::images::{self, RgbImage};
use gastereo_io::{disparity, outputs, ply};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct InferArgs {
    /// Left (reference) image: PNG or JPEG, 8 or 16 bit, gray, RGB or RGBA. The disparity map is
    /// the left image's: pixel (x, y) of LEFT shows what RIGHT shows at (x − d, y).
    left: Option<PathBuf>,
    /// Right image, the same size as the left.
    right: Option<PathBuf>,
    /// Output file; the format follows the extension: .exr, .pfm, .png (16-bit, d·256) or .npy.
    /// Give -o several times to write several formats from one run.
    #[arg(short, long)]
    output: Vec<PathBuf>,
    /// Also writes a picture of the map (PNG; --colormap, --range, --colorbar).
    #[arg(long)]
    color: Option<PathBuf>,
    #[command(flatten)]
    picture: PictureArgs,
    /// Also writes the depth, focal × baseline / (disparity + doffs) in the baseline's unit:
    /// .exr, .pfm or .npy (+inf where there is none) or .png (16-bit, depth × 256, 0 where
    /// there is none). Needs --focal and --baseline, or --calib.
    #[arg(long, conflicts_with = "list")]
    depth: Option<PathBuf>,
    /// Also writes the point cloud as binary PLY: x y z in the left camera's coordinates (x right,
    /// y down, z forward) and the left image's colour, for every pixel with a depth.
    #[arg(long, conflicts_with = "list")]
    points: Option<PathBuf>,
    #[command(flatten)]
    camera: CameraArgs,
    /// Also writes each pixel's confidence in [0, 1]: the share of the model's probability within
    /// ±2 planes of its disparity (0 on the left border, which the right view does not show), in
    /// the formats of -o (16-bit PNG: c·65535).
    #[arg(long, conflicts_with = "list")]
    confidence: Option<PathBuf>,
    /// Writes pixels less confident than this as unknown: NaN (0 in 16-bit PNG, KITTI's unknown)
    /// in every output, skipped in --points, black in --color.
    #[arg(long, value_parser = parse_fraction)]
    min_confidence: Option<f32>,
    #[command(flatten)]
    run: ModelArgs,
    /// A file of pairs, one "LEFT RIGHT" per line (relative to the list's folder; a third column,
    /// as in `eval` lists, is ignored); outputs go to --out-dir, named after the left image.
    #[arg(long, requires = "out_dir", conflicts_with_all = ["left", "right", "output"])]
    list: Option<PathBuf>,
    #[arg(long)]
    out_dir: Option<PathBuf>,
    /// Output format in --list mode.
    #[arg(long, default_value = "exr")]
    format: String,
    /// Process only shard I of N (1 ≤ I ≤ N) of the list, to spread one job over N machines.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// In --list mode, skip pairs whose output already exists (to resume an interrupted job).
    #[arg(long)]
    skip_existing: bool,
}

fn parse_fraction(s: &str) -> std::result::Result<f32, String> {
    match s.parse::<f32>() {
        Ok(t) if (0.0..=1.0).contains(&t) => Ok(t),
        _ => Err(format!("{s:?}: a confidence from 0 to 1")),
    }
}

/// `disp` with the pixels whose confidence is below `min` unknown (NaN); how many.
fn drop_unconfident(disp: &Tensor<f32>, conf: &Tensor<f32>, min: f32) -> (Tensor<f32>, usize) {
    let kept: Vec<f32> =
        disp.data().iter().zip(conf.data()).map(|(&d, &c)| if c >= min { d } else { f32::NAN }).collect();
    let dropped = kept.iter().zip(disp.data()).filter(|(k, d)| k.is_nan() && !d.is_nan()).count();
    (Tensor::from_vec(disp.shape(), kept), dropped)
}

fn parse_shard(s: &str) -> std::result::Result<(usize, usize), String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, e.g. 2/8")?;
    let (i, n): (usize, usize) =
        (i.parse().map_err(|_| "I is not a number")?, n.parse().map_err(|_| "N is not a number")?);
    if n == 0 || i == 0 || i > n {
        return Err(format!("shard {i}/{n}: need 1 ≤ I ≤ N"));
    }
    Ok((i, n))
}

/// A warning when the disparity map presses against its ceiling: the pair likely has larger
/// disparities than the model's range covers (a wide image, a near object), which it cannot represent.
fn saturation_warning(disp: &Tensor<f32>, range: &Range) -> Option<String> {
    let max_disp = (range.planes as f32 / range.scale).floor();
    let ceiling = 0.97 * max_disp;
    let at = disp.data().iter().filter(|&&d| d >= ceiling).count() as f64 / disp.numel().max(1) as f64;
    (at > 0.01).then(|| {
        format!(
            "warning: {:.1} % of the pixels are at the maximum disparity {max_disp}; if the pair has larger \
             disparities, run again with a larger --max-disp",
            100.0 * at
        )
    })
}

/// Both images of a pair, which must be the same size.
fn read_pair(left: &Path, right: &Path) -> Result<(RgbImage, RgbImage)> {
    let (l, r) = (images::read_rgb(left)?, images::read_rgb(right)?);
    if (l.width, l.height) != (r.width, r.height) {
        return Err(Error::Invalid(format!(
            "{} is {}×{} but {} is {}×{}",
            left.display(),
            l.width,
            l.height,
            right.display(),
            r.width,
            r.height
        )));
    }
    Ok((l, r))
}

/// Writes `disp` to every output.
fn write_outputs(disp: &Tensor<f32>, outputs: &[PathBuf]) -> Result<()> {
    for o in outputs {
        disparity::write(o, disp)?;
    }
    Ok(())
}

/// What a single pair's run writes beside its disparity, checked before the model loads.
struct Extras {
    camera: Option<Camera>,
}

impl Extras {
    fn check(args: &InferArgs) -> Result<Extras> {
        if let Some(c) = &args.color {
            outputs::check_file("--color", c)?;
        }
        if let Some(d) = &args.depth {
            outputs::check_file("--depth", d)?;
            disparity::Format::of(d)?;
        }
        if let Some(p) = &args.points {
            outputs::check_file("--points", p)?;
        }
        if let Some(c) = &args.confidence {
            outputs::check_file("--confidence", c)?;
            disparity::Format::of(c)?;
        }
        let needs = args.depth.as_ref().map(|_| "--depth").or(args.points.as_ref().map(|_| "--points"));
        let camera = needs.map(|what| args.camera.camera(what)).transpose()?;
        Ok(Extras { camera })
    }

    /// Writes them; returns a line for each.
    fn write(&self, args: &InferArgs, disp: &Tensor<f32>, left: &RgbImage) -> Result<Vec<String>> {
        let mut said = Vec::new();
        if let Some(c) = &args.color {
            let colours = picture::write(c, disp, &args.picture)?;
            said.push(format!("{} in {colours}", c.display()));
        }
        if let (Some(d), Some(camera)) = (&args.depth, &self.camera) {
            disparity::write(d, &camera.depth_map(disp))?;
            let shift = if camera.doffs != 0.0 { format!(" + {}", camera.doffs) } else { String::new() };
            said.push(format!(
                "{}: depth = {} px × {} / (disparity{shift}), in {}",
                d.display(),
                camera.focal,
                camera.baseline,
                camera.unit
            ));
        }
        if let (Some(p), Some(camera)) = (&args.points, &self.camera) {
            // Unknown pixels (NaN, below --min-confidence) have no depth, so no point.
            let n = ply::write(p, disp, left, camera)?;
            said.push(format!("{}: {n} points, in {}", p.display(), camera.unit));
        }
        Ok(said)
    }
}

/// The pairs decoded on a thread of their own, in order, at most two ahead of the model.
fn read_ahead(pairs: Vec<(PathBuf, PathBuf)>) -> std::sync::mpsc::Receiver<Result<(RgbImage, RgbImage)>> {
    let (tx, rx) = std::sync::mpsc::sync_channel(2);
    std::thread::spawn(move || {
        for (l, r) in pairs {
            if tx.send(read_pair(&l, &r)).is_err() {
                break;
            }
        }
    });
    rx
}

pub fn run(args: InferArgs) -> Result<()> {
    if let Some(list) = &args.list {
        return infer_list(&args, list);
    }
    let (Some(left), Some(right)) = (&args.left, &args.right) else {
        return Err(Error::Invalid("infer needs LEFT RIGHT -o OUTPUT (or --list PAIRS --out-dir DIR)".into()));
    };
    if args.output.is_empty() {
        return Err(Error::Invalid("infer needs -o OUTPUT (.exr, .pfm, .png or .npy)".into()));
    }
    // Bad arguments and outputs that cannot be written fail before the weights load.
    for o in &args.output {
        outputs::check_file("-o", o)?;
        disparity::Format::of(o)?;
    }
    let extras = Extras::check(&args)?;
    for p in [left, right] {
        if !p.exists() {
            return Err(Error::missing(p));
        }
    }
    let mut s = args.run.open(args.confidence.is_some() || args.min_confidence.is_some())?;
    let started = std::time::Instant::now();
    // A percent bar over the model's FLOPs, on a terminal only (large pairs take minutes on lavapipe
    // and hours on the CPU reference).
    let bar = indicatif::ProgressBar::new(1000).with_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{bar:40}} {{percent:>3}}% on {}, {{elapsed}} elapsed, about {{left}} left",
            s.engine.device_name()
        ))
        .expect("valid template")
        .with_key("left", time_left),
    );
    let mut advance = |done: f64| bar.set_position((done * 1000.0) as u64);
    let progress: Option<&mut Progress<'_>> = if bar.is_hidden() { None } else { Some(&mut advance) };
    let (l, r) = read_pair(left, right)?;
    let inferred = match progress {
        Some(p) => s.engine.infer_with_progress(&l, &r, p)?,
        None => s.engine.infer(&l, &r)?,
    };
    let conf = inferred.confidence.as_ref();
    if let (Some(path), Some(conf)) = (&args.confidence, conf) {
        disparity::write_confidence(path, conf)?;
    }
    let (disp, dropped) = match (args.min_confidence, conf) {
        (Some(min), Some(conf)) => {
            let (disp, n) = drop_unconfident(&inferred.disparity, conf, min);
            (disp, Some((min, n)))
        }
        _ => (inferred.disparity.clone(), None),
    };
    let disp = &disp;
    write_outputs(disp, &args.output)?;
    let extra = extras.write(&args, disp, &l)?;
    bar.finish_and_clear();
    let written: Vec<String> =
        args.output.iter().chain(&args.color).chain(&args.confidence).map(|o| o.display().to_string()).collect();
    let peak = s.engine.peak_bytes().map(|b| format!(", peak memory {:.2} GiB", b as f64 / (1u64 << 30) as f64));
    eprintln!(
        "{} written in {:.2} s by {} on {}{}",
        written.join(", "),
        started.elapsed().as_secs_f64(),
        s.model(&inferred),
        s.engine.device_name(),
        peak.unwrap_or_default(),
    );
    if let Some(conf) = conf {
        eprintln!("confidence: {}", confidence_summary(conf));
    }
    if let Some((min, n)) = dropped {
        eprintln!("{n} of {} pixels below confidence {min} written as unknown", disp.numel());
    }
    for line in extra {
        eprintln!("{line}");
    }
    if let Some(n) = &s.note {
        eprintln!("note: {n}");
    }
    if let Some(w) = saturation_warning(disp, &inferred.range) {
        eprintln!("{w}");
    }
    Ok(())
}

/// "median 0.62, 81.0 % of the pixels at 0.5 or more".
fn confidence_summary(conf: &Tensor<f32>) -> String {
    let mut v: Vec<f32> = conf.data().to_vec();
    v.sort_by(f32::total_cmp);
    let above = v.iter().filter(|&&c| c >= 0.5).count() as f64 / v.len().max(1) as f64;
    format!(
        "median {:.2}, {:.1} % of the pixels at 0.5 or more",
        v.get(v.len() / 2).copied().unwrap_or(0.0),
        100.0 * above
    )
}

/// Time left at the whole run's average rate. Kernels differ several-fold in FLOP/s, so the
/// recent rate that indicatif's `{eta}` uses swings (12 to 53 min within minutes on an 84-min run).
fn time_left(state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write) {
    let done = state.fraction() as f64;
    if done > 0.0 {
        let left = state.elapsed().mul_f64((1.0 - done) / done);
        let _ = write!(w, "{:#}", indicatif::HumanDuration(left));
    } else {
        let _ = write!(w, "?");
    }
}

fn infer_list(args: &InferArgs, list: &Path) -> Result<()> {
    let pairs = gastereo_data::dataset::pairs(list)?;
    let (i, n) = args.shard.unwrap_or((1, 1));
    let mine: Vec<_> = pairs.into_iter().enumerate().filter(|(k, _)| k % n == i - 1).map(|(_, p)| p).collect();
    let out_dir = args.out_dir.as_ref().expect("clap requires it");
    outputs::check_folder("--out-dir", out_dir)?;
    let outputs: Vec<PathBuf> = mine
        .iter()
        .map(|(_, l, _)| {
            out_dir.join(format!("{}.{}", l.file_stem().unwrap_or_default().to_string_lossy(), args.format))
        })
        .collect();
    if let Some(first) = outputs.first() {
        disparity::Format::of(first)?;
    }
    let s = args.run.open(args.min_confidence.is_some())?;
    std::fs::create_dir_all(out_dir).map_err(|e| Error::file(out_dir, e))?;
    let model = format!("{} ({}, {})", s.name, s.arch, s.settings);
    let Model { mut engine, .. } = s;
    let todo: Vec<usize> = (0..mine.len()).filter(|&k| !(args.skip_existing && outputs[k].exists())).collect();
    let decoded = read_ahead(todo.iter().map(|&k| (mine[k].1.clone(), mine[k].2.clone())).collect());
    let started = std::time::Instant::now();
    let bar = indicatif::ProgressBar::new(mine.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} pairs, {elapsed} elapsed, about {eta} left  {msg}",
        )
        .expect("valid template"),
    );
    // Without a terminal (a batch job's log) the bar is hidden: errors and a progress line now and
    // then go to stderr as plain lines.
    let mut log = PlainProgress::new(todo.len(), bar.is_hidden());
    bar.inc((mine.len() - todo.len()) as u64);
    let mut failed = Vec::new();
    for (&k, pair) in todo.iter().zip(decoded) {
        let (line, l, _) = &mine[k];
        bar.set_message(l.file_name().unwrap_or_default().to_string_lossy().into_owned());
        let done = pair.and_then(|(l, r)| engine.infer(&l, &r)).and_then(|d| {
            let disp = match (args.min_confidence, &d.confidence) {
                (Some(min), Some(conf)) => drop_unconfident(&d.disparity, conf, min).0,
                _ => d.disparity,
            };
            write_outputs(&disp, std::slice::from_ref(&outputs[k]))
        });
        if let Err(e) = done {
            let message = format!("error: {} line {line}: {e}", list.display());
            if bar.is_hidden() {
                eprintln!("{message}");
            } else {
                bar.println(message);
            }
            failed.push(e);
        }
        bar.inc(1);
        log.done(failed.len());
    }
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let computed = todo.len() - failed.len();
    eprintln!(
        "{computed} of {} pairs computed in {seconds:.1} s ({:.2} pairs/s) by {model} on {}",
        todo.len(),
        computed as f64 / seconds.max(1e-9),
        engine.device_name()
    );
    match failed.len() {
        0 => Ok(()),
        k => Err(Error::Invalid(format!("{k} of {} pairs failed (see above); the others were written", mine.len()))),
    }
}

/// "120/400 pairs done, 2 failed, 3.1 pairs/s, about 1m 30s left" on stderr every 30 s and at the
/// end, when no progress bar shows.
struct PlainProgress {
    total: usize,
    done: usize,
    started: std::time::Instant,
    last: std::time::Instant,
    enabled: bool,
}

impl PlainProgress {
    fn new(total: usize, enabled: bool) -> PlainProgress {
        let now = std::time::Instant::now();
        PlainProgress { total, done: 0, started: now, last: now, enabled }
    }

    fn done(&mut self, failed: usize) {
        self.done += 1;
        if !self.enabled || (self.last.elapsed().as_secs() < 30 && self.done < self.total) {
            return;
        }
        self.last = std::time::Instant::now();
        let rate = self.done as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
        let left = std::time::Duration::from_secs_f64((self.total - self.done) as f64 / rate);
        eprintln!(
            "{}/{} pairs done, {failed} failed, {rate:.2} pairs/s, about {:#} left",
            self.done,
            self.total,
            indicatif::HumanDuration(left)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_warns_when_over_a_percent_of_pixels_reach_the_maximum() {
        let map = |at_max: usize| {
            Tensor::from_vec(&[10, 100], (0..1000).map(|i| if i < at_max { 191.0 } else { 40.0 }).collect())
        };
        let range = |planes, scale| Range { max_disp: 192, scale, planes };
        assert!(saturation_warning(&map(20), &range(192, 1.0))
            .is_some_and(|w| w.contains("2.0 %") && w.contains("192") && w.contains("--max-disp")));
        assert!(saturation_warning(&map(5), &range(192, 1.0)).is_none());
        assert!(saturation_warning(&map(20), &range(256, 1.0)).is_none());
        // At 1.5× the model's 288 planes are 192 pixels of the pair.
        assert!(saturation_warning(&map(20), &range(288, 1.5)).is_some());
    }
}
