//! `gastereo eval`: a model's metrics over a list of pairs with ground truth or held-out synthetic
//! scenes.

use gastereo_core::shapes::parse_size;
use gastereo_core::{Error, Result, Tensor};
use gastereo_data::dataset::Synthetic;
use gastereo_data::synth::Mix;
use gastereo_data::{Dataset, Sample};
use gastereo_io::colormap::{self, Colormap, Span};
use gastereo_io::disparity;
use gastereo_io::images::RgbImage;
use gastereo_train::metrics::{frame_mean, sums, Metrics, Sums};
use gastereo_train::sparsification::Pixels;
use std::path::{Path, PathBuf};

use crate::picture::{self, PictureArgs};
use crate::setup::ModelArgs;
use crate::sparsification;
use gastereo_infer::Model;

#[derive(clap::Args)]
pub struct EvalArgs {
    /// A list file of `LEFT RIGHT DISP` lines, a SceneFlow, KITTI or Middlebury 2014 folder, or
    /// `synthetic` (with --count, --size, --seed).
    #[arg(long)]
    data: String,
    /// With a dataset folder that holds several splits with ground truth (MiddEval3's trainingF,
    /// trainingH, trainingQ), the subfolder to evaluate.
    #[arg(long)]
    split: Option<String>,
    #[command(flatten)]
    run: ModelArgs,
    /// Writes the figures as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Writes each disparity (PFM), its picture (--colormap, --range, --colorbar; by default 0 to
    /// the largest true disparity), its errors and its confidence (PNG), the per-image CSV
    /// (`metrics.csv`) and the sparsification curves (`sparsification.csv`, `.png`) here.
    #[arg(long)]
    save: Option<PathBuf>,
    #[command(flatten)]
    picture: PictureArgs,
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

/// Writes pair `i`'s disparity (PFM), its picture (by default 0 to the largest ground truth), its
/// errors against the ground truth (blue within 2 px, red beyond) and its confidence (magma,
/// 0 to 1).
fn save(dir: &Path, i: usize, s: &Sample, disp: &Tensor<f32>, conf: &Tensor<f32>, args: &EvalArgs) -> Result<()> {
    let gt = Tensor::from_vec(&[s.height, s.width], s.disp.clone());
    let truest = s.disp.iter().filter(|d| d.is_finite()).fold(0.0f32, |m, &d| m.max(d));
    let mut look = args.picture.clone();
    if look.range.is_none() && truest > 0.0 {
        look.range = Some(Span { lo: 0.0, hi: truest });
    }
    disparity::write(&dir.join(format!("{i:06}.pfm")), disp)?;
    picture::write(&dir.join(format!("{i:06}.png")), disp, &look)?;
    colormap::write_error_png(&dir.join(format!("{i:06}-errors.png")), disp, &gt, 2.0)?;
    let sure = PictureArgs {
        colormap: Colormap::Magma,
        range: Some(Span { lo: 0.0, hi: 1.0 }),
        colorbar: false,
        unit: String::new(),
    };
    picture::write(&dir.join(format!("{i:06}-confidence.png")), conf, &sure)?;
    Ok(())
}

pub fn run(args: EvalArgs) -> Result<()> {
    // Outputs are checked before the model loads.
    if let Some(dir) = &args.save {
        gastereo_io::outputs::check_folder("--save", dir)?;
    }
    if let Some(path) = &args.json {
        gastereo_io::outputs::check_file("--json", path)?;
    }
    let Model { mut engine, range, planes, arch, name: model, settings, .. } = args.run.open(true)?;
    // Synthetic scenes reach the pair's range where one is given, else the model's.
    let max_disp = range.map_or(planes, |r| r.max_disp);
    let (items, ds): (Vec<String>, Box<dyn Dataset>) = if args.data == "synthetic" {
        let (height, width) = parse_size(&args.size)?;
        let names = (0..args.count).map(|i| format!("scene {i} (seed {})", args.seed)).collect();
        (
            names,
            Box::new(Synthetic {
                seed: args.seed,
                height,
                width,
                max_disp: max_disp as f32,
                zoom: 1.0,
                mix: Mix::default(),
            }),
        )
    } else {
        let list = gastereo_data::layouts::open_data(Path::new(&args.data), args.split.as_deref())?;
        let names = list.entries.iter().map(|e| e.left.display().to_string()).collect();
        (names, Box::new(list))
    };
    if let Some(dir) = &args.save {
        std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, e))?;
    }
    eprintln!("evaluating {arch} ({model}, {settings}) on {} with {}", ds.describe(), engine.device_name());
    let bar = indicatif::ProgressBar::new(items.len() as u64);
    let (mut total, mut frames, mut csv) =
        (Sums::default(), Vec::new(), String::from("image,pixels,epe,bad1,bad2,bad3,d1,max_disp,scale\n"));
    let mut pixels = Pixels::default();
    for (i, name) in items.iter().enumerate() {
        let s = ds.get(i as u64)?;
        let inferred = engine.infer(&rgb(&s, &s.left), &rgb(&s, &s.right))?;
        let disp = &inferred.disparity;
        let conf = inferred.confidence.as_ref().expect("the model was opened with confidence");
        pixels.add(disp.data(), conf.data(), &s.disp);
        let f = sums(disp.data(), &s.disp);
        let m = f.metrics();
        total.add(&f);
        frames.push(m);
        csv.push_str(&format!(
            "{name},{},{:.4},{:.3},{:.3},{:.3},{:.3},{},{}\n",
            f.pixels, m.epe, m.bad1, m.bad2, m.bad3, m.d1, inferred.range.max_disp, inferred.range.scale
        ));
        if range.is_none() {
            let line = format!("{name}: {}", inferred.describe());
            if bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
        }
        if let Some(dir) = &args.save {
            save(dir, i, &s, disp, conf, &args)?;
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
    let sparse = pixels.curves();
    if let Some(c) = &sparse {
        println!("{}", sparsification::describe(c));
    }
    if let Some(path) = &args.json {
        let model = serde_json::to_string(&model).expect("a string");
        let sparse = sparse.as_ref().map_or(String::new(), |c| format!(", {}", sparsification::json(c)));
        let text = format!(
            "{{{}, \"pixels\": {}, \"per_frame_mean\": {{{}}}{sparse}, \"model\": {model}}}\n",
            json_of(&px),
            total.pixels,
            json_of(&fr)
        );
        std::fs::write(path, text).map_err(|e| Error::file(path, e))?;
    }
    if let Some(dir) = &args.save {
        let path = dir.join("metrics.csv");
        std::fs::write(&path, csv).map_err(|e| Error::file(&path, e))?;
        if let Some(c) = &sparse {
            let path = dir.join("sparsification.csv");
            std::fs::write(&path, sparsification::csv(c)).map_err(|e| Error::file(&path, e))?;
            sparsification::draw(&dir.join("sparsification.png"), c)?;
        }
    }
    Ok(())
}
