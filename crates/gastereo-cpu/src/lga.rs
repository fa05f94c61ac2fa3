//! Local guided aggregation (`lga_filtering_forward`, used as `LGA2`), as `gastereo-ref/src/lga.rs`
//! (which states the semantics: out-of-range taps read the centre). One task per (sample, row)
//! runs every disparity, so that the row's 75 filter planes stay in cache; the loops over a row
//! vectorize. The input gradient gathers (one writer per element).

use crate::parallel::Shared;
use gastereo_core::shapes::same_shape;
use gastereo_core::{Result, Tensor, LGA_TAPS};
use multiversion::multiversion;
use rayon::prelude::*;

/// Tap `k` as (dd, dy, dx).
#[inline(always)]
fn tap_offset(k: usize) -> (isize, isize, isize) {
    ((k / 25) as isize - 1, ((k / 5) % 5) as isize - 2, (k % 5) as isize - 2)
}

/// (N, D, H, W).
type Dims = [usize; 4];

/// The x range where `x + dx` stays inside a row of `w` (empty where the row is narrower than |dx|).
#[inline(always)]
fn inside(w: usize, dx: isize) -> std::ops::Range<usize> {
    let start = ((-dx).max(0) as usize).min(w);
    start..((w as isize - dx.max(0)).max(0) as usize).max(start)
}

/// The parts of a row of `w` outside `r`.
fn outside(w: usize, r: &std::ops::Range<usize>) -> impl Iterator<Item = usize> {
    (0..r.start).chain(r.end..w)
}

/// `out[x] += a[x] · b[x]`, vectorized.
#[inline(always)]
fn fma_rows(out: &mut [f32], a: &[f32], b: &[f32]) {
    out.iter_mut().zip(a).zip(b).for_each(|((o, &a), &b)| *o += a * b);
}

/// Row (d, y) of sample `n` of a (N, D, H, W) volume, if inside.
#[inline(always)]
fn row(t: &[f32], [_, dn, h, w]: Dims, n: usize, d: isize, y: isize) -> Option<&[f32]> {
    ((0..dn as isize).contains(&d) && (0..h as isize).contains(&y))
        .then(|| &t[((n * dn + d as usize) * h + y as usize) * w..][..w])
}

/// [`accumulate_tap`] on the columns `range` of the row only.
#[inline(always)]
fn accumulate_tap_range(
    out: &mut [f32],
    f: &[f32],
    src: Option<&[f32]>,
    centre: &[f32],
    dx: isize,
    range: std::ops::Range<usize>,
) {
    let w = out.len() as isize;
    for x in range {
        let v = match src {
            Some(s) if (0..w).contains(&(x as isize + dx)) => s[(x as isize + dx) as usize],
            _ => centre[x],
        };
        out[x] += f[x] * v;
    }
}

/// `out += f · V` along one row for tap (dd, dy, dx): V is the source row shifted by dx where the
/// tap is inside, else the centre row.
#[inline(always)]
fn accumulate_tap(out: &mut [f32], f: &[f32], src: Option<&[f32]>, centre: &[f32], dx: isize) {
    let w = out.len();
    match src {
        None => fma_rows(out, f, centre),
        Some(s) => {
            let r = inside(w, dx);
            for x in outside(w, &r) {
                out[x] += f[x] * centre[x];
            }
            if !r.is_empty() {
                let shifted = &s[(r.start as isize + dx) as usize..][..r.len()];
                fma_rows(&mut out[r.clone()], &f[r], shifted);
            }
        }
    }
}

/// Output positions accumulated in registers at once by [`lga`].
const LANES: usize = 32;

pub fn lga(x: &Tensor, filters: &Tensor) -> Result<Tensor> {
    let dims = gastereo_core::shapes::lga(x.shape(), filters.shape())?;
    let [n, _, h, _] = dims;
    let mut y = Tensor::zeros(x.shape());
    let dst = Shared::new(y.data_mut());
    let (xd, fd) = (x.data(), filters.data());
    (0..n * h).into_par_iter().for_each(|t| lga_row(xd, fd, dims, (t / h, t % h), dst));
    Ok(y)
}

/// Gradients of [`lga`] for its input and its filters.
pub fn lga_backward(x: &Tensor, filters: &Tensor, gy: &Tensor) -> Result<(Tensor, Tensor)> {
    let dims = gastereo_core::shapes::lga(x.shape(), filters.shape())?;
    same_shape("lga_backward", "output gradient", gy.shape(), x.shape())?;
    let [n, _, h, _] = dims;
    let (xd, fd, gd) = (x.data(), filters.data(), gy.data());
    let mut gx = Tensor::zeros(x.shape());
    let mut gf = Tensor::zeros(filters.shape());
    let (gx_out, gf_out) = (Shared::new(gx.data_mut()), Shared::new(gf.data_mut()));
    (0..n * h).into_par_iter().for_each(|t| lga_backward_row((xd, fd, gd), dims, (t / h, t % h), (gx_out, gf_out)));
    Ok((gx, gf))
}

/// Row `yy` of sample `b` of [`lga`], every disparity; compiled for AVX2 too and picked at run
/// time (the same operations in the same order, so the same result).
#[multiversion(targets("x86_64+avx2+fma"))]
fn lga_row(xd: &[f32], fd: &[f32], dims: Dims, (b, yy): (usize, usize), dst: Shared) {
    let [_, dn, h, w] = dims;
    let f: Vec<&[f32]> = (0..LGA_TAPS).map(|k| &fd[((b * LGA_TAPS + k) * h + yy) * w..][..w]).collect();
    for d in 0..dn {
        let centre = row(xd, dims, b, d as isize, yy as isize).expect("inside");
        // Each tap's source row (the centre row where the tap leaves the volume in D or H).
        let taps: Vec<(Option<&[f32]>, isize)> = (0..LGA_TAPS)
            .map(|k| {
                let (dd, dy, dx) = tap_offset(k);
                (row(xd, dims, b, d as isize + dd, yy as isize + dy), dx)
            })
            .collect();
        // SAFETY: row (b, d, yy) belongs to this task alone.
        let out = unsafe { dst.slice(((b * dn + d) * h + yy) * w, w) };
        // Away from the row's ends every tap is inside along W: LANES outputs stay in
        // registers over the 75 taps. The ends take the general path.
        let (lo, hi) = (2, w.saturating_sub(2));
        let mut x0 = lo;
        while x0 + LANES <= hi {
            let mut acc = [0.0f32; LANES];
            for (k, &(src, dx)) in taps.iter().enumerate() {
                let fk = &f[k][x0..x0 + LANES];
                let s = match src {
                    Some(s) => &s[(x0 as isize + dx) as usize..][..LANES],
                    None => &centre[x0..x0 + LANES],
                };
                for j in 0..LANES {
                    acc[j] += fk[j] * s[j];
                }
            }
            out[x0..x0 + LANES].copy_from_slice(&acc);
            x0 += LANES;
        }
        for range in [0..lo.min(w), x0.max(lo.min(w))..w] {
            for (k, &(src, dx)) in taps.iter().enumerate() {
                accumulate_tap_range(out, f[k], src, centre, dx, range.clone());
            }
        }
    }
}
/// Row `yy` of sample `b` of both gradients of [`lga_backward`], as [`lga_row`].
#[multiversion(targets("x86_64+avx2+fma"))]
fn lga_backward_row(
    (xd, fd, gd): (&[f32], &[f32], &[f32]),
    dims: Dims,
    (b, yy): (usize, usize),
    (gx_out, gf_out): (Shared, Shared),
) {
    let [_, dn, h, w] = dims;
    let f = |k: usize, y: usize| &fd[((b * LGA_TAPS + k) * h + y) * w..][..w];
    for d in 0..dn {
        let g = row(gd, dims, b, d as isize, yy as isize).expect("inside");
        // SAFETY: row (b, d, yy) of gx belongs to this task alone.
        let out = unsafe { gx_out.slice(((b * dn + d) * h + yy) * w, w) };
        for k in 0..LGA_TAPS {
            let (dd, dy, dx) = tap_offset(k);
            // Outputs o = p − offset whose tap k reads this row.
            if let Some(go) = row(gd, dims, b, d as isize - dd, yy as isize - dy) {
                let fo = f(k, (yy as isize - dy) as usize);
                let r = inside(w, -dx);
                if !r.is_empty() {
                    let o = (r.start as isize - dx) as usize..(r.end as isize - dx) as usize;
                    fma_rows(&mut out[r], &fo[o.clone()], &go[o]);
                }
            }
            // Taps of this row's own outputs that leave the volume read the centre.
            let fk = f(k, yy);
            if row(xd, dims, b, d as isize + dd, yy as isize + dy).is_some() {
                let r = inside(w, dx);
                for x in outside(w, &r) {
                    out[x] += fk[x] * g[x];
                }
            } else {
                fma_rows(out, fk, g);
            }
        }
    }
    for k in 0..LGA_TAPS {
        let (dd, dy, dx) = tap_offset(k);
        // SAFETY: row (b, k, yy) of gf belongs to this task alone.
        let out = unsafe { gf_out.slice(((b * LGA_TAPS + k) * h + yy) * w, w) };
        for d in 0..dn {
            let g = row(gd, dims, b, d as isize, yy as isize).expect("inside");
            let centre = row(xd, dims, b, d as isize, yy as isize).expect("inside");
            accumulate_tap(out, g, row(xd, dims, b, d as isize + dd, yy as isize + dy), centre, dx);
        }
    }
}

/// `LGA2`: the same filter applied twice.
pub fn lga2(x: &Tensor, filters: &Tensor) -> Result<Tensor> {
    lga(&lga(x, filters)?, filters)
}

/// Gradients of [`lga2`]; the filter gradient sums both applications.
pub fn lga2_backward(x: &Tensor, filters: &Tensor, gy: &Tensor) -> Result<(Tensor, Tensor)> {
    let once = lga(x, filters)?;
    let (g_once, mut gf) = lga_backward(&once, filters, gy)?;
    let (gx, gf_first) = lga_backward(x, filters, &g_once)?;
    gf.add_assign(&gf_first);
    Ok((gx, gf))
}
