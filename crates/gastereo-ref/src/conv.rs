//! `Conv2d` / `Conv3d` without bias, as PyTorch: weight (Co, Ci, k…), zero padding.
//! A 2D convolution is the 3D one with a depth of 1.
//!
//! `y[n,o,P] = Σ_{i,k} w[o,i,k] · x[n,i,P·s − p + k]`, taps outside the input read 0.

use gastereo_core::{ConvGeometry, ConvParams, Real, Result, Tensor};

/// Calls `f(small index, big index, kernel index)` for every tap of a (transposed) convolution,
/// indices flattened over (D, H, W). The small side is the output of a convolution (the input of a
/// transposed one); a big-side position is `small · s − p + k`, and out-of-range taps are skipped.
pub(crate) fn for_each_tap(
    small: [usize; 3],
    big: [usize; 3],
    g: &ConvGeometry,
    mut f: impl FnMut(usize, usize, usize),
) {
    // The taps along one axis of one small-side position: (kernel index, big-side index).
    let axis = |a: usize, pos: usize| {
        (0..g.kernel[a]).filter_map(move |k| {
            let v = (pos * g.stride[a] + k) as isize - g.padding[a] as isize;
            (v >= 0 && (v as usize) < big[a]).then_some((k, v as usize))
        })
    };
    for sd in 0..small[0] {
        for sh in 0..small[1] {
            for sw in 0..small[2] {
                let s_idx = (sd * small[1] + sh) * small[2] + sw;
                for (kd, bd) in axis(0, sd) {
                    for (kh, bh) in axis(1, sh) {
                        for (kw, bw) in axis(2, sw) {
                            let k_idx = (kd * g.kernel[1] + kh) * g.kernel[2] + kw;
                            f(s_idx, (bd * big[1] + bh) * big[2] + bw, k_idx);
                        }
                    }
                }
            }
        }
    }
}

pub fn conv<T: Real>(x: &Tensor<T>, w: &Tensor<T>, p: ConvParams) -> Result<Tensor<T>> {
    let g = ConvGeometry::conv(x.shape(), w.shape(), p)?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (big, small) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let mut y = Tensor::zeros(&g.out_shape(x.shape().len()));
    let (xd, wd, yd) = (x.data(), w.data(), y.data_mut());
    for n in 0..g.batch {
        for o in 0..co {
            let yo = &mut yd[(n * co + o) * small..][..small];
            for i in 0..ci {
                let xi = &xd[(n * ci + i) * big..][..big];
                let wk = &wd[(o * ci + i) * kn..][..kn];
                for_each_tap(g.out_dims, g.in_dims, &g, |s, b, k| yo[s] = yo[s] + wk[k] * xi[b]);
            }
        }
    }
    Ok(y)
}

/// Gradients of [`conv`] for its input and its weight.
pub fn conv_backward<T: Real>(
    x: &Tensor<T>,
    w: &Tensor<T>,
    gy: &Tensor<T>,
    p: ConvParams,
) -> Result<(Tensor<T>, Tensor<T>)> {
    Ok((conv_backward_input(x.shape(), w, gy, p)?, conv_backward_weight(x, w.shape(), gy, p)?))
}

fn backward_geometry<T: Real>(x: &[usize], w: &[usize], gy: &Tensor<T>, p: ConvParams) -> Result<ConvGeometry> {
    let g = ConvGeometry::conv(x, w, p)?;
    gastereo_core::shapes::same_shape("conv_backward", "output gradient", gy.shape(), &g.out_shape(x.len()))?;
    Ok(g)
}

/// The gradient of [`conv`] for its input (of shape `x_shape`).
pub fn conv_backward_input<T: Real>(
    x_shape: &[usize],
    w: &Tensor<T>,
    gy: &Tensor<T>,
    p: ConvParams,
) -> Result<Tensor<T>> {
    let g = backward_geometry(x_shape, w.shape(), gy, p)?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (big, small) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let mut gx = Tensor::zeros(x_shape);
    for n in 0..g.batch {
        for o in 0..co {
            let go = &gy.data()[(n * co + o) * small..][..small];
            for i in 0..ci {
                let gxi = &mut gx.data_mut()[(n * ci + i) * big..][..big];
                let wk = &w.data()[(o * ci + i) * kn..][..kn];
                for_each_tap(g.out_dims, g.in_dims, &g, |s, b, k| gxi[b] = gxi[b] + wk[k] * go[s]);
            }
        }
    }
    Ok(gx)
}

/// The gradient of [`conv`] for its weight (of shape `w_shape`).
pub fn conv_backward_weight<T: Real>(
    x: &Tensor<T>,
    w_shape: &[usize],
    gy: &Tensor<T>,
    p: ConvParams,
) -> Result<Tensor<T>> {
    let g = backward_geometry(x.shape(), w_shape, gy, p)?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (big, small) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let mut gw = Tensor::zeros(w_shape);
    for n in 0..g.batch {
        for o in 0..co {
            let go = &gy.data()[(n * co + o) * small..][..small];
            for i in 0..ci {
                let xi = &x.data()[(n * ci + i) * big..][..big];
                let gwk = &mut gw.data_mut()[(o * ci + i) * kn..][..kn];
                for_each_tap(g.out_dims, g.in_dims, &g, |s, b, k| gwk[k] = gwk[k] + xi[b] * go[s]);
            }
        }
    }
    Ok(gw)
}
