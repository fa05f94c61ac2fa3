//! Warping along x by a disparity (see `gastereo_ref::warp`), per sample and chunk of whole
//! channels, or per channel and range of rows where one channel exceeds a binding: every output
//! row reads only its own row of x, so the split is exact.

use crate::runtime::{grid, pieces, Gpu, GpuTensor, Kernel};
use crate::shader;
use gastereo_core::ops::warp::shape;
use gastereo_core::shapes::same_shape;
use gastereo_core::Result;

shader!("warp");

const WG: usize = 64;

/// Channels `c0..c0 + c_len` of sample `n`, rows `r0..r0 + rows` of each.
#[derive(Clone, Copy)]
struct Piece {
    n: usize,
    c0: usize,
    c_len: usize,
    r0: usize,
    rows: usize,
}

impl Piece {
    /// The elements of x (or y, or a gradient of either) this piece covers: start and length.
    fn features(&self, [_, c, h, w]: [usize; 4]) -> (usize, usize) {
        (((self.n * c + self.c0) * h + self.r0) * w, self.c_len * self.rows * w)
    }

    /// Its disparities' elements.
    fn pixels(&self, [_, _, h, w]: [usize; 4]) -> (usize, usize) {
        ((self.n * h + self.r0) * w, self.rows * w)
    }
}

fn plan(gpu: &Gpu, [n, c, h, w]: [usize; 4]) -> Result<Vec<Piece>> {
    let mut out = Vec::new();
    for b in 0..n {
        if h * w <= gpu.max_window_elems() {
            for (c0, c_len) in pieces(c, gpu.units_per_window(h * w, "warp")?) {
                out.push(Piece { n: b, c0, c_len, r0: 0, rows: h });
            }
        } else {
            let per = gpu.units_per_window(w, "warp")?;
            for ch in 0..c {
                out.extend(pieces(h, per).map(|(r0, rows)| Piece { n: b, c0: ch, c_len: 1, r0, rows }));
            }
        }
    }
    Ok(out)
}

/// The uniform words of a dispatch: the piece's layout and the windows' element offsets.
fn params(p: &Piece, w: usize, accumulate: bool, bases: [u32; 4]) -> Vec<u32> {
    let mut words = vec![p.c_len as u32, p.rows as u32, w as u32, accumulate as u32];
    words.extend(bases);
    words
}

pub fn warp(gpu: &Gpu, x: &GpuTensor, disp: &GpuTensor) -> Result<GpuTensor> {
    let dims = shape(x.shape(), disp.shape())?;
    let y = gpu.empty(x.shape())?;
    for p in plan(gpu, dims)? {
        let (f0, flen) = p.features(dims);
        let (d0, dlen) = p.pixels(dims);
        let (wx, bx) = x.window(gpu, f0, flen)?;
        let (wd, bd) = disp.window(gpu, d0, dlen)?;
        let (wy, by) = y.window(gpu, f0, flen)?;
        gpu.dispatch(
            Kernel { shader: &SHADER, entry: "warp_forward" },
            &params(&p, dims[3], false, [bx, bd, 0, by]),
            &[wx, wd, wy],
            grid(flen.div_ceil(WG)),
        );
    }
    Ok(y)
}

/// The gradients of x and of the disparities, given the output's gradient `gy`.
pub fn warp_backward(gpu: &Gpu, x: &GpuTensor, disp: &GpuTensor, gy: &GpuTensor) -> Result<(GpuTensor, GpuTensor)> {
    let dims = shape(x.shape(), disp.shape())?;
    same_shape("warp_backward", "output gradient", gy.shape(), x.shape())?;
    let (gx, gd) = (gpu.empty(x.shape())?, gpu.empty(disp.shape())?);
    for p in plan(gpu, dims)? {
        let (f0, flen) = p.features(dims);
        let (d0, dlen) = p.pixels(dims);
        let (wg, bg) = gy.window(gpu, f0, flen)?;
        let (wd, bd) = disp.window(gpu, d0, dlen)?;
        let (wgx, bgx) = gx.window(gpu, f0, flen)?;
        gpu.dispatch(
            Kernel { shader: &SHADER, entry: "warp_backward_input" },
            &params(&p, dims[3], false, [bg, bd, 0, bgx]),
            &[wg, wd, wgx],
            grid((p.c_len * p.rows).div_ceil(WG)),
        );
        let (wx, bx) = x.window(gpu, f0, flen)?;
        let (wg, bg) = gy.window(gpu, f0, flen)?;
        let (wd, bd) = disp.window(gpu, d0, dlen)?;
        let (wgd, bgd) = gd.window(gpu, d0, dlen)?;
        // Later chunks of the channels add to what the first wrote.
        gpu.dispatch(
            Kernel { shader: &SHADER, entry: "warp_backward_disparity" },
            &params(&p, dims[3], p.c0 > 0, [bx, bd, bg, bgd]),
            &[wx, wd, wg, wgd],
            grid(dlen.div_ceil(WG)),
        );
    }
    Ok((gx, gd))
}
