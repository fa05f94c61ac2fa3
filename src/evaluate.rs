//! `gastereo eval`: a model's metrics over a list of pairs with ground truth or held-out synthetic
//! scenes.

use gastereo::engine::{executor, Device, Engine};
use gastereo_core::{Error, Result, Tensor};
use gastereo_data::dataset::{ListFile, Synthetic};
use gastereo_data::{Dataset, Sample};
use gastereo_io::disparity;
use gastereo_io::images::RgbImage;
use gastereo_models::Arch;
use gastereo_train::checkpoint::parse_size;
use gastereo_train::metrics::{frame_mean, sums, Metrics, Sums};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct EvalArgs {
    /// Weights (safetensors or .pth).
    #[arg(long)]
    model: PathBuf,
    /// A list file of `LEFT RIGHT DISP` lines, a SceneFlow, KITTI or Middlebury 2014 folder, or
    /// `synthetic` (with --count, --size, --seed).
    #[arg(long)]
    data: String,
    #[arg(long)]
    arch: Option<Arch>,
    #[arg(long)]
    max_disp: Option<usize>,
    #[arg(long, value_enum, default_value = "auto")]
    device: Device,
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Writes the figures as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Writes each disparity (PFM) and the per-image CSV (`metrics.csv`) here.
    #[arg(long)]
    save: Option<PathBuf>,
    /// Synthetic scenes: how many, their size and their seed (keep it away from training seeds).
    #[arg(long, default_value_t = 16)]
    count: u64,
    #[arg(long, default_value = "240x576")]
    size: String,
    #[arg(long, default_value_t = 1_000_000)]
    seed: u64,
}

fn json_of(m: &Metrics) -> String {
    let num = |v: f64| if v.is_finite() { format!("{v:.6}") } else { "null".into() };
    format!(
        "\"epe\": {}, \"bad1\": {}, \"bad2\": {}, \"bad3\": {}, \"d1\": {}",
        num(m.epe),
        num(m.bad1),
        num(m.bad2),
        num(m.bad3),
        num(m.d1)
    )
}

fn rgb(s: &Sample, planes: &[f32]) -> RgbImage {
    RgbImage { width: s.width, height: s.height, planes: planes.to_vec() }
}

pub fn run(args: EvalArgs) -> Result<()> {
    let ckpt = crate::open_weights(&args.model)?;
    let arch = args.arch.or(ckpt.arch).unwrap_or(Arch::GanetDeep);
    let max_disp = args.max_disp.or(ckpt.max_disp).unwrap_or(192);
    let (exec, _) = executor(args.device, args.threads)?;
    let mut engine = Engine::new(&ckpt, arch, max_disp, exec)?;
    let (items, ds): (Vec<String>, Box<dyn Dataset>) = if args.data == "synthetic" {
        let (height, width) = parse_size(&args.size)?;
        let names = (0..args.count).map(|i| format!("scene {i} (seed {})", args.seed)).collect();
        (names, Box::new(Synthetic { seed: args.seed, height, width, max_disp: max_disp as f32 }))
    } else {
        let path = std::path::Path::new(&args.data);
        let list = if path.is_dir() { gastereo_data::layouts::open_folder(path)? } else { ListFile::open(path)? };
        let names = list.entries.iter().map(|e| e.left.display().to_string()).collect();
        (names, Box::new(list))
    };
    if let Some(dir) = &args.save {
        std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, e))?;
    }
    eprintln!("evaluating {arch} ({}) on {} with {}", args.model.display(), ds.describe(), engine.device_name());
    let bar = indicatif::ProgressBar::new(items.len() as u64);
    let (mut total, mut frames, mut csv) =
        (Sums::default(), Vec::new(), String::from("image,pixels,epe,bad1,bad2,bad3,d1\n"));
    for (i, name) in items.iter().enumerate() {
        let s = ds.get(i as u64)?;
        let disp = engine.infer(&rgb(&s, &s.left), &rgb(&s, &s.right))?;
        let f = sums(disp.data(), &s.disp);
        let m = f.metrics();
        total.add(&f);
        frames.push(m);
        csv.push_str(&format!(
            "{name},{},{:.4},{:.3},{:.3},{:.3},{:.3}\n",
            f.pixels, m.epe, m.bad1, m.bad2, m.bad3, m.d1
        ));
        if let Some(dir) = &args.save {
            disparity::write(
                &dir.join(format!("{i:06}.pfm")),
                &Tensor::from_vec(&[s.height, s.width], disp.data().to_vec()),
            )?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let (px, fr) = (total.metrics(), frame_mean(&frames));
    println!(
        "{} pairs, {} pixels with ground truth: EPE {:.3} px, bad-1 {:.2} %, bad-2 {:.2} %, bad-3 {:.2} %, D1 {:.2} % \
         (frame means: EPE {:.3} px, bad-2 {:.2} %)",
        items.len(),
        total.pixels,
        px.epe,
        px.bad1,
        px.bad2,
        px.bad3,
        px.d1,
        fr.epe,
        fr.bad2
    );
    if let Some(path) = &args.json {
        let text =
            format!("{{{}, \"pixels\": {}, \"per_frame_mean\": {{{}}}}}\n", json_of(&px), total.pixels, json_of(&fr));
        std::fs::write(path, text).map_err(|e| Error::file(path, e))?;
    }
    if let Some(dir) = &args.save {
        let path = dir.join("metrics.csv");
        std::fs::write(&path, csv).map_err(|e| Error::file(&path, e))?;
    }
    Ok(())
}
