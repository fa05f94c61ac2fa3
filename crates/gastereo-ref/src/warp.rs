//! Warping along x by a disparity (`Op::Warp`, rules in `gastereo_core::ops::warp`): output
//! `(n, c, h, w)` is row `(n, c, h)` of x sampled at `s = w − d(n, h, w)`: with `i = floor(s)` and
//! `λ = s − i`, `(1 − λ)·x[i] + λ·x[i + 1]`, each tap 0 outside `0..W` (PyTorch's `grid_sample`,
//! bilinear, zero padding, `align_corners=True`); a non-finite `s` reads 0.
//!
//! Backward, as PyTorch differentiates it: each tap's weight times the output gradient flows to
//! its column of x; the disparity gets `−Σ_c gy·(x[i + 1] − x[i])` (the slope between the taps,
//! the right-hand one where `s` is a whole column).

use gastereo_core::ops::warp::shape;
use gastereo_core::{Real, Result, Tensor};

/// The two taps of sample position `s` in a row of `width`: (column, weight), `None` outside.
pub fn taps<T: Real>(s: T, width: usize) -> [(Option<usize>, T); 2] {
    if !s.is_finite() {
        return [(None, T::zero()); 2];
    }
    let f = s.floor();
    let lambda = s - f;
    // Far outside the row, both taps miss; the comparison avoids converting huge positions.
    let column = |k: f64| {
        let i = f + T::of(k);
        (i >= T::zero() && i < T::of(width as f64)).then(|| i.to_usize().expect("a column inside the row"))
    };
    [(column(0.0), T::one() - lambda), (column(1.0), lambda)]
}

pub fn warp<T: Real>(x: &Tensor<T>, disp: &Tensor<T>) -> Result<Tensor<T>> {
    let [n, c, h, w] = shape(x.shape(), disp.shape())?;
    let mut y = Tensor::zeros(x.shape());
    let (xd, dd) = (x.data(), disp.data());
    let yd = y.data_mut();
    for b in 0..n {
        for ch in 0..c {
            for r in 0..h {
                let row = ((b * c + ch) * h + r) * w;
                for col in 0..w {
                    let s = T::of(col as f64) - dd[(b * h + r) * w + col];
                    let mut v = T::zero();
                    for (i, f) in taps(s, w) {
                        if let Some(i) = i {
                            v = v + f * xd[row + i];
                        }
                    }
                    yd[row + col] = v;
                }
            }
        }
    }
    Ok(y)
}

/// The gradients of x and of the disparities, given the output's gradient `gy`.
pub fn warp_backward<T: Real>(x: &Tensor<T>, disp: &Tensor<T>, gy: &Tensor<T>) -> Result<(Tensor<T>, Tensor<T>)> {
    let [n, c, h, w] = shape(x.shape(), disp.shape())?;
    gastereo_core::shapes::same_shape("warp_backward", "output gradient", gy.shape(), x.shape())?;
    let (mut gx, mut gd) = (Tensor::zeros(x.shape()), Tensor::zeros(disp.shape()));
    let (xd, dd, gyd) = (x.data(), disp.data(), gy.data());
    let (gxd, gdd) = (gx.data_mut(), gd.data_mut());
    for b in 0..n {
        for ch in 0..c {
            for r in 0..h {
                let row = ((b * c + ch) * h + r) * w;
                for col in 0..w {
                    let p = (b * h + r) * w + col;
                    let g = gyd[row + col];
                    let s = T::of(col as f64) - dd[p];
                    let taps = taps(s, w);
                    let at = |i: Option<usize>| i.map_or(T::zero(), |i| xd[row + i]);
                    for (i, f) in taps {
                        if let Some(i) = i {
                            gxd[row + i] = gxd[row + i] + f * g;
                        }
                    }
                    if s.is_finite() {
                        gdd[p] = gdd[p] - g * (at(taps[1].0) - at(taps[0].0));
                    }
                }
            }
        }
    }
    Ok((gx, gd))
}
