//! Semi-global guided aggregation (see `gastereo_ref::sga`): one dispatch per direction and
//! channel chunk, the scan inside the shader, by a workgroup or by one invocation per (channel,
//! path) or by a subgroup ([`SgaVariant`]).

use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel, Shader, Window};
use crate::shader;
use gastereo_core::{shapes, Error, Result, SGA_DIRECTIONS, SGA_WEIGHTS};

shader!("sga");

/// `sga.wgsl` with the entries of `subgroups/sga.wgsl`, a module of its own because it validates
/// only on devices with the subgroup feature: built only where [`SgaVariant::Subgroup`] runs.
/// (naga 30 takes subgroup operations without WGSL's `enable subgroups;`, and rejects it.)
static SUBGROUP_SHADER: Shader = Shader {
    name: "sga_subgroups",
    source: concat!(
        include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders/sga.wgsl")),
        include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shaders/subgroups/sga.wgsl")),
    ),
};

/// Workgroup size of every SGA kernel.
const WG: usize = 64;
/// Disparities per lane at most in the subgroup kernels (their `SG_PER`).
const SG_PER: usize = 32;

/// Disparities one workgroup handles (64 invocations × 4).
const MAX_D: usize = 256;

#[derive(Clone, Copy)]
struct Dims {
    n: usize,
    c: usize,
    d: usize,
    h: usize,
    w: usize,
}

impl Dims {
    fn of(cost: &GpuTensor, guidance: &GpuTensor) -> Result<Dims> {
        let [n, c, d, h, w] = shapes::sga(cost.shape(), guidance.shape())?;
        if d > MAX_D {
            return Err(Error::shape("sga", format!("{d} disparities > {MAX_D}")));
        }
        Ok(Dims { n, c, d, h, w })
    }

    fn slab(&self) -> usize {
        self.d * self.h * self.w
    }

    fn hw(&self) -> usize {
        self.h * self.w
    }

    /// Channels per dispatch, bounded by the cost slabs and the guidance slabs.
    fn per_chunk(&self, gpu: &Gpu) -> Result<usize> {
        Ok(gpu
            .units_per_window(self.slab(), "sga cost")?
            .min(gpu.units_per_window(SGA_WEIGHTS * self.hw(), "sga guidance")?))
    }

    /// Workgroups of one dispatch: one per (channel, path), or one per 64 of them.
    /// Workgroups for `channels` × the paths of direction `dir`, `per_group` paths each.
    fn groups(&self, channels: usize, dir: usize, per_group: usize) -> [u32; 3] {
        let paths = channels * if dir < 2 { self.w } else { self.h };
        grid(paths.div_ceil(per_group))
    }

    /// Element range of direction `dir`'s weights for channels `c0..c0+len` of sample `n`.
    fn guidance_range(&self, n: usize, dir: usize, (c0, len): (usize, usize)) -> (usize, usize) {
        let chan = n * SGA_DIRECTIONS * SGA_WEIGHTS * self.c + (dir * self.c + c0) * SGA_WEIGHTS;
        (chan * self.hw(), len * SGA_WEIGHTS * self.hw())
    }
}

/// The uniform words: sizes, then the bases of up to 7 windows in binding order.
fn params(dims: &Dims, channels: usize, dir: usize, accumulate: bool, bases: &[u32]) -> Vec<u32> {
    let mut p = vec![channels as u32, dims.d as u32, dims.h as u32, dims.w as u32, dir as u32, accumulate as u32];
    p.extend(bases);
    p
}

/// How the forward scan is spread over the device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SgaVariant {
    /// A workgroup per (channel, path), its invocations sharing the disparities and reducing their
    /// max every step: parallel enough for a discrete GPU.
    Workgroup,
    /// An invocation per (channel, path) holding all its disparities: no barriers, for adapters
    /// that emulate a GPU on the CPU (lavapipe, the forward at GA-Net-1's 1000×300: 6.3 → 0.56 s).
    Lines,
    /// A subgroup per (channel, path), each lane a block of its disparities, the per-step max by
    /// `subgroupMax` and the neighbours across blocks by shuffles: no workgroup memory or barriers
    /// on GPUs that have subgroups (the forward scans; the backward runs as [`SgaVariant::Workgroup`]).
    /// Where the adapter has no subgroups, or D exceeds 32 per lane, it runs as `Workgroup`.
    Subgroup,
}

impl SgaVariant {
    /// The kernel of `entry` in this variant, and how many paths each of its workgroups takes.
    fn kernel(self, gpu: &Gpu, entry: &'static str, d: usize) -> (Kernel, usize) {
        let plain = |entry| (Kernel { shader: &SHADER, entry }, 1);
        match (self, entry) {
            (SgaVariant::Lines, "sga_forward") => (Kernel { shader: &SHADER, entry: "sga_forward_lines" }, WG),
            (SgaVariant::Lines, "sga_aggregate") => (Kernel { shader: &SHADER, entry: "sga_aggregate_lines" }, WG),
            (SgaVariant::Lines, _) => (Kernel { shader: &SHADER, entry: "sga_backward_lines" }, WG),
            (SgaVariant::Subgroup, "sga_forward" | "sga_aggregate") => match gpu.subgroup_sizes() {
                Some((min, max)) if (max as usize) <= WG && d <= SG_PER * min as usize => {
                    let entry = if entry == "sga_forward" { "sga_forward_subgroup" } else { "sga_aggregate_subgroup" };
                    (Kernel { shader: &SUBGROUP_SHADER, entry }, WG / max as usize)
                }
                _ => plain(entry),
            },
            (_, e) => plain(e),
        }
    }

    /// The variant for `gpu`'s kind of adapter.
    pub fn for_adapter(gpu: &Gpu) -> SgaVariant {
        if gpu.emulated() {
            SgaVariant::Lines
        } else if gpu.subgroup_sizes().is_some() {
            SgaVariant::Subgroup
        } else {
            SgaVariant::Workgroup
        }
    }
}

/// Dispatches a forward scan (`per_group` paths a workgroup) once per sample, channel chunk and
/// direction, bound to the chunk's cost, the direction's weights and the chunk of each of
/// `outputs`.
fn scan_all(
    gpu: &Gpu,
    dims: &Dims,
    (cost, guidance): (&GpuTensor, &GpuTensor),
    (kernel, per_group): (Kernel, usize),
    outputs: &[&GpuTensor],
) -> Result<()> {
    let per = dims.per_chunk(gpu)?;
    for n in 0..dims.n {
        for chunk in pieces(dims.c, per) {
            let range = ((n * dims.c + chunk.0) * dims.slab(), chunk.1 * dims.slab());
            let cost_chunk = cost.window(gpu, range.0, range.1)?;
            let out_chunks = outputs.iter().map(|t| t.window(gpu, range.0, range.1)).collect::<Result<Vec<_>>>()?;
            for dir in 0..SGA_DIRECTIONS {
                let (g0, gl) = dims.guidance_range(n, dir, chunk);
                let bound: Vec<(Window, u32)> =
                    [cost_chunk, guidance.window(gpu, g0, gl)?].into_iter().chain(out_chunks.iter().copied()).collect();
                let (windows, bases): (Vec<Window>, Vec<u32>) = bound.into_iter().unzip();
                gpu.dispatch(
                    kernel,
                    &params(dims, chunk.1, dir, false, &bases),
                    &windows,
                    dims.groups(chunk.1, dir, per_group),
                );
            }
        }
    }
    Ok(())
}

/// Forward for inference: the aggregated cost without the winning directions, which only a
/// backward needs; [`SgaVariant::Lines`] then writes no mask (lavapipe, `--quick`: 18 → 14.5
/// ms, and one volume less memory), the other variants run [`sga`].
pub fn sga_max(gpu: &Gpu, cost: &GpuTensor, guidance: &GpuTensor) -> Result<GpuTensor> {
    sga_max_with(gpu, cost, guidance, SgaVariant::for_adapter(gpu))
}

/// [`sga_max`] by a given variant (the tests force each).
pub fn sga_max_with(gpu: &Gpu, cost: &GpuTensor, guidance: &GpuTensor, variant: SgaVariant) -> Result<GpuTensor> {
    if variant != SgaVariant::Lines {
        return Ok(sga_with(gpu, cost, guidance, variant)?.0);
    }
    let dims = Dims::of(cost, guidance)?;
    let out = gpu.empty(cost.shape())?;
    let kernel = (Kernel { shader: &SHADER, entry: "sga_max_lines" }, WG);
    scan_all(gpu, &dims, (cost, guidance), kernel, &[&out])?;
    Ok(out)
}

/// Forward: the aggregated cost and the winning direction of each element (as f32 0..3), by the
/// adapter's variant.
pub fn sga(gpu: &Gpu, cost: &GpuTensor, guidance: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
    sga_with(gpu, cost, guidance, SgaVariant::for_adapter(gpu))
}

/// [`sga`] by a given variant (the tests force each).
pub fn sga_with(
    gpu: &Gpu,
    cost: &GpuTensor,
    guidance: &GpuTensor,
    variant: SgaVariant,
) -> Result<(GpuTensor, GpuTensor)> {
    let dims = Dims::of(cost, guidance)?;
    let out = gpu.empty(cost.shape())?;
    let mask = gpu.empty(cost.shape())?;
    scan_all(gpu, &dims, (cost, guidance), variant.kernel(gpu, "sga_forward", dims.d), &[&out, &mask])?;
    Ok((out, mask))
}

/// Exact gradients of [`sga`] for the cost and the guidance, by the adapter's variant. Each
/// direction's A is recomputed into a chunk-sized scratch tensor, then walked backwards.
pub fn sga_backward(
    gpu: &Gpu,
    cost: &GpuTensor,
    guidance: &GpuTensor,
    mask: &GpuTensor,
    gy: &GpuTensor,
) -> Result<(GpuTensor, GpuTensor)> {
    sga_backward_with(gpu, (cost, guidance, mask, gy), SgaVariant::for_adapter(gpu))
}

/// [`sga_backward`] by a given variant.
pub fn sga_backward_with(
    gpu: &Gpu,
    (cost, guidance, mask, gy): (&GpuTensor, &GpuTensor, &GpuTensor, &GpuTensor),
    variant: SgaVariant,
) -> Result<(GpuTensor, GpuTensor)> {
    let dims = Dims::of(cost, guidance)?;
    for (what, t) in [("mask", mask), ("output gradient", gy)] {
        if t.shape() != cost.shape() {
            return Err(Error::shape("sga_backward", format!("{what} is {:?}, cost {:?}", t.shape(), cost.shape())));
        }
    }
    let gcost = gpu.empty(cost.shape())?;
    let gguid = gpu.empty(guidance.shape())?;
    let (aggregate, aggregate_group) = variant.kernel(gpu, "sga_aggregate", dims.d);
    let (backward, backward_group) = variant.kernel(gpu, "sga_backward", dims.d);
    let per = dims.per_chunk(gpu)?;
    for n in 0..dims.n {
        for chunk in pieces(dims.c, per) {
            let range = ((n * dims.c + chunk.0) * dims.slab(), chunk.1 * dims.slab());
            let agg = gpu.empty(&[chunk.1, dims.d, dims.h, dims.w])?;
            let (wc, bc) = cost.window(gpu, range.0, range.1)?;
            let (wa, ba) = agg.window(gpu, 0, range.1)?;
            let (wm, bm) = mask.window(gpu, range.0, range.1)?;
            let (wy, by) = gy.window(gpu, range.0, range.1)?;
            let (wgc, bgc) = gcost.window(gpu, range.0, range.1)?;
            for dir in 0..SGA_DIRECTIONS {
                let (g0, gl) = dims.guidance_range(n, dir, chunk);
                let (wg, bg) = guidance.window(gpu, g0, gl)?;
                let (wgg, bgg) = gguid.window(gpu, g0, gl)?;
                // The scan shares its code with sga_forward, so the layout has the mask binding too;
                // in this mode the shader never writes it.
                gpu.dispatch(
                    aggregate,
                    &params(&dims, chunk.1, dir, false, &[bc, bg, ba, bm]),
                    &[wc, wg, wa, wm],
                    dims.groups(chunk.1, dir, aggregate_group),
                );
                let windows: [Window; 7] = [wc, wg, wa, wm, wy, wgc, wgg];
                gpu.dispatch(
                    backward,
                    &params(&dims, chunk.1, dir, dir > 0, &[bc, bg, ba, bm, by, bgc, bgg]),
                    &windows,
                    dims.groups(chunk.1, dir, backward_group),
                );
            }
        }
    }
    Ok((gcost, gguid))
}
