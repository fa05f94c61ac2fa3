//! `ConvTranspose2d` / `ConvTranspose3d` without bias, as PyTorch: weight (Ci, Co, k…).
//!
//! By definition each input element scatters into the output: `y[n,o,P·s − p + k] += x[n,i,P] · w[i,o,k]`.

use crate::conv::for_each_tap;
use gastereo_core::{ConvGeometry, ConvParams, Real, Result, Tensor};

pub fn conv_transpose<T: Real>(x: &Tensor<T>, w: &Tensor<T>, p: ConvParams) -> Result<Tensor<T>> {
    let g = ConvGeometry::conv_transpose(x.shape(), w.shape(), p)?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (small, big) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let mut y = Tensor::zeros(&g.out_shape(x.shape().len()));
    let (xd, wd, yd) = (x.data(), w.data(), y.data_mut());
    for n in 0..g.batch {
        for i in 0..ci {
            let xi = &xd[(n * ci + i) * small..][..small];
            for o in 0..co {
                let yo = &mut yd[(n * co + o) * big..][..big];
                let wk = &wd[(i * co + o) * kn..][..kn];
                for_each_tap(g.in_dims, g.out_dims, &g, |s, b, k| yo[b] = yo[b] + xi[s] * wk[k]);
            }
        }
    }
    Ok(y)
}

/// Gradients of [`conv_transpose`] for its input and its weight.
pub fn conv_transpose_backward<T: Real>(
    x: &Tensor<T>,
    w: &Tensor<T>,
    gy: &Tensor<T>,
    p: ConvParams,
) -> Result<(Tensor<T>, Tensor<T>)> {
    Ok((conv_transpose_backward_input(x.shape(), w, gy, p)?, conv_transpose_backward_weight(x, w.shape(), gy, p)?))
}

fn backward_geometry<T: Real>(x: &[usize], w: &[usize], gy: &Tensor<T>, p: ConvParams) -> Result<ConvGeometry> {
    let g = ConvGeometry::conv_transpose(x, w, p)?;
    gastereo_core::shapes::same_shape("conv_transpose_backward", "output gradient", gy.shape(), &g.out_shape(x.len()))?;
    Ok(g)
}

/// The gradient of [`conv_transpose`] for its input (of shape `x_shape`).
pub fn conv_transpose_backward_input<T: Real>(
    x_shape: &[usize],
    w: &Tensor<T>,
    gy: &Tensor<T>,
    p: ConvParams,
) -> Result<Tensor<T>> {
    let g = backward_geometry(x_shape, w.shape(), gy, p)?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (small, big) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let mut gx = Tensor::zeros(x_shape);
    for n in 0..g.batch {
        for i in 0..ci {
            let gxi = &mut gx.data_mut()[(n * ci + i) * small..][..small];
            for o in 0..co {
                let go = &gy.data()[(n * co + o) * big..][..big];
                let wk = &w.data()[(i * co + o) * kn..][..kn];
                for_each_tap(g.in_dims, g.out_dims, &g, |s, b, k| gxi[s] = gxi[s] + wk[k] * go[b]);
            }
        }
    }
    Ok(gx)
}

/// The gradient of [`conv_transpose`] for its weight (of shape `w_shape`).
pub fn conv_transpose_backward_weight<T: Real>(
    x: &Tensor<T>,
    w_shape: &[usize],
    gy: &Tensor<T>,
    p: ConvParams,
) -> Result<Tensor<T>> {
    let g = backward_geometry(x.shape(), w_shape, gy, p)?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (small, big) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let mut gw = Tensor::zeros(w_shape);
    for n in 0..g.batch {
        for i in 0..ci {
            let xi = &x.data()[(n * ci + i) * small..][..small];
            for o in 0..co {
                let go = &gy.data()[(n * co + o) * big..][..big];
                let gwk = &mut gw.data_mut()[(i * co + o) * kn..][..kn];
                for_each_tap(g.in_dims, g.out_dims, &g, |s, b, k| gwk[k] = gwk[k] + xi[s] * go[b]);
            }
        }
    }
    Ok(gw)
}
