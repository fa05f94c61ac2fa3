//! Local guided aggregation (see `gastereo_ref::lga`), per sample, or per strip of rows with a
//! halo of 2 rows where a sample is too big for one binding.

use crate::runtime::{grid, pieces, Blocks, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::{shapes, Error, Result, LGA_TAPS};

shader!("lga");

const WG: usize = 64;
/// Disparities per invocation of `lga_forward` and `lga_backward_data`.
const BLOCK: usize = 8;
/// LGA's window reaches 2 rows up and down.
const HALO: usize = 2;

fn dims(x: &GpuTensor, filters: &GpuTensor) -> Result<[usize; 4]> {
    shapes::lga(x.shape(), filters.shape())
}

/// Rows `y0..y1` are produced from rows `h0..h1` (the strip with its halo).
#[derive(Clone, Copy)]
struct Strip {
    y0: usize,
    y1: usize,
    h0: usize,
    h1: usize,
}

fn strips(gpu: &Gpu, [_, d, h, w]: [usize; 4]) -> Result<Vec<Strip>> {
    let planes = d.max(LGA_TAPS);
    let rows_fit = gpu.max_window_elems() / (planes * w);
    if rows_fit >= h {
        return Ok(vec![Strip { y0: 0, y1: h, h0: 0, h1: h }]);
    }
    if rows_fit <= 2 * HALO {
        return Err(Error::Gpu(format!(
            "lga: {} rows of {planes}×{w} values do not fit the {}-byte binding limit",
            2 * HALO + 1,
            gpu.max_binding_bytes()
        )));
    }
    Ok(pieces(h, rows_fit - 2 * HALO)
        .map(|(y0, len)| Strip { y0, y1: y0 + len, h0: y0.saturating_sub(HALO), h1: (y0 + len + HALO).min(h) })
        .collect())
}

/// Rows `h0..h1` of every plane of sample `n` of an (N, planes, H, W) tensor.
fn rows(n: usize, planes: usize, h: usize, w: usize, h0: usize, h1: usize) -> Blocks {
    Blocks { start: (n * planes * h + h0) * w, stride: h * w, count: planes, len: (h1 - h0) * w }
}

/// One sample's (or strip's) inputs, in place or gathered.
fn view(
    gpu: &Gpu,
    t: &GpuTensor,
    n: usize,
    planes: usize,
    [h, w]: [usize; 2],
    s: Strip,
    whole: bool,
) -> Result<Option<GpuTensor>> {
    if whole {
        return Ok(None);
    }
    let packed = gpu.empty(&[planes, s.h1 - s.h0, w])?;
    gpu.copy_blocks(t, rows(n, planes, h, w, s.h0, s.h1), &packed, Blocks::packed(planes, (s.h1 - s.h0) * w));
    Ok(Some(packed))
}

/// The tensor to bind for one sample or strip, and where that sample starts in it.
fn bound<'a>(packed: &'a Option<GpuTensor>, t: &'a GpuTensor, sample_start: usize) -> (&'a GpuTensor, usize) {
    match packed {
        Some(p) => (p, 0),
        None => (t, sample_start),
    }
}

/// Runs `entry` over every sample (or strip): inputs `a` and `b` with `planes_a`/`planes_b` planes,
/// output with `planes_out` planes, `block` of them per invocation (the filter gradient: its 3
/// disparity taps of one spatial tap).
fn run(
    gpu: &Gpu,
    (entry, block): (&'static str, usize),
    dims4: [usize; 4],
    (a, planes_a): (&GpuTensor, usize),
    (b, planes_b): (&GpuTensor, usize),
    (out, planes_out): (&GpuTensor, usize),
) -> Result<()> {
    let [n, d, h, w] = dims4;
    let strips = strips(gpu, dims4)?;
    let whole = strips.len() == 1;
    for sample in 0..n {
        for &s in &strips {
            let rows_h = s.h1 - s.h0;
            let va = view(gpu, a, sample, planes_a, [h, w], s, whole)?;
            let vb = view(gpu, b, sample, planes_b, [h, w], s, whole)?;
            let vo = if whole { None } else { Some(gpu.empty(&[planes_out, rows_h, w])?) };
            let (ta, sa) = bound(&va, a, sample * planes_a * h * w);
            let (tb, sb) = bound(&vb, b, sample * planes_b * h * w);
            let (to, so) = bound(&vo, out, sample * planes_out * h * w);
            let (wa, ba) = ta.window(gpu, sa, planes_a * rows_h * w)?;
            let (wb, bb) = tb.window(gpu, sb, planes_b * rows_h * w)?;
            let (wo, bo) = to.window(gpu, so, planes_out * rows_h * w)?;
            let invocations = planes_out.div_ceil(block) * rows_h * w;
            gpu.dispatch(
                Kernel { shader: &SHADER, entry },
                &[d as u32, rows_h as u32, w as u32, ba, bb, bo],
                &[wa, wb, wo],
                grid(invocations.div_ceil(WG)),
            );
            if let Some(packed) = &vo {
                let kept =
                    Blocks { start: (s.y0 - s.h0) * w, stride: rows_h * w, count: planes_out, len: (s.y1 - s.y0) * w };
                gpu.copy_blocks(packed, kept, out, rows(sample, planes_out, h, w, s.y0, s.y1));
            }
        }
    }
    Ok(())
}

pub fn lga(gpu: &Gpu, x: &GpuTensor, filters: &GpuTensor) -> Result<GpuTensor> {
    let dims4 = dims(x, filters)?;
    let y = gpu.empty(x.shape())?;
    run(gpu, ("lga_forward", BLOCK), dims4, (x, dims4[1]), (filters, LGA_TAPS), (&y, dims4[1]))?;
    Ok(y)
}

/// Gradients of [`lga`] for its input and its filters.
pub fn lga_backward(gpu: &Gpu, x: &GpuTensor, filters: &GpuTensor, gy: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
    let dims4 = dims(x, filters)?;
    if gy.shape() != x.shape() {
        return Err(Error::shape("lga_backward", format!("gradient {:?} vs input {:?}", gy.shape(), x.shape())));
    }
    let d = dims4[1];
    let gx = gpu.empty(x.shape())?;
    let gf = gpu.empty(filters.shape())?;
    run(gpu, ("lga_backward_data", BLOCK), dims4, (gy, d), (filters, LGA_TAPS), (&gx, d))?;
    run(gpu, ("lga_backward_filter", 3), dims4, (x, d), (gy, d), (&gf, LGA_TAPS))?;
    Ok((gx, gf))
}

/// `LGA2`: the same filters applied twice.
pub fn lga2(gpu: &Gpu, x: &GpuTensor, filters: &GpuTensor) -> Result<GpuTensor> {
    lga(gpu, &lga(gpu, x, filters)?, filters)
}

/// Gradients of [`lga2`]; the filter gradient sums both applications.
pub fn lga2_backward(gpu: &Gpu, x: &GpuTensor, filters: &GpuTensor, gy: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
    let once = lga(gpu, x, filters)?;
    let (g_once, gf_second) = lga_backward(gpu, &once, filters, gy)?;
    let (gx, gf_first) = lga_backward(gpu, x, filters, &g_once)?;
    Ok((gx, crate::elementwise::add(gpu, &gf_first, &gf_second)?))
}
