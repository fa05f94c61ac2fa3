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
    let g = ConvGeometry::conv_transpose(x.shape(), w.shape(), p)?;
    gastereo_core::shapes::same_shape(
        "conv_transpose_backward",
        "output gradient",
        gy.shape(),
        &g.out_shape(x.shape().len()),
    )?;
    let (ci, co) = (g.in_channels, g.out_channels);
    let (small, big) = (g.in_dims.iter().product::<usize>(), g.out_dims.iter().product::<usize>());
    let kn: usize = g.kernel.iter().product();
    let mut gx = Tensor::zeros(x.shape());
    let mut gw = Tensor::zeros(w.shape());
    for n in 0..g.batch {
        for i in 0..ci {
            let base_x = (n * ci + i) * small;
            for o in 0..co {
                let go = &gy.data()[(n * co + o) * big..][..big];
                let base_w = (i * co + o) * kn;
                let (gxd, gwd) = (gx.data_mut(), gw.data_mut());
                for_each_tap(g.in_dims, g.out_dims, &g, |s, b, k| {
                    gxd[base_x + s] = gxd[base_x + s] + w.data()[base_w + k] * go[b];
                    gwd[base_w + k] = gwd[base_w + k] + x.data()[base_x + s] * go[b];
                });
            }
        }
    }
    Ok((gx, gw))
}
