//! Local guided aggregation (`lga_filtering_forward`, used as `LGA2`).
//!
//! On x (N, D, H, W) with filters (N, 75, H, W) owned by the output pixel and shared by all D:
//!
//! ```text
//! out(d,y,x) = Σ_{dd∈−1..1, dy∈−2..2, dx∈−2..2} W[(dd+1)·25 + (dy+2)·5 + (dx+2), y, x] · V(d+dd, y+dy, x+dx)
//! V(d',y',x') = x(d',y',x') inside the volume, x(d,y,x) (the centre) outside
//! ```
//!
//! `LGA2` applies the same (L1-normalized) filter twice.

use gastereo_core::shapes::same_shape;
use gastereo_core::{Real, Result, Tensor, LGA_TAPS};

/// Tap `k` as (dd, dy, dx).
pub fn tap_offset(k: usize) -> (isize, isize, isize) {
    ((k / 25) as isize - 1, ((k / 5) % 5) as isize - 2, (k % 5) as isize - 2)
}

/// Calls `f(out index, source index, filter index)` for every tap, the source being the centre
/// where the tap leaves the volume.
fn for_each_tap(dims: [usize; 4], mut f: impl FnMut(usize, usize, usize)) {
    let [n, d, h, w] = dims;
    for b in 0..n {
        for z in 0..d {
            for y in 0..h {
                for x in 0..w {
                    let out = ((b * d + z) * h + y) * w + x;
                    for k in 0..LGA_TAPS {
                        let (dd, dy, dx) = tap_offset(k);
                        let (sz, sy, sx) = (z as isize + dd, y as isize + dy, x as isize + dx);
                        let inside = (0..d as isize).contains(&sz)
                            && (0..h as isize).contains(&sy)
                            && (0..w as isize).contains(&sx);
                        let src =
                            if inside { ((b * d + sz as usize) * h + sy as usize) * w + sx as usize } else { out };
                        f(out, src, ((b * LGA_TAPS + k) * h + y) * w + x);
                    }
                }
            }
        }
    }
}

pub fn lga<T: Real>(x: &Tensor<T>, filters: &Tensor<T>) -> Result<Tensor<T>> {
    let dims = gastereo_core::shapes::lga(x.shape(), filters.shape())?;
    let mut y = Tensor::zeros(x.shape());
    for_each_tap(dims, |o, s, k| {
        let v = &mut y.data_mut()[o];
        *v = *v + filters.data()[k] * x.data()[s];
    });
    Ok(y)
}

/// Gradients of [`lga`] for its input and its filters.
pub fn lga_backward<T: Real>(x: &Tensor<T>, filters: &Tensor<T>, gy: &Tensor<T>) -> Result<(Tensor<T>, Tensor<T>)> {
    let dims = gastereo_core::shapes::lga(x.shape(), filters.shape())?;
    same_shape("lga_backward", "output gradient", gy.shape(), x.shape())?;
    let mut gx = Tensor::zeros(x.shape());
    let mut gf = Tensor::zeros(filters.shape());
    for_each_tap(dims, |o, s, k| {
        let g = gy.data()[o];
        gx.data_mut()[s] = gx.data()[s] + filters.data()[k] * g;
        gf.data_mut()[k] = gf.data()[k] + x.data()[s] * g;
    });
    Ok((gx, gf))
}

/// `LGA2`: the same filter applied twice.
pub fn lga2<T: Real>(x: &Tensor<T>, filters: &Tensor<T>) -> Result<Tensor<T>> {
    lga(&lga(x, filters)?, filters)
}

/// Gradients of [`lga2`]; the filter gradient sums both applications.
pub fn lga2_backward<T: Real>(x: &Tensor<T>, filters: &Tensor<T>, gy: &Tensor<T>) -> Result<(Tensor<T>, Tensor<T>)> {
    let once = lga(x, filters)?;
    let (g_once, mut gf) = lga_backward(&once, filters, gy)?;
    let (gx, gf_first) = lga_backward(x, filters, &g_once)?;
    gf.add_assign(&gf_first);
    Ok((gx, gf))
}
