//! `gastereo bench`: every kernel family of the GPU backend, forward and backward, at GA-Net-deep's
//! shapes for a pair size, and whole models, on the chosen adapter, against the adapter's own
//! ceilings measured in the same run: a copy kernel's bandwidth and the matmul rate of gastereo's
//! convolution kernel (a 1×1 convolution is a matmul).

use gastereo_core::shapes::parse_size;
use gastereo_core::{ConvParams, Error, Result, SeededRng, Tensor};
use gastereo_gpu::{
    conv, conv_transpose, cost_volume, cost_volume_conv, disparity_regression, elementwise, lga, matmul, resize, sga,
    softmin, warp,
};
use gastereo_gpu::{Gpu, GpuOptions, GpuTensor};
use gastereo_models::synthetic::synthetic_weights;
use gastereo_models::weights::Checkpoint;
use gastereo_models::{ganet, Arch};
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args)]
pub struct BenchArgs {
    /// The pair size (HxW, multiples of 48) at whose GA-Net-deep shapes the kernels run: 3D
    /// volumes at a third of it, LGA and the soft argmin at full size.
    #[arg(long, default_value = "384x1248")]
    size: String,
    #[arg(long, default_value_t = 192)]
    max_disp: usize,
    /// Small shapes (48x96, max disparity 48) and GA-Net-1 at 240×320: a few minutes on lavapipe.
    #[arg(long)]
    quick: bool,
    /// Timed runs of each kernel (the median is reported), after two untimed ones.
    #[arg(long, default_value_t = 15)]
    samples: usize,
    /// Also whole models: GA-Net-1 and GA-Net-1r at 1000×300, GA-Net11 and GA-Net-deep at --size
    /// (inference).
    #[arg(long)]
    models: bool,
    /// Also streaming: the built-in model through the engine over `--frames` pairs of 1000×300
    /// (320×240 with --quick), against its kernel time per frame.
    #[arg(long)]
    stream: bool,
    #[arg(long, default_value_t = 10)]
    frames: usize,
    /// The adapter whose name contains this (see `gastereo devices`); by default the best one.
    #[arg(long)]
    adapter: Option<String>,
    /// Writes the figures as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Only the kernels whose name contains this (the ceilings are always measured).
    #[arg(long)]
    only: Option<String>,
}

/// What bounds a kernel, and so which ceiling it is held to.
#[derive(Clone, Copy, PartialEq)]
enum Bound {
    Compute,
    Memory,
}

struct Row {
    name: String,
    shape: String,
    seconds: f64,
    flops: f64,
    bytes: f64,
    bound: Bound,
}

struct Ceilings {
    gflops: f64,
    gbps: f64,
}

impl Row {
    fn gflops(&self) -> f64 {
        self.flops / self.seconds * 1e-9
    }

    fn gbps(&self) -> f64 {
        self.bytes / self.seconds * 1e-9
    }

    fn share(&self, c: &Ceilings) -> f64 {
        match self.bound {
            Bound::Compute => self.gflops() / c.gflops,
            Bound::Memory => self.gbps() / c.gbps,
        }
    }

    /// The roofline: the time the kernel's bytes take at the copy rate or its flops at the matmul
    /// rate, whichever is longer, over its time; and which of the two that was. A kernel such as
    /// LGA (150 flops per 8 bytes) is bound by arithmetic on a device whose flops are few.
    fn roofline(&self, c: &Ceilings) -> (f64, &'static str) {
        let (memory, compute) = (self.bytes / (c.gbps * 1e9), self.flops / (c.gflops * 1e9));
        let (bound, name) = if memory >= compute { (memory, "copy") } else { (compute, "matmul") };
        (bound / self.seconds, name)
    }
}

/// Median seconds of `samples` runs of `work` after two warm-ups, from GPU timestamps where the
/// adapter has them, else the wall clock around a finished queue.
fn time(gpu: &Gpu, samples: usize, work: &mut dyn FnMut() -> Result<()>) -> Result<f64> {
    for _ in 0..2 {
        work()?;
        gpu.finish()?;
    }
    let mut seconds = Vec::with_capacity(samples);
    for _ in 0..samples.max(1) {
        if gpu.start_timing() {
            work()?;
            seconds.push(gpu.stop_timing()?.seconds);
        } else {
            let t = Instant::now();
            work()?;
            gpu.finish()?;
            seconds.push(t.elapsed().as_secs_f64());
        }
    }
    seconds.sort_by(f64::total_cmp);
    Ok(seconds[seconds.len() / 2])
}

fn numel(shape: &[usize]) -> f64 {
    shape.iter().product::<usize>() as f64
}

/// A progress line: rewritten in place on a terminal, a line of its own in a log.
fn progress(line: &str) {
    use std::io::IsTerminal;
    if std::io::stderr().is_terminal() {
        eprint!("\r\x1b[2K{line}");
    } else if !line.is_empty() {
        eprintln!("{line}");
    }
}

/// The kernels and their inputs, built on the device one at a time.
struct Bench<'a> {
    gpu: &'a Gpu,
    rng: SeededRng,
    samples: usize,
    rows: Vec<Row>,
    total: usize,
    only: Option<String>,
}

impl Bench<'_> {
    fn tensor(&mut self, shape: &[usize], scale: f32) -> Result<GpuTensor> {
        self.gpu.upload(&self.rng.uniform(shape, -scale, scale))
    }

    /// Times `work` as kernel `name`, moving `bytes` (inputs and outputs once) and doing `flops`.
    fn run(
        &mut self,
        name: &str,
        shape: &[usize],
        (flops, bytes): (f64, f64),
        bound: Bound,
        mut work: impl FnMut(&Gpu) -> Result<()>,
    ) -> Result<()> {
        if self.rows.len() >= CEILING_ROWS && self.only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            return Ok(());
        }
        progress(&format!("[{}/{}] {name} {shape:?}", self.rows.len() + 1, self.total));
        let gpu = self.gpu;
        let seconds = time(gpu, self.samples, &mut || work(gpu))?;
        let shape = format!("{shape:?}").replace(' ', "");
        self.rows.push(Row { name: name.into(), shape, seconds, flops, bytes, bound });
        Ok(())
    }
}

/// Rows of [`kernels`].
const KERNEL_ROWS: usize = 24;

/// The kernel families at GA-Net-deep's shapes for an `h × w` pair and `max_disp`.
fn kernels(b: &mut Bench, (h, w): (usize, usize), max_disp: usize) -> Result<()> {
    let (th, tw, planes) = (h / 3, w / 3, max_disp / 3 + 1);
    let vol = [1, 32, planes, th, tw];
    let conv_flops = 2.0 * 32.0 * 27.0 * numel(&vol);
    let x = b.tensor(&vol, 1.0)?;
    let wt = b.tensor(&[32, 32, 3, 3, 3], 0.1)?;
    let p = ConvParams::conv3d(1, 1);
    let conv_bytes = 4.0 * (2.0 * numel(&vol) + 32.0 * 32.0 * 27.0);
    b.run("conv3d_forward", &vol, (conv_flops, conv_bytes), Bound::Compute, |g| conv::conv(g, &x, &wt, p).map(drop))?;
    // The variant this adapter does not pick, forced, so that the table shows the choice.
    let (other, name) = match conv::ForwardVariant::for_adapter(b.gpu) {
        conv::ForwardVariant::Blocked => (conv::ForwardVariant::Tiled, "conv3d_forward_tiled"),
        conv::ForwardVariant::Tiled => (conv::ForwardVariant::Blocked, "conv3d_forward_blocked"),
    };
    b.run(name, &vol, (conv_flops, conv_bytes), Bound::Compute, |g| conv::conv_with(g, &x, &wt, p, other).map(drop))?;
    b.run("conv3d_backward_input", &vol, (conv_flops, conv_bytes), Bound::Compute, |g| {
        conv::conv_backward_input(g, x.shape(), &wt, &x, p).map(drop)
    })?;
    b.run("conv3d_backward_weight", &vol, (conv_flops, conv_bytes), Bound::Compute, |g| {
        conv::conv_backward_weight(g, &x, &wt, &x, p).map(drop)
    })?;
    let (other, name) = match conv::WeightGradVariant::for_adapter(b.gpu) {
        conv::WeightGradVariant::Blocked => (conv::WeightGradVariant::PerTap, "conv3d_backward_weight_per_tap"),
        conv::WeightGradVariant::PerTap => (conv::WeightGradVariant::Blocked, "conv3d_backward_weight_blocked"),
    };
    b.run(name, &vol, (conv_flops, conv_bytes), Bound::Compute, |g| {
        conv::conv_backward_weight_with(g, &x, &wt, &x, p, other).map(drop)
    })?;

    // GA-Net's up-sampling: 48 → 32 channels, kernel (3, 4, 4), stride 2, to the volume's size.
    let small = [1, 48, (planes - 1) / 2 + 1, th / 2, tw / 2];
    let xs = b.tensor(&small, 1.0)?;
    let wu = b.tensor(&[48, 32, 3, 4, 4], 0.1)?;
    let pu = ConvParams::conv3d(2, 1);
    let up_flops = 2.0 * 32.0 * 48.0 * numel(&small);
    let up_bytes = 4.0 * (numel(&small) + numel(&vol));
    b.run("conv_transpose3d_forward", &small, (up_flops, up_bytes), Bound::Compute, |g| {
        conv_transpose::conv_transpose(g, &xs, &wu, pu).map(drop)
    })?;
    b.run("conv_transpose3d_backward_input", &small, (up_flops, up_bytes), Bound::Compute, |g| {
        conv_transpose::conv_transpose_backward_input(g, xs.shape(), &wu, &x, pu).map(drop)
    })?;
    b.run("conv_transpose3d_backward_weight", &small, (up_flops, up_bytes), Bound::Compute, |g| {
        conv_transpose::conv_transpose_backward_weight(g, &xs, &wu, &x, pu).map(drop)
    })?;

    let plane = [1, 32, th, tw];
    let f = b.tensor(&plane, 1.0)?;
    let w2 = b.tensor(&[32, 32, 3, 3], 0.1)?;
    let flops2 = 2.0 * 32.0 * 9.0 * numel(&plane);
    let bytes2 = 4.0 * (2.0 * numel(&plane) + 32.0 * 32.0 * 9.0);
    b.run("conv2d_forward", &plane, (flops2, bytes2), Bound::Compute, |g| {
        conv::conv(g, &f, &w2, ConvParams::conv2d(1, 1)).map(drop)
    })?;

    let half = [1, 16, th, tw];
    let (fl, fr) = (b.tensor(&half, 1.0)?, b.tensor(&half, 1.0)?);
    let cv = [1, 32, planes, th, tw];
    let cv_bytes = 4.0 * (2.0 * numel(&half) + numel(&cv));
    b.run("cost_volume_forward", &cv, (0.0, cv_bytes), Bound::Memory, |g| {
        cost_volume::cost_volume(g, &fl, &fr, planes).map(drop)
    })?;
    b.run("cost_volume_backward", &cv, (numel(&cv), cv_bytes), Bound::Memory, |g| {
        cost_volume::cost_volume_backward(g, &half, &x).map(drop)
    })?;
    let wc = b.tensor(&[32, 32, 3, 3, 3], 0.1)?;
    b.run("conv3d_of_cost_volume_forward", &cv, (conv_flops, cv_bytes), Bound::Compute, |g| {
        cost_volume_conv::conv_of_cost_volume(g, (&fl, &fr), planes, &wc, p).map(drop)
    })?;

    let guidance = [1, 640, th, tw];
    let gd = b.gpu.upload(&b.rng.uniform(&guidance, 0.0, 0.2))?;
    // Per element and direction: a max over the D planes of the previous pixel, 5 products.
    let sga_flops = 4.0 * 10.0 * numel(&vol);
    let sga_bytes = 4.0 * (3.0 * numel(&vol) + numel(&guidance));
    b.run("sga_forward", &vol, (sga_flops, sga_bytes), Bound::Memory, |g| sga::sga(g, &x, &gd).map(drop))?;
    // Inference's forward, without the mask: it writes one volume, not two.
    let max_bytes = 4.0 * (2.0 * numel(&vol) + numel(&guidance));
    b.run("sga_forward_inference", &vol, (sga_flops, max_bytes), Bound::Memory, |g| {
        sga::sga_max(g, &x, &gd).map(drop)
    })?;
    // Another variant beside the adapter's: by subgroups where it has them and picks otherwise.
    let (other, name) = match (sga::SgaVariant::for_adapter(b.gpu), b.gpu.subgroup_sizes()) {
        (sga::SgaVariant::Subgroup, _) => (sga::SgaVariant::Workgroup, "sga_forward_workgroup"),
        (_, Some(_)) => (sga::SgaVariant::Subgroup, "sga_forward_subgroup"),
        (sga::SgaVariant::Lines, None) => (sga::SgaVariant::Workgroup, "sga_forward_workgroup"),
        (sga::SgaVariant::Workgroup, None) => (sga::SgaVariant::Lines, "sga_forward_lines"),
    };
    b.run(name, &vol, (sga_flops, sga_bytes), Bound::Memory, |g| sga::sga_with(g, &x, &gd, other).map(drop))?;
    let (_, mask) = sga::sga(b.gpu, &x, &gd)?;
    b.run("sga_backward", &vol, (2.0 * sga_flops, 2.0 * sga_bytes), Bound::Memory, |g| {
        sga::sga_backward(g, &x, &gd, &mask, &x).map(drop)
    })?;
    drop((x, mask, gd));

    let full = [1, max_disp + 1, h, w];
    let xf = b.tensor(&full, 1.0)?;
    let filters = [1, 75, h, w];
    let fi = b.gpu.upload(&b.rng.uniform(&filters, 0.0, 0.02))?;
    let lga_bytes = 4.0 * (2.0 * numel(&full) + numel(&filters));
    b.run("lga_forward", &full, (2.0 * 75.0 * numel(&full), lga_bytes), Bound::Memory, |g| {
        lga::lga(g, &xf, &fi).map(drop)
    })?;
    b.run("lga_backward", &full, (4.0 * 75.0 * numel(&full), 2.0 * lga_bytes), Bound::Memory, |g| {
        lga::lga_backward(g, &xf, &fi, &xf).map(drop)
    })?;
    drop(fi);

    let coarse = [1, 1, planes, th, tw];
    let xc = b.tensor(&coarse, 1.0)?;
    let size = [max_disp + 1, h, w];
    let up_bytes = 4.0 * (numel(&coarse) + numel(&full));
    b.run("resize_trilinear_forward", &full, (14.0 * numel(&full), up_bytes), Bound::Memory, |g| {
        resize::resize(g, &xc, &size).map(drop)
    })?;
    let gy5 = b.tensor(&[1, 1, max_disp + 1, h, w], 1.0)?;
    b.run("resize_trilinear_backward", &full, (14.0 * numel(&full), up_bytes), Bound::Memory, |g| {
        resize::resize_backward(g, &coarse, &gy5).map(drop)
    })?;
    drop((xc, gy5));
    let map = [1, h, w];
    let sm_bytes = 4.0 * (numel(&full) + numel(&map));
    b.run("softmin_regression_forward", &full, (6.0 * numel(&full), sm_bytes), Bound::Memory, |g| {
        let p = softmin::softmin(g, &xf)?;
        disparity_regression::disparity_regression(g, &p).map(drop)
    })?;
    // GA-Net-1r3's warp of 16 full-resolution channels by a disparity map.
    let feats = [1, 16, h, w];
    let (fw, gw) = (b.tensor(&feats, 1.0)?, b.tensor(&feats, 1.0)?);
    let dw = b.gpu.upload(&b.rng.uniform(&map, 0.0, max_disp as f32))?;
    let warp_bytes = 4.0 * (2.0 * numel(&feats) + numel(&map));
    b.run("warp_forward", &feats, (4.0 * numel(&feats), warp_bytes), Bound::Memory, |g| {
        warp::warp(g, &fw, &dw).map(drop)
    })?;
    b.run("warp_backward", &feats, (7.0 * numel(&feats), 2.0 * warp_bytes), Bound::Memory, |g| {
        warp::warp_backward(g, &fw, &dw, &gw).map(drop)
    })?;
    drop((fw, gw, dw));
    let prob = softmin::softmin(b.gpu, &xf)?;
    let gmap = b.tensor(&map, 1.0)?;
    b.run("softmin_regression_backward", &full, (6.0 * numel(&full), 3.0 * sm_bytes), Bound::Memory, |g| {
        let gp = disparity_regression::disparity_regression_backward(g, prob.shape(), &gmap)?;
        softmin::softmin_backward(g, &prob, &gp).map(drop)
    })?;
    Ok(())
}

/// Rows of [`ceilings`]: the copy and two matmul shapes.
const CEILING_ROWS: usize = 3;

/// The copy bandwidth (16 Mi floats, one read and one write each) and the best matmul rate of
/// a 1024³ product: the matmul kernel's, or the convolution kernel's as a 1×1 convolution.
fn ceilings(b: &mut Bench) -> Result<Ceilings> {
    let n = (16usize << 20).min(b.gpu.max_window_elems());
    let big = b.tensor(&[n], 1.0)?;
    b.run("copy", &[n], (0.0, 8.0 * n as f64), Bound::Memory, |g| elementwise::copy(g, &big).map(drop))?;
    let cost = (2.0 * 1024f64.powi(3), 4.0 * 3.0 * 1024.0 * 1024.0);
    let (a, m) = (b.tensor(&[1024, 1024], 1.0)?, b.tensor(&[1024, 1024], 0.05)?);
    b.run("matmul", &[1024, 1024, 1024], cost, Bound::Compute, |g| matmul::matmul(g, &a, &m).map(drop))?;
    let (x, w) = (a.reshape(&[1, 1024, 32, 32]), m.reshape(&[1024, 1024, 1, 1]));
    b.run("matmul as a 1×1 convolution", &[1024, 1024, 1024], cost, Bound::Compute, |g| {
        conv::conv(g, &x, &w, ConvParams::conv2d(1, 0)).map(drop)
    })?;
    let rows = &b.rows[b.rows.len() - CEILING_ROWS..];
    Ok(Ceilings { gflops: rows[1].gflops().max(rows[2].gflops()), gbps: rows[0].gbps() })
}

/// A whole model's inference on a random `h × w` pair with deterministic weights: wall seconds and
/// seconds in kernels.
fn model(gpu: &Gpu, arch: Arch, (h, w): (usize, usize), max_disp: usize) -> Result<(f64, f64)> {
    let graph = ganet::build(arch, max_disp, 1, h, w)?;
    let mut feeds: HashMap<String, GpuTensor> =
        synthetic_weights(&graph, 1).into_iter().map(|(k, t)| Ok((k, gpu.upload(&t)?))).collect::<Result<_>>()?;
    let mut rng = SeededRng::new(2);
    for name in ["left", "right"] {
        feeds.insert(name.to_string(), gpu.upload(&rng.normal(&[1, 3, h, w], 1.0))?);
    }
    // One untimed run compiles the pipelines and fills the buffer pool.
    gpu.download(&gastereo_gpu::executor::run(gpu, &graph, &feeds)?[0])?;
    let timed = gpu.start_timing();
    let started = Instant::now();
    let out = gastereo_gpu::executor::run(gpu, &graph, &feeds)?;
    let _: Tensor<f32> = gpu.download(&out[0])?;
    let wall = started.elapsed().as_secs_f64();
    let kernels = if timed { gpu.stop_timing()?.seconds } else { wall };
    Ok((wall, kernels))
}

/// Frames per second of `ckpt` (the built-in model, as `arch`) through an engine on the GPU
/// (preprocessing, upload, the graph, pipelines and buffers reused, download) over `frames` random
/// pairs of one size, after one frame of warm-up.
fn stream(
    adapter: Option<String>,
    ckpt: &Checkpoint,
    arch: Arch,
    (h, w): (usize, usize),
    frames: usize,
) -> Result<f64> {
    let gpu = Gpu::new(&GpuOptions { adapter, ..GpuOptions::default() })?;
    let executor = Box::new(gastereo_gpu::GpuExecutor::new(gpu));
    let mut engine = gastereo::engine::Engine::new(ckpt, arch, 192, executor)?;
    let mut rng = SeededRng::new(3);
    let mut image = || gastereo_io::images::RgbImage {
        width: w,
        height: h,
        planes: rng.uniform(&[3 * h * w], 0.0, 1.0).into_data(),
    };
    let pairs: Vec<_> = (0..=frames.max(1)).map(|_| (image(), image())).collect();
    engine.infer(&pairs[0].0, &pairs[0].1)?;
    let started = Instant::now();
    for (l, r) in &pairs[1..] {
        engine.infer(l, r)?;
    }
    Ok((pairs.len() - 1) as f64 / started.elapsed().as_secs_f64())
}

pub fn run(args: BenchArgs) -> Result<()> {
    let gpu = Gpu::new(&GpuOptions { adapter: args.adapter.clone(), ..GpuOptions::default() })?;
    let (size, max_disp) = if args.quick { ((48, 96), 48) } else { (parse_size(&args.size)?, args.max_disp) };
    if size.0 % 48 != 0 || size.1 % 48 != 0 || max_disp % 12 != 0 {
        return Err(Error::Invalid(format!(
            "--size {}x{} --max-disp {max_disp}: GA-Net-deep needs multiples of 48 and of 12",
            size.0, size.1
        )));
    }
    let clock = if gpu.has_timestamps() { "GPU timestamps" } else { "wall clock (no timestamps)" };
    eprintln!("{} ({:?}, {:?}); {clock}", gpu.name(), gpu.info().device_type, gpu.info().backend);
    let mut b = Bench {
        gpu: &gpu,
        rng: SeededRng::new(1),
        samples: args.samples,
        rows: Vec::new(),
        total: CEILING_ROWS + KERNEL_ROWS,
        only: args.only.clone(),
    };
    let c = ceilings(&mut b)?;
    kernels(&mut b, size, max_disp)?;
    progress("");
    println!(
        "{} ({:?}, {:?}), {clock}, median of {} runs",
        gpu.name(),
        gpu.info().device_type,
        gpu.info().backend,
        args.samples
    );
    println!("ceilings: copy {:.1} GB/s, matmul {:.1} GFLOP/s", c.gbps, c.gflops);
    for r in &b.rows[..CEILING_ROWS] {
        println!("  {:<32} {:>8.3} ms {:>10.1} GFLOP/s {:>9.1} GB/s", r.name, r.seconds * 1e3, r.gflops(), r.gbps());
    }
    println!(
        "{:<34} {:<24} {:>11} {:>10} {:>9} {:>16} {:>16}",
        "kernel", "shape", "time", "GFLOP/s", "GB/s", "ceiling", "roofline"
    );
    for r in &b.rows[CEILING_ROWS..] {
        let (roof, by) = r.roofline(&c);
        println!(
            "{:<34} {:<24} {:>8.3} ms {:>10.1} {:>9.1} {:>6.1}% of {:<6} {:>6.1}% ({})",
            r.name,
            r.shape,
            r.seconds * 1e3,
            r.gflops(),
            r.gbps(),
            100.0 * r.share(&c),
            if r.bound == Bound::Compute { "matmul" } else { "copy" },
            100.0 * roof,
            by
        );
    }
    let mut models = Vec::new();
    if args.models || args.quick {
        let list: Vec<(Arch, (usize, usize), usize)> = if args.quick {
            vec![(Arch::Ganet1, (240, 320), 192)]
        } else {
            let full = (304, 1008);
            vec![
                (Arch::Ganet1, full, 192),
                (Arch::Ganet1Refined, full, 192),
                (Arch::Ganet1Refined2, full, 192),
                (Arch::Ganet1Refined3, full, 192),
                (Arch::Ganet2, size, max_disp),
                (Arch::Ganet7, size, max_disp),
                (Arch::Ganet11, size, max_disp),
                (Arch::GanetDeep, size, max_disp),
            ]
        };
        for (arch, (h, w), md) in list {
            progress(&format!("{arch} {w}×{h}…"));
            let (wall, kernels) = model(&gpu, arch, (h, w), md)?;
            progress("");
            println!("{arch} {w}×{h}: {wall:.3} s ({:.1} frames/s), {kernels:.3} s in kernels", 1.0 / wall);
            models.push((arch, (h, w), wall, kernels));
        }
    }
    let mut streaming = serde_json::Value::Null;
    if args.stream {
        let (h, w) = if args.quick { (240, 320) } else { (300, 1000) };
        let ckpt = gastereo::default_model::load()?;
        let arch = ckpt.arch.unwrap_or(Arch::Ganet1);
        progress(&format!("streaming {arch} {w}×{h}…"));
        let fps = stream(args.adapter.clone(), &ckpt, arch, (h, w), args.frames)?;
        let (_, kernels) = model(&gpu, arch, (h.next_multiple_of(16), w.next_multiple_of(16)), 192)?;
        progress("");
        let added = 1.0 / fps / kernels - 1.0;
        println!(
            "streaming {arch} {w}×{h}: {fps:.2} frames/s, {:.3} s a frame against {kernels:.3} s in kernels (+{:.1} %)",
            1.0 / fps,
            100.0 * added
        );
        streaming = serde_json::json!({"arch": arch.name(), "height": h, "width": w, "frames_per_second": fps,
            "kernel_seconds_per_frame": kernels, "added_share": added});
    }
    println!("peak device memory {:.2} GiB", gpu.peak_bytes() as f64 / (1u64 << 30) as f64);
    if let Some(path) = &args.json {
        let kernels: Vec<serde_json::Value> = b.rows[CEILING_ROWS..]
            .iter()
            .map(|r| {
                let (roof, by) = r.roofline(&c);
                serde_json::json!({"name": r.name, "shape": r.shape, "seconds": r.seconds, "gflops": r.gflops(),
                    "gbps": r.gbps(), "share_of_ceiling": r.share(&c),
                    "ceiling": if r.bound == Bound::Compute { "matmul" } else { "copy" },
                    "share_of_roofline": roof, "roofline_bound": by})
            })
            .collect();
        let models: Vec<serde_json::Value> = models
            .iter()
            .map(|(a, (h, w), wall, k)| serde_json::json!({"arch": a.name(), "height": h, "width": w, "seconds": wall, "kernel_seconds": k}))
            .collect();
        let doc = serde_json::json!({
            "adapter": gpu.name(),
            "ceilings": {"copy_gbps": c.gbps, "matmul_gflops": c.gflops},
            "kernels": kernels,
            "models": models,
            "stream": streaming,
            "peak_device_bytes": gpu.peak_bytes(),
        });
        std::fs::write(path, serde_json::to_string_pretty(&doc).expect("JSON") + "\n")
            .map_err(|e| Error::file(path, e))?;
    }
    Ok(())
}
